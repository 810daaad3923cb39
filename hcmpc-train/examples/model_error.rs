//! The open-loop H-step error of two runs' final stage-1 models (f_θ*) on the same held-out
//! trajectories: random rollouts without the shield (the thesis' D_RAND), random rollouts
//! through it, and the segments of each that start within 3 cm of the obstacle (where the
//! shield thins the data). What safe exploration does to the model:
//!
//!     cargo run --release -p hcmpc-train --example model_error -- RUN_THESIS RUN_SAFE [ROLLOUTS]
//!
//! Prints one JSON line per run and test set: mean and p95 fingertip error at step H (mm).

use hcmpc_train::config::Config;
use hcmpc_train::deploy::episodes;
use hcmpc_train::learn::data::Traj;
use hcmpc_train::pipeline::stage1;
use hcmpc_train::run::{self, Ctx, RunDir};

fn held_out(cfg: &Config, shield: bool, n: usize) -> anyhow::Result<Vec<Traj>> {
    let mut c = cfg.clone();
    // Another seed's rollouts: no run trained on them.
    c.seed = cfg.seed.wrapping_add(1_000_003);
    c.stage1.rand_rollouts = n;
    c.stage1.safe = shield;
    Ok(stage1::collect_random(&c)?.0)
}

/// Trajectories cut to the segments that start within `d` m of the obstacle.
fn near(cfg: &Config, trajs: &[Traj], h: usize, d: f64) -> Vec<Traj> {
    let task = episodes::task_config(cfg);
    let mut env = hcmpc_train::task::ReachEnv::new(task.clone()).expect("task");
    env.reset(0);
    let obstacles = env.scenario().obstacles.clone();
    let geo = task.geometry();
    let mut out = Vec::new();
    for t in trajs {
        for s0 in 0..t.len().saturating_sub(h) {
            let q = [t.states[s0][0] as f64, t.states[s0][1] as f64];
            if geo.clearance(q, &obstacles) < d {
                out.push(Traj {
                    states: t.states[s0..=s0 + h].to_vec(),
                    actions: t.actions[s0..s0 + h].to_vec(),
                    val: true,
                });
            }
        }
    }
    out
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 2 {
        anyhow::bail!("usage: model_error RUN_A RUN_B [ROLLOUTS]");
    }
    let n: usize = args.get(2).map_or(Ok(200), |s| s.parse())?;
    let cfg0 = run::existing(&RunDir::new(&args[0]))?;
    let h = cfg0.stage1.eval.horizon;
    let sets = [("unshielded", held_out(&cfg0, false, n)?), ("shielded", held_out(&cfg0, true, n)?)];
    for run in &args[..2] {
        let dir = RunDir::new(run);
        let cfg = run::existing(&dir)?;
        if cfg.dynamics.hidden != [64, 64] {
            anyhow::bail!("{run}: the example reads the embedded profile's 2x64 dynamics");
        }
        let ctx = Ctx::new(&cfg, &dir);
        let st = stage1::load_latest(&ctx)?.ok_or_else(|| anyhow::anyhow!("{run}: no stage 1"))?;
        let model = st.model::<64, 64>()?;
        let geo = episodes::task_config(&cfg).geometry();
        for (name, set) in &sets {
            for (subset, trajs) in [("all", set.clone()), ("near_obstacle", near(&cfg, set, h, 0.03))] {
                let refs: Vec<&Traj> = trajs.iter().collect();
                let (rows, _) = stage1::open_loop_error(&*model, &refs, h, 100_000, &geo);
                if let Some(r) = rows.last() {
                    println!(
                        "{{\"run\":\"{run}\",\"safe_data\":{},\"test\":\"{name}\",\"subset\":\"{subset}\",\"segments\":{},\"h\":{h},\"tip_err_mean_mm\":{:.3},\"tip_err_p95_mm\":{:.3}}}",
                        cfg.stage1.safe,
                        trajs.iter().map(|t| t.len().saturating_sub(h) + 1).sum::<usize>(),
                        r[1] * 1e3,
                        r[2] * 1e3
                    );
                }
            }
        }
    }
    Ok(())
}
