//! The cost-to-go (`hcmpc_core::navigation`) against the distance cost, on the simulated arm:
//! safe MPC in the deployed mode with the arm's own one-step map as the model (plant =
//! model, so what is measured is the cost's doing, not a learned model's), on the randomised
//! scenario whose obstacle lies on the straight way to the goal. The ground truth counts.

use hcmpc_core::policy::ActionBounds;
use hcmpc_core::rng::{ControlRng, SeedableRng};
use hcmpc_train::bridge::SimModel;
use hcmpc_train::config::{Config, MpcCost, Profile};
use hcmpc_train::deploy::cost::Navigator;
use hcmpc_train::deploy::episodes::{Workspace, run_episode, task_config};
use hcmpc_train::deploy::{Settings, mark, supervisor};
use hcmpc_train::learn::nn::boxed_zeroed;
use hcmpc_train::sim::Arm;

const EPISODES: u64 = 16;

/// Safe MPC (the stage-1 expert's K = 1000, H = 10) with `cost` on `EPISODES` random scenarios: (successes, steps inside δ, actual
/// violations). Success: < 2 cm from the goal at the end.
fn safe_mpc(cost: MpcCost) -> (usize, u64, u64) {
    let cfg = Config::random_profile(Profile::Embedded);
    let task = task_config(&cfg);
    let model = SimModel::new(Arm::new(task.arm.clone()));
    let set = Settings::safe_mpc(&cfg, cfg.stage1.mpc.candidates);
    let g = hcmpc_train::bridge::controller_geometry(&task);
    let (mut reached, mut inside, mut actual) = (0, 0, 0);
    for e in 0..EPISODES {
        let mut sup = supervisor(cfg.plant_bounds().unwrap(), &set, g).unwrap();
        let mut nav = Navigator::of(cost, 0.0);
        let mut ws = boxed_zeroed::<Workspace>();
        let mut rng = ControlRng::seed_from_u64(e);
        let ep = run_episode(&task, 1000 + e, |s, t| {
            let c = nav.cost(&g, t)?;
            let d = sup
                .step_shooting(&model, g, ActionBounds::UNIT, &c, s, t, &mut rng, &mut *ws)
                .map_err(|e| anyhow::anyhow!("{e:?}"))?;
            Ok((d.action, mark(&d.mode)))
        })
        .unwrap();
        reached += usize::from(ep.final_dist < 0.02 && ep.violations == 0);
        inside += ep.tally.boundary;
        actual += ep.tally.actual;
    }
    (reached, inside, actual)
}

#[test]
fn the_cost_to_go_takes_safe_mpc_round_the_obstacle_where_the_distance_stalls() {
    let (ctg, ctg_inside, ctg_actual) = safe_mpc(MpcCost::CostToGo);
    let (dist, dist_inside, dist_actual) = safe_mpc(MpcCost::Distance);
    eprintln!("reached: cost-to-go {ctg}/{EPISODES}, distance {dist}/{EPISODES}");
    assert_eq!(
        (ctg_inside, ctg_actual, dist_inside, dist_actual),
        (0, 0, 0, 0),
        "the filter keeps both clear"
    );
    // Measured: 16 of 16 against 8 of 16 (with K = 256: 14 against 7, the misses 20-22 mm).
    assert!(ctg as u64 >= EPISODES - 1, "cost-to-go reached {ctg} of {EPISODES}");
    assert!(
        dist + 3 <= ctg,
        "the distance cost reached {dist}, the cost-to-go {ctg}: the test does not discriminate"
    );
}
