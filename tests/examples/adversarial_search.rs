//! Which starts near the obstacle (joint 1 at 0.10-0.45 rad, joint 2 at −0.2-0.05 rad, swinging at 3-10 rad/s) make a good adversarial loop for the committed controller:
//! a certified first step, then new plans, a backup and steps that spend the whole budget,
//! every step certified (what `examples/firmware/ci.sh` requires of `scenario::ADVERSARIAL`),
//! and whether a plan ran out into its brake phase (reported; a controller that always
//! finds a new plan within H steps never gets there). Which starts do depends on the trained weights; after a
//! regeneration that breaks the adversarial checks, run this and pick one:
//!
//!     cargo run --release -p hcmpc-tests --example adversarial_search

use hcmpc_core::arm::ArmGeometry;
use hcmpc_core::blob::BlobView;
use hcmpc_core::controller::EmbeddedController;
use hcmpc_core::planner::Rollouts;
use hcmpc_core::zeroable::boxed;
use hcmpc_firmware_scenario as scenario;
use hcmpc_tests::NoProbe;

fn main() -> Result<(), String> {
    let view = BlobView::new_checked(&hcmpc_firmware_controller::BLOB).map_err(|e| e.to_string())?;
    let mut ctl = boxed::<EmbeddedController>();
    view.load_into_for(&mut *ctl, &ArmGeometry::REACHER).map_err(|e| e.to_string())?;
    let mut ws = boxed::<Rollouts<{ scenario::K }, { scenario::H }>>();
    let budget = scenario::DEPLOY_BUDGET;
    // The grid: joint 1 swinging at the obstacle from 0.10 to 0.45 rad at 3 to 10 rad/s (with
    // the brake tail most starts never need a backup, hence the wide grid).
    for q1 in (10..=45).map(|i| i as f32 * 0.01) {
        for q2 in [-0.2f32, -0.15, -0.1, -0.05, 0.0, 0.05] {
            for v in [3.0f32, 3.5, 4.0, 5.0, 6.0, 7.0, 8.0, 10.0] {
                let sc = scenario::Deployed { name: "search", start: [q1, q2, v, 0.0], steps: 60 };
                let s = scenario::run_deployed(&ctl, &mut ws, &sc, &mut NoProbe);
                let [new_plan, backup, brake_phase, ..] = s.modes;
                let good = s.first_certified == Some(0)
                    && s.uncertified_after == 0
                    && s.delta_violations == 0
                    && s.collisions == 0
                    && s.errors == 0
                    && s.max_candidates() == budget
                    && new_plan > 0
                    && backup > 0;
                if good {
                    let brake = if brake_phase > 0 { "with brake phases" } else { "no brake phase" };
                    println!("start [{q1:.2}, {q2:.2}, {v:.1}, 0.0] ({brake}): {s}");
                }
            }
        }
    }
    Ok(())
}
