//! How hard a corpus pushes the filter: `cargo run --release --example filter_stats DIR`.
//! Counts accepted trajectories inside the sane box and the distribution of the oracle's
//! margin (clearance − requirement) over them: the closer to 0, the sharper the test of F5.

use hcmpc_core::arm::{ArmGeometry, Obstacle};
use hcmpc_core::safety::{SafetyFilter, SweepConfig};
use hcmpc_fuzz::{decode, filter};

fn main() {
    let dir = std::env::args().nth(1).expect("corpus directory");
    let (mut n, mut accepted, mut in_box, mut checks) = (0usize, 0usize, 0usize, 0usize);
    let mut margins = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let data = std::fs::read(e.unwrap().path()).unwrap();
        let Some(x) = decode::<filter::FilterInput>(&data) else { continue };
        n += 1;
        let i = x.decode();
        let Ok(g) = ArmGeometry::new(i.geometry[0], i.geometry[1], i.geometry[2]) else { continue };
        let obs: Vec<_> = i.obstacles.iter().filter_map(|(c, r)| Obstacle::new(*c, *r).ok()).collect();
        let Ok(layer) = i.layer() else { continue };
        let Ok(f) = SafetyFilter::new(
            g,
            &obs,
            layer,
            SweepConfig { tolerance: i.tolerance, max_checks: i.max_checks, second_order: i.second_order },
        ) else {
            continue;
        };
        let v = f.check(&i.start, &i.states);
        if !v.safe {
            continue;
        }
        accepted += 1;
        if v.sweep_checks > 0 {
            checks += 1;
        }
        if i.in_sane_box() && !obs.is_empty() {
            in_box += 1;
            margins.push(
                filter::oracle_margin(&g, &obs, &layer, i.tolerance, f.slack(), &i.start, &i.states).margin,
            );
        }
    }
    margins.sort_by(f64::total_cmp);
    let q = |p: f64| margins.get(((margins.len() as f64 - 1.0) * p) as usize).copied().unwrap_or(f64::NAN);
    println!("inputs {n}, accepted {accepted} (bisected {checks}), accepted in box with obstacles {in_box}");
    println!(
        "oracle margin [m]: min {:.3e}  p1 {:.3e}  p10 {:.3e}  median {:.3e}",
        q(0.0),
        q(0.01),
        q(0.1),
        q(0.5)
    );
    let tight = margins.iter().filter(|m| **m < 1e-4).count();
    println!("margins below 0.1 mm: {tight}, below 1 µm: {}", margins.iter().filter(|m| **m < 1e-6).count());
    // The properties over the same inputs: how many F9 completeness checks and plant-bound
    // acceptances they made, and how many violations they tolerated as large-angle midpoint
    // snapping.
    let (mut large, mut plant) = (0usize, 0usize);
    for e in std::fs::read_dir(std::env::args().nth(1).unwrap()).unwrap() {
        let data = std::fs::read(e.unwrap().path()).unwrap();
        if let Some(x) = decode::<filter::FilterInput>(&data) {
            let i = x.decode();
            large += usize::from(
                i.start
                    .q
                    .iter()
                    .chain(i.states.iter().flat_map(|s| s.q.iter()))
                    .any(|q| q.abs() > 4.0 * core::f32::consts::PI),
            );
            plant += usize::from(i.plant.is_some());
        }
        hcmpc_fuzz::run_target("safety_filter", &data);
    }
    let ld = |a: &std::sync::atomic::AtomicU64| a.load(std::sync::atomic::Ordering::Relaxed);
    println!(
        "inputs with |q| > 4π {large}, with plant bounds {plant}: accepted under plant bounds {}, F9 checks {}, tolerated at large angles {}",
        ld(&filter::PLANT_ACCEPTED),
        ld(&filter::COMPLETENESS_CHECKS),
        ld(&filter::TOLERATED)
    );
    println!("F9 skipped: {:?}", filter::F9_SKIP.each_ref().map(ld));
}
