//! Outcome counts of a planner_step corpus: `cargo run --release --example planner_stats DIR`.
use std::sync::atomic::Ordering;

fn main() {
    let dir = std::env::args().nth(1).expect("corpus directory");
    let mut n = 0;
    for e in std::fs::read_dir(dir).unwrap() {
        let data = std::fs::read(e.unwrap().path()).unwrap();
        hcmpc_fuzz::run_target("planner_step", &data);
        n += 1;
    }
    let s = hcmpc_fuzz::planner::STATS.each_ref().map(|a| a.load(Ordering::Relaxed));
    println!("inputs {n}");
    for (name, v) in hcmpc_fuzz::planner::STAT_NAMES.iter().zip(s) {
        println!("  {name}: {v}");
    }
}
