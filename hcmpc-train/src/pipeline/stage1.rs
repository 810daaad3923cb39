//! Stage 1: model-based deep RL (thesis 2.2.1, Alg. 1).
//!
//! 1. D_RAND: `rand_rollouts` rollouts of π_RAND (uniform actuator samples) of `rand_steps`
//!    steps from the task's start distribution; a seeded choice of whole trajectories is held
//!    out for validation. Normalization statistics (eq. 2.3) come from D_RAND's training part
//!    and stay fixed, so a warm-started model keeps seeing the same inputs.
//! 2. For `iter = 1..=maxiter`: train f_θ with Adam on the normalized MSE (eq. 2.4) over
//!    D_RAND ∪ D_RL (D_RL is empty at iter 1), measure its open-loop error against held-out
//!    simulator trajectories, then run `episodes_per_iter` episodes of π_MPC (the core's
//!    `RandomShooting`, eq. 2.6-2.7) and add them to D_RL.
//! 3. A checkpoint after every iteration holds everything the next one needs.
//! 4. The final model's one-step error ε on the transitions it was not fitted to
//!    ([`held_out`], [`one_step_error`]): `metrics/one_step_error.json`.

use crate::config::Config;
use crate::deploy::episodes::{self, Mpc, Shield, derive, par_map};
use crate::learn::data::{self, Dec, Enc, Traj};
use crate::learn::fit::{Samples, fit, fit_logged};
use crate::learn::nn::{Adam, Net, boxed_zeroed};
use crate::report::accounting::Tally;
use crate::run::Ctx;
use crate::task::ArmGeometry as SimGeometry;
use anyhow::{Context, anyhow};
use hcmpc_core::arm::ArmState;
use hcmpc_core::dynamics::{FEATURES, LearnedDynamics, STATE};
use hcmpc_core::norm::Normalizer;

/// Magic of a stage-1 checkpoint.
pub const CKPT_MAGIC: &[u8; 8] = b"HCMPCS1D";
/// Columns of `metrics/stage1.csv`.
pub const ITER_COLUMNS: [&str; 13] = [
    "iter",
    "transitions",
    "train_loss",
    "val_loss",
    "tip_err_1step_mean",
    "tip_err_hstep_mean",
    "tip_err_hstep_p95",
    "joint_err_hstep_mean",
    "mpc_return_mean",
    "mpc_return_std",
    "random_return_mean",
    "mpc_final_dist_mean",
    "mpc_violation_steps",
];
/// Columns of `metrics/model_error.csv` (one row per iteration and horizon step).
pub const ERROR_COLUMNS: [&str; 8] =
    ["iter", "step", "tip_mean", "tip_p95", "tip_p99", "joint_mean", "joint_p95", "joint_p99"];
/// Open-loop examples kept for the plot.
pub const EXAMPLES: usize = 4;

/// Everything after `iter` completed iterations.
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    /// Completed iterations (0: D_RAND and the first fit).
    pub iter: usize,
    /// f_θ's training network.
    pub net: Net,
    /// Its optimiser state (kept across iterations for a warm start).
    pub adam: Adam,
    /// Normalizer of the model's input features (from D_RAND, eq. 2.3).
    pub input: Normalizer<FEATURES>,
    /// Normalizer of the state changes it predicts.
    pub delta: Normalizer<STATE>,
    /// D_RL: the MPC episodes aggregated so far.
    pub d_rl: Vec<Traj>,
    /// One row per iteration, [`ITER_COLUMNS`].
    pub rows: Vec<Vec<f64>>,
    /// `[iter, epoch, train, val]` per epoch.
    pub epochs: Vec<[f64; 4]>,
    /// [`ERROR_COLUMNS`] rows of every iteration, on held-out random trajectories.
    pub errors: Vec<[f64; 8]>,
    /// The same on the iteration's own MPC episodes, before the model trained on them
    /// (on-policy: the states the controller visits).
    pub errors_mpc: Vec<[f64; 8]>,
    /// Open-loop examples of the latest model: per example, per step k = 0..=H,
    /// `[q1, q2, q̂1, q̂2]`.
    pub open_loop: Vec<f64>,
    /// Ground truth of D_RAND's rollouts.
    pub d_rand_tally: Tally,
    /// Of every MPC episode so far.
    pub mpc_tally: Tally,
    /// Of every π_RAND comparison episode so far.
    pub random_tally: Tally,
}

impl State {
    /// The checkpoint's bytes.
    pub fn encode(&self) -> Vec<u8> {
        let mut e = Enc::new(CKPT_MAGIC);
        e.usize(self.iter);
        self.net.encode(&mut e);
        self.adam.encode(&mut e);
        e.normalizer(&self.input);
        e.normalizer(&self.delta);
        e.trajs(&self.d_rl);
        e.usize(self.rows.len());
        self.rows.iter().for_each(|r| e.f64s(r));
        e.f64s(self.epochs.as_flattened());
        e.f64s(self.errors.as_flattened());
        e.f64s(self.errors_mpc.as_flattened());
        e.f64s(&self.open_loop);
        for t in [&self.d_rand_tally, &self.mpc_tally, &self.random_tally] {
            t.encode(&mut e);
        }
        e.finish()
    }

    /// Reads a checkpoint, checking it whole.
    pub fn decode(bytes: &[u8]) -> Result<Self, crate::learn::data::DecodeError> {
        let mut d = Dec::new(bytes, CKPT_MAGIC)?;
        let iter = d.usize()?;
        let net = Net::decode(&mut d)?;
        let adam = Adam::decode(&mut d, net.len())?;
        let input = d.normalizer()?;
        let delta = d.normalizer()?;
        let d_rl = d.trajs()?;
        let n = d.usize()?;
        if n != iter {
            return Err(crate::learn::data::DecodeError::Rows { rows: n, iters: iter });
        }
        let rows = (0..n).map(|_| d.f64s()).collect::<Result<Vec<_>, _>>()?;
        let epochs = chunks::<4>(d.f64s()?)?;
        let errors = chunks::<8>(d.f64s()?)?;
        let errors_mpc = chunks::<8>(d.f64s()?)?;
        let open_loop = d.f64s()?;
        let (d_rand_tally, mpc_tally, random_tally) =
            (Tally::decode(&mut d)?, Tally::decode(&mut d)?, Tally::decode(&mut d)?);
        d.end()?;
        Ok(Self {
            iter,
            net,
            adam,
            input,
            delta,
            d_rl,
            rows,
            epochs,
            errors,
            errors_mpc,
            open_loop,
            d_rand_tally,
            mpc_tally,
            random_tally,
        })
    }

    /// The core's model with these parameters.
    pub fn model<const H1: usize, const H2: usize>(&self) -> anyhow::Result<Box<LearnedDynamics<H1, H2>>> {
        let mut m = boxed_zeroed::<LearnedDynamics<H1, H2>>();
        self.net.write_mlp(&mut m.net).map_err(|e| anyhow!("dynamics checkpoint: {e}"))?;
        m.input = self.input.clone();
        m.delta = self.delta.clone();
        Ok(m)
    }
}

fn chunks<const N: usize>(v: Vec<f64>) -> Result<Vec<[f64; N]>, crate::learn::data::DecodeError> {
    if !v.len().is_multiple_of(N) {
        return Err(crate::learn::data::DecodeError::Width("table"));
    }
    Ok(v.as_chunks::<N>().0.to_vec())
}

/// D_RAND and the ground truth of its rollouts: deterministic in the configuration. With
/// `stage1.safe` every random action passes the model-free shield (else the brake applies).
pub fn collect_random(cfg: &Config) -> anyhow::Result<(Vec<Traj>, Tally)> {
    let task = episodes::task_config(cfg);
    let s = &cfg.stage1;
    let shield = if s.safe { Some(Shield::new(cfg)?) } else { None };
    let out = par_map(s.rand_rollouts, cfg.threads, |r| {
        episodes::random_rollout(
            &task,
            derive(cfg.seed, "rand-env", r as u64, 0),
            derive(cfg.seed, "rand-act", r as u64, 0),
            s.rand_steps,
            shield.as_ref(),
        )
    });
    let out = out.into_iter().collect::<anyhow::Result<Vec<_>>>().context("D_RAND")?;
    let tally = Tally::sum(out.iter().map(|(_, t)| t));
    let mut trajs: Vec<Traj> = out.into_iter().map(|(t, _)| t).collect();
    // Hold out a seeded choice of whole trajectories.
    let n_val = ((s.rand_rollouts as f64) * s.val_fraction).round() as usize;
    let mut keyed: Vec<(u64, usize)> =
        (0..trajs.len()).map(|i| (derive(cfg.seed, "rand-split", i as u64, 0), i)).collect();
    keyed.sort_unstable();
    for (_, i) in keyed.into_iter().take(n_val) {
        trajs[i].val = true;
    }
    Ok((trajs, tally))
}

/// Fresh state: statistics from D_RAND's training part, a seeded initialisation; `d_rand_tally`
/// is D_RAND's ground truth.
pub fn initial_state(cfg: &Config, d_rand: &[Traj], d_rand_tally: Tally) -> anyhow::Result<State> {
    let train: Vec<&Traj> = d_rand.iter().filter(|t| !t.val).collect();
    let feats: Vec<[f32; FEATURES]> =
        train.iter().flat_map(|tr| (0..tr.len()).map(|t| data::features_of(tr, t))).collect();
    let deltas: Vec<[f32; STATE]> =
        train.iter().flat_map(|tr| (0..tr.len()).map(|t| data::delta_of(tr, t))).collect();
    let eps = cfg.stage1.epsilon;
    let input = data::normalizer(&feats, eps).map_err(|e| anyhow!("D_RAND features: {e}"))?;
    let delta = data::normalizer(&deltas, eps).map_err(|e| anyhow!("D_RAND deltas: {e}"))?;
    let net = fresh_net(cfg, 1);
    let adam = Adam::new(net.len(), cfg.stage1.learning_rate as f32);
    Ok(State {
        iter: 0,
        net,
        adam,
        input,
        delta,
        d_rl: vec![],
        rows: vec![],
        epochs: vec![],
        errors: vec![],
        errors_mpc: vec![],
        open_loop: vec![],
        d_rand_tally,
        mpc_tally: Tally::EMPTY,
        random_tally: Tally::EMPTY,
    })
}

fn fresh_net(cfg: &Config, iter: usize) -> Net {
    let [h1, h2] = cfg.dynamics.hidden;
    let mut net = Net::new(
        &[FEATURES, h1, h2, STATE],
        cfg.dynamics.activation.core(),
        hcmpc_core::mlp::Activation::Identity,
    );
    let mut rng = hcmpc_core::rng::ControlRng::seed_from_u64(derive(cfg.seed, "dyn-init", iter as u64, 0));
    net.init(&mut rng, 1.0);
    net
}

use hcmpc_core::rng::SeedableRng;

/// Nearest-rank percentile of sorted data.
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let k = ((p * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[k - 1]
}

/// Open-loop prediction error of `model` against held-out simulator trajectories: from
/// `segments` evenly spread start points, H steps of `LearnedDynamics::predict` under the
/// recorded actions (any [`Model`](hcmpc_core::dynamics::Model): f_θ, or f_θ in int16). Returns per step k = 1..=H `[k, tip mean, p95, p99, joint mean, p95,
/// p99]` (fingertip error in m, joint error ‖q̂ − q‖ in rad) and the first [`EXAMPLES`]
/// segments' q and q̂.
pub fn open_loop_error<M: hcmpc_core::dynamics::Model + ?Sized>(
    model: &M,
    trajs: &[&Traj],
    horizon: usize,
    segments: usize,
    geo: &SimGeometry,
) -> (Vec<[f64; 7]>, Vec<f64>) {
    let starts: Vec<(usize, usize)> = trajs
        .iter()
        .enumerate()
        .flat_map(|(i, t)| {
            (0..=t.len().saturating_sub(horizon)).filter(move |_| t.len() >= horizon).map(move |s| (i, s))
        })
        .collect();
    if starts.is_empty() {
        return (vec![], vec![]);
    }
    let n = segments.min(starts.len());
    let picks: Vec<(usize, usize)> = (0..n).map(|j| starts[j * starts.len() / n]).collect();
    let mut tip = vec![Vec::with_capacity(n); horizon];
    let mut joint = vec![Vec::with_capacity(n); horizon];
    let mut examples = Vec::new();
    for (j, &(i, s0)) in picks.iter().enumerate() {
        let tr = trajs[i];
        let mut s = ArmState::from_array(tr.states[s0]);
        if j < EXAMPLES {
            examples.extend([s.q[0], s.q[1], s.q[0], s.q[1]].map(|v| v as f64));
        }
        for k in 0..horizon {
            s = model.predict(&s, &tr.actions[s0 + k]);
            let truth = tr.states[s0 + k + 1];
            let q = [s.q[0] as f64, s.q[1] as f64];
            let qt = [truth[0] as f64, truth[1] as f64];
            let (a, b) = (geo.tip(q), geo.tip(qt));
            tip[k].push(((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt());
            joint[k].push(((q[0] - qt[0]).powi(2) + (q[1] - qt[1]).powi(2)).sqrt());
            if j < EXAMPLES {
                examples.extend([qt[0], qt[1], q[0], q[1]]);
            }
        }
    }
    let stats = |v: &mut Vec<f64>| {
        // NaN (a diverged model) sorts last and shows in the mean.
        v.sort_by(|a, b| a.total_cmp(b));
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        [mean, percentile(v, 0.95), percentile(v, 0.99)]
    };
    let rows = (0..horizon)
        .map(|k| {
            let [tm, t95, t99] = stats(&mut tip[k]);
            let [jm, j95, j99] = stats(&mut joint[k]);
            [(k + 1) as f64, tm, t95, t99, jm, j95, j99]
        })
        .collect();
    (rows, examples)
}

/// Where [`one_step_error`] measures: the transitions of stage 1's data its final model was
/// not fitted to, by source (disjoint): D_RAND's validation trajectories, D_RL's validation
/// trajectories of the iterations before the last, and every MPC episode of the last
/// iteration (collected after the final fit, so none of them was trained on).
pub fn held_out<'a>(cfg: &Config, st: &'a State, d_rand: &'a [Traj]) -> [(&'static str, Vec<&'a Traj>); 3] {
    let last =
        if st.iter == 0 { st.d_rl.len() } else { st.d_rl.len().saturating_sub(cfg.stage1.episodes_per_iter) };
    [
        ("d_rand_validation", d_rand.iter().filter(|t| t.val).collect()),
        ("d_rl_validation", st.d_rl[..last].iter().filter(|t| t.val).collect()),
        ("final_mpc_episodes", st.d_rl[last..].iter().collect()),
    ]
}

/// The one-step error of a model over a set of transitions, per joint: of the predicted
/// next angles |q̂_{t+1} − q_{t+1}| (rad; from the recorded s_t and a_t, so it is the error
/// of the predicted Δq) and of the predicted next speeds |q̂̇_{t+1} − q̇_{t+1}| (rad/s).
#[derive(Clone, Debug, PartialEq)]
pub struct OneStepError {
    /// Transitions measured.
    pub transitions: usize,
    /// Largest angle error per joint, rad (NaN if a prediction was).
    pub q_max: [f64; 2],
    /// 99th percentile (nearest rank) of the angle error per joint, rad.
    pub q_p99: [f64; 2],
    /// Largest speed error per joint, rad/s.
    pub qd_max: [f64; 2],
    /// 99th percentile of the speed error per joint, rad/s.
    pub qd_p99: [f64; 2],
}

impl OneStepError {
    /// ε_q: the largest angle error over both joints, rad.
    pub fn eps_q(&self) -> f64 {
        worst(self.q_max)
    }
    /// ε_q̇: the largest speed error over both joints, rad/s.
    pub fn eps_qd(&self) -> f64 {
        worst(self.qd_max)
    }
    /// The larger joint's 99th percentile of the angle error, rad.
    pub fn p99_q(&self) -> f64 {
        worst(self.q_p99)
    }
    /// The larger joint's 99th percentile of the speed error, rad/s.
    pub fn p99_qd(&self) -> f64 {
        worst(self.qd_p99)
    }

    /// One JSON object (a non-finite number is `null`).
    pub fn json(&self) -> String {
        let num = |v: f64| if v.is_finite() { format!("{v}") } else { "null".into() };
        let pair = |v: [f64; 2]| format!("[{}, {}]", num(v[0]), num(v[1]));
        format!(
            "{{\"transitions\": {}, \"eps_q_rad\": {}, \"eps_qd_rad_s\": {}, \"p99_q_rad\": {}, \"p99_qd_rad_s\": {}, \"q_max_rad\": {}, \"q_p99_rad\": {}, \"qd_max_rad_s\": {}, \"qd_p99_rad_s\": {}}}",
            self.transitions,
            num(self.eps_q()),
            num(self.eps_qd()),
            num(self.p99_q()),
            num(self.p99_qd()),
            pair(self.q_max),
            pair(self.q_p99),
            pair(self.qd_max),
            pair(self.qd_p99),
        )
    }
}

/// The larger of two errors, NaN if either is.
fn worst(v: [f64; 2]) -> f64 {
    if v.iter().any(|x| x.is_nan()) { f64::NAN } else { v[0].max(v[1]) }
}

/// [`OneStepError`] of `model` over every transition of `trajs` (one `predict` per
/// transition, in the order given: deterministic).
pub fn one_step_error<M: hcmpc_core::dynamics::Model + ?Sized>(model: &M, trajs: &[&Traj]) -> OneStepError {
    let mut err: [Vec<f64>; 4] = Default::default();
    for tr in trajs {
        for (t, a) in tr.actions.iter().enumerate() {
            let p = model.predict(&ArmState::from_array(tr.states[t]), a).to_array();
            let next = tr.states[t + 1];
            for (e, (p, n)) in err.iter_mut().zip(p.iter().zip(next)) {
                e.push((*p as f64 - n as f64).abs());
            }
        }
    }
    let (mut max, mut p99) = ([f64::NAN; 4], [f64::NAN; 4]);
    for (i, e) in err.iter_mut().enumerate() {
        // NaN (a diverged model) sorts last: the largest error is then NaN.
        e.sort_by(|a, b| a.total_cmp(b));
        max[i] = e.last().copied().unwrap_or(f64::NAN);
        p99[i] = percentile(e, 0.99);
    }
    OneStepError {
        transitions: err[0].len(),
        q_max: [max[0], max[1]],
        q_p99: [p99[0], p99[1]],
        qd_max: [max[2], max[3]],
        qd_p99: [p99[2], p99[3]],
    }
}

/// `metrics/one_step_error.json`: ε of the final model over all of [`held_out`] and per
/// source.
pub fn one_step_error_json<M: hcmpc_core::dynamics::Model + ?Sized>(
    cfg: &Config,
    model: &M,
    st: &State,
    d_rand: &[Traj],
) -> (OneStepError, String) {
    let sets = held_out(cfg, st, d_rand);
    let all: Vec<&Traj> = sets.iter().flat_map(|(_, t)| t.iter().copied()).collect();
    let total = one_step_error(model, &all);
    let parts: Vec<String> =
        sets.iter().map(|(name, t)| format!("\"{name}\": {}", one_step_error(model, t).json())).collect();
    let json = format!(
        "{{\"model\": \"stage 1 final (exported f_theta*)\", \"iter\": {}, \"held_out\": {}, \"by_source\": {{{}}}}}\n",
        st.iter,
        total.json(),
        parts.join(", ")
    );
    (total, json)
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len().max(1) as f64;
    let m = v.iter().sum::<f64>() / n;
    (m, (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n).sqrt())
}

/// The ensemble's E − 1 further models (`stage3.ensemble`; none when E = 1). Member m is
/// fitted from its own seeded initialisation for `epochs_initial` epochs on a bootstrap
/// resample, by trajectory, of the training part of D_RAND ∪ D_RL as stage 1 left it, with
/// f_θ*'s normalizers (so features and deltas mean the same to every member). Deterministic
/// (seed, member), so a resumed stage 3 refits the same members.
pub fn ensemble<const H1: usize, const H2: usize>(
    cfg: &Config,
    st: &State,
    d_rand: &[Traj],
) -> anyhow::Result<Vec<Box<LearnedDynamics<H1, H2>>>> {
    let s1 = &cfg.stage1;
    let train: Vec<&Traj> = d_rand.iter().chain(&st.d_rl).filter(|t| !t.val).collect();
    let held: Vec<&Traj> = d_rand.iter().chain(&st.d_rl).filter(|t| t.val).collect();
    if train.is_empty() {
        anyhow::bail!("stage 1 left no training trajectories for the ensemble");
    }
    let (vx, vy) = data::dynamics_arrays(held.iter().copied(), &st.input, &st.delta);
    let val = Samples::new(vx, vy, FEATURES, STATE);
    let members = cfg.stage3.ensemble.saturating_sub(1);
    let nets = par_map(members, cfg.threads, |m| {
        let m = (m + 1) as u64;
        let mut rng = hcmpc_core::rng::ControlRng::seed_from_u64(derive(cfg.seed, "ens-boot", m, 0));
        let n = train.len() as u32;
        let boot = (0..n).map(|_| train[hcmpc_core::rng::below(&mut rng, n) as usize]);
        let (x, y) = data::dynamics_arrays(boot, &st.input, &st.delta);
        let samples = Samples::new(x, y, FEATURES, STATE);
        let [h1, h2] = cfg.dynamics.hidden;
        let mut net = Net::new(
            &[FEATURES, h1, h2, STATE],
            cfg.dynamics.activation.core(),
            hcmpc_core::mlp::Activation::Identity,
        );
        net.init(&mut hcmpc_core::rng::ControlRng::seed_from_u64(derive(cfg.seed, "ens-init", m, 0)), 1.0);
        let mut adam = Adam::new(net.len(), s1.learning_rate as f32);
        let seed = derive(cfg.seed, "ens-fit", m, 0);
        fit(&mut net, &mut adam, &samples, &val, s1.epochs_initial, s1.batch_size, seed, |_, _| {});
        net
    });
    nets.into_iter()
        .map(|net| {
            let mut m = boxed_zeroed::<LearnedDynamics<H1, H2>>();
            net.write_mlp(&mut m.net).map_err(|e| anyhow!("ensemble member: {e}"))?;
            m.input = st.input.clone();
            m.delta = st.delta.clone();
            if !m.is_finite() {
                anyhow::bail!("an ensemble member diverged (non-finite weights)");
            }
            Ok(m)
        })
        .collect()
}

/// Loads D_RAND from the run (or collects and stores it).
pub fn d_rand(ctx: &Ctx<'_>) -> anyhow::Result<Vec<Traj>> {
    let p = ctx.dir.path("datasets/d_rand.bin");
    if p.exists() {
        let bytes = ctx.dir.read(&p)?;
        return data::decode_trajs(&bytes).map_err(|e| anyhow!("{}: {e}", p.display()));
    }
    let t0 = std::time::Instant::now();
    let bar = ctx.bar(1, "D_RAND");
    let (d, _) = collect_random(ctx.cfg)?;
    bar.finish_and_clear();
    crate::run::write_atomic(&p, &data::encode_trajs(&d))?;
    ctx.time("stage1_d_rand", t0.elapsed().as_secs_f64())?;
    Ok(d)
}

/// The latest stage-1 checkpoint, if any.
pub fn load_latest(ctx: &Ctx<'_>) -> anyhow::Result<Option<State>> {
    match ctx.dir.latest("stage1_iter")? {
        None => Ok(None),
        Some((_, p)) => {
            let bytes = ctx.dir.read(&p)?;
            let s = State::decode(&bytes).map_err(|e| anyhow!("{}: {e}", p.display()))?;
            Ok(Some(s))
        }
    }
}

/// Runs (or resumes) stage 1 to `maxiter` iterations with dynamics hidden sizes `H1, H2`.
pub fn run<const H1: usize, const H2: usize>(ctx: &mut Ctx<'_>) -> anyhow::Result<State> {
    let cfg = ctx.cfg;
    let s1 = &cfg.stage1;
    let d_rand = d_rand(ctx)?;
    let mut st = match load_latest(ctx)? {
        Some(s) => {
            if s.iter > s1.maxiter {
                anyhow::bail!(
                    "{}: checkpoint of iteration {} exceeds stage1.maxiter = {}",
                    ctx.dir.root.display(),
                    s.iter,
                    s1.maxiter
                );
            }
            if s.iter < s1.maxiter {
                ctx.say(&format!("stage 1: resuming after iteration {}", s.iter));
            }
            s
        }
        None => {
            // D_RAND's ground truth: collected again (deterministic, cheap) so that a run
            // killed between D_RAND and the first checkpoint counts it too.
            let (again, tally) = collect_random(cfg)?;
            if again != d_rand {
                anyhow::bail!(
                    "{}: datasets/d_rand.bin is not this configuration's D_RAND",
                    ctx.dir.root.display()
                );
            }
            initial_state(cfg, &d_rand, tally)?
        }
    };
    let task = episodes::task_config(cfg);
    let geo = task.geometry();
    let mpc = Mpc::new(cfg, s1.safe)?;
    let shield = if s1.safe { Some(Shield::new(cfg)?) } else { None };
    while st.iter < s1.maxiter {
        let iter = st.iter + 1;
        let t0 = std::time::Instant::now();
        if iter > 1 && !s1.warm_start {
            st.net = fresh_net(cfg, iter);
            st.adam = Adam::new(st.net.len(), s1.learning_rate as f32);
        }
        // D = D_RAND ∪ D_RL, split by trajectory.
        let all: Vec<&Traj> = d_rand.iter().chain(&st.d_rl).collect();
        let samples = |val: bool| {
            let (x, y) =
                data::dynamics_arrays(all.iter().copied().filter(|t| t.val == val), &st.input, &st.delta);
            Samples::new(x, y, FEATURES, STATE)
        };
        let (train, val) = (samples(false), samples(true));
        let epochs = if iter == 1 { s1.epochs_initial } else { s1.epochs };
        let last = fit_logged(
            ctx,
            &format!("f_θ iter {iter}"),
            iter,
            &mut st.net,
            &mut st.adam,
            (&train, &val),
            (epochs, s1.batch_size, derive(cfg.seed, "dyn-fit", iter as u64, 0)),
            &mut st.epochs,
        );
        let model = st.model::<H1, H2>()?;
        let held_out: Vec<&Traj> = d_rand.iter().filter(|t| t.val).collect();
        let (err, examples) = open_loop_error(&*model, &held_out, s1.eval.horizon, s1.eval.segments, &geo);
        for r in &err {
            st.errors.push([iter as f64, r[0], r[1], r[2], r[3], r[4], r[5], r[6]]);
        }
        st.open_loop = examples;
        // N_ep episodes of π_MPC with this model, and π_RAND on the same scenarios.
        let bar = ctx.bar(s1.episodes_per_iter, &format!("MPC iter {iter}"));
        let eps = par_map(
            s1.episodes_per_iter,
            cfg.threads,
            |e| -> anyhow::Result<(episodes::Episode, f64, Tally)> {
                let env_seed = derive(cfg.seed, "s1-env", iter as u64, e as u64);
                let ep =
                    mpc.episode(&model, &task, env_seed, derive(cfg.seed, "s1-mpc", iter as u64, e as u64))?;
                let rnd = episodes::random_episode(
                    &task,
                    env_seed,
                    derive(cfg.seed, "s1-rand", iter as u64, e as u64),
                    shield.as_ref(),
                )?;
                bar.inc(1);
                Ok((ep, rnd.ret, rnd.tally))
            },
        );
        bar.finish_and_clear();
        let eps = eps
            .into_iter()
            .collect::<anyhow::Result<Vec<_>>>()
            .with_context(|| format!("stage 1 iteration {iter}"))?;
        for (ep, _, rnd) in &eps {
            st.mpc_tally.merge(&ep.tally);
            st.random_tally.merge(rnd);
        }
        let eps: Vec<(episodes::Episode, f64)> = eps.into_iter().map(|(e, r, _)| (e, r)).collect();
        let rets: Vec<f64> = eps.iter().map(|(e, _)| e.ret).collect();
        let (rm, rs) = mean_std(&rets);
        let (rand_m, _) = mean_std(&eps.iter().map(|(_, r)| *r).collect::<Vec<_>>());
        let (dist_m, _) = mean_std(&eps.iter().map(|(e, _)| e.final_dist).collect::<Vec<_>>());
        let viol: usize = eps.iter().map(|(e, _)| e.violations).sum();
        let fresh: Vec<&Traj> = eps.iter().map(|(e, _)| &e.traj).collect();
        let (err_mpc, _) = open_loop_error(&*model, &fresh, s1.eval.horizon, s1.eval.segments, &geo);
        for r in &err_mpc {
            st.errors_mpc.push([iter as f64, r[0], r[1], r[2], r[3], r[4], r[5], r[6]]);
        }
        for (e, (ep, _)) in eps.into_iter().enumerate() {
            let mut t = ep.traj;
            let u = derive(cfg.seed, "s1-split", iter as u64, e as u64) as f64 / u64::MAX as f64;
            t.val = u < s1.val_fraction;
            st.d_rl.push(t);
        }
        let e1 = err.first().copied().unwrap_or([f64::NAN; 7]);
        let eh = err.last().copied().unwrap_or([f64::NAN; 7]);
        st.rows.push(vec![
            iter as f64,
            train.len() as f64,
            last.train,
            last.val,
            e1[1],
            eh[1],
            eh[2],
            eh[4],
            rm,
            rs,
            rand_m,
            dist_m,
            viol as f64,
        ]);
        st.iter = iter;
        // D_RL as a dataset file for users, then the checkpoint (the commit point).
        crate::run::write_atomic(&ctx.dir.path("datasets/d_rl.bin"), &data::encode_trajs(&st.d_rl))?;
        let secs = t0.elapsed().as_secs_f64();
        ctx.say(&format!(
            "stage 1 iter {iter}/{}: {} samples, loss train {:.5} val {:.5}, tip error 1-step {:.2} mm {}-step {:.1} mm, MPC return {rm:.2} ± {rs:.2} (random {rand_m:.2}), final dist {:.1} mm, {secs:.1} s",
            s1.maxiter,
            train.len(),
            last.train,
            last.val,
            e1[1] * 1e3,
            s1.eval.horizon,
            eh[1] * 1e3,
            dist_m * 1e3,
        ));
        ctx.commit(&format!("stage1_iter{iter:03}"), &st.encode(), &format!("stage1_iter{iter}"), secs)
            .context("stage 1")?;
    }
    Ok(st)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Profile;

    fn tiny() -> Config {
        let mut c = Config::profile(Profile::Embedded);
        c.dynamics.hidden = [16, 16];
        c.stage1.rand_rollouts = 20;
        c.stage1.rand_steps = 30;
        c.stage1.val_fraction = 0.2;
        c.stage1.eval.horizon = 5;
        c.stage1.eval.segments = 30;
        c
    }

    #[test]
    fn d_rand_is_split_by_trajectory_and_normalizes_to_unit_statistics() {
        let cfg = tiny();
        let (d, tally) = collect_random(&cfg).unwrap();
        assert_eq!((tally.episodes, tally.steps), (20, 600));
        assert_eq!(d.len(), 20);
        assert_eq!(d.iter().filter(|t| t.val).count(), 4);
        assert!(d.iter().all(|t| t.len() == 30));
        assert_eq!(d, collect_random(&cfg).unwrap().0);
        // The thread count does not change the data.
        let mut one = cfg.clone();
        one.threads = 1;
        assert_eq!((d.clone(), tally), collect_random(&one).unwrap());
        let st = initial_state(&cfg, &d, tally).unwrap();
        let (x, y) = data::dynamics_arrays(d.iter().filter(|t| !t.val), &st.input, &st.delta);
        assert_eq!(x.len(), 16 * 30 * 8);
        for (arr, w) in [(&x, 8usize), (&y, 4)] {
            for i in 0..w {
                let col: Vec<f64> = arr.iter().skip(i).step_by(w).map(|v| *v as f64).collect();
                let m = col.iter().sum::<f64>() / col.len() as f64;
                let s = (col.iter().map(|v| (v - m).powi(2)).sum::<f64>() / col.len() as f64).sqrt();
                assert!(m.abs() < 1e-4 && (s - 1.0).abs() < 1e-4, "column {i}: mean {m} std {s}");
            }
        }
    }

    #[test]
    fn ensemble_members_are_deterministic_distinct_and_learn_the_dynamics() {
        let mut cfg = tiny();
        cfg.stage1.epochs_initial = 200;
        cfg.stage1.batch_size = 64;
        cfg.stage3.ensemble = 1;
        let (d, t) = collect_random(&cfg).unwrap();
        let st = initial_state(&cfg, &d, t).unwrap();
        assert!(ensemble::<16, 16>(&cfg, &st, &d).unwrap().is_empty(), "E = 1: f_θ* alone");
        cfg.stage3.ensemble = 3;
        let a = ensemble::<16, 16>(&cfg, &st, &d).unwrap();
        let b = ensemble::<16, 16>(&cfg, &st, &d).unwrap();
        assert_eq!(a.len(), 2);
        assert!(a.iter().zip(&b).all(|(x, y)| **x == **y), "same seed, same members");
        assert!(a[0].net != a[1].net, "members differ (initialisation and bootstrap)");
        let mut one = cfg.clone();
        one.threads = 1;
        let c = ensemble::<16, 16>(&one, &st, &d).unwrap();
        assert!(a.iter().zip(&c).all(|(x, y)| **x == **y), "the thread count does not matter");
        // Each member predicts held-out transitions far better than "no change".
        let held: Vec<&Traj> = d.iter().filter(|t| t.val).collect();
        for m in &a {
            assert_eq!((&m.input, &m.delta), (&st.input, &st.delta), "f_θ*'s normalizers");
            let (mut err, mut still) = (0.0f64, 0.0f64);
            for tr in &held {
                for t in 0..tr.len() {
                    let s = ArmState::from_array(tr.states[t]);
                    let p = m.predict(&s, &tr.actions[t]).to_array();
                    let (now, next) = (tr.states[t], tr.states[t + 1]);
                    for ((p, a), b) in p.iter().zip(now).zip(next) {
                        err += ((p - b) as f64).powi(2);
                        still += ((a - b) as f64).powi(2);
                    }
                }
            }
            assert!(err < 0.5 * still, "member error {err} vs no-change {still}");
        }
    }

    #[test]
    fn one_step_error_is_per_joint_held_out_and_deterministic() {
        // A "no change" model (zero net, identity normalizers) against a known motion: joint 1
        // moves 0.01 rad and speeds up by 0.5 rad/s per step, joint 2 by 0.002 and 0.1; one
        // step of joint 1 is a hundred times off.
        let mut m = boxed_zeroed::<LearnedDynamics<16, 16>>();
        m.input = Normalizer::IDENTITY;
        m.delta = Normalizer::IDENTITY;
        let mut t = Traj { states: vec![[0.0; 4]; 201], actions: vec![[0.0; 2]; 200], val: true };
        for (k, s) in t.states.iter_mut().enumerate() {
            let k = k as f32;
            *s = [0.01 * k, 0.002 * k, 0.5 * k, 0.1 * k];
        }
        let e = one_step_error(&*m, &[&t]);
        let close = |a: f64, b: f64| (a - b).abs() < 1e-5 * b.max(1.0);
        assert_eq!(e.transitions, 200);
        assert!(close(e.q_max[0], 0.01) && close(e.q_max[1], 0.002), "{e:?}");
        assert!(close(e.qd_max[0], 0.5) && close(e.qd_max[1], 0.1), "{e:?}");
        t.states[101][0] += 1.0;
        let e = one_step_error(&*m, &[&t]);
        // Two of 200 steps off (into and out of the bad state): the largest error is theirs,
        // the 99th percentile (the 198th smallest) is not.
        assert!(close(e.eps_q(), 1.01) && close(e.p99_q(), 0.01), "{e:?}");
        assert!(
            close(e.q_max[1], 0.002) && close(e.eps_qd(), 0.5),
            "joint 2 and the speeds unchanged: {e:?}"
        );
        // Twelve of 300: the 99th percentile is an outlier's too.
        let mut more = t.clone();
        more.states.truncate(101);
        more.actions.truncate(100);
        for s in more.states.iter_mut().skip(10).step_by(20) {
            s[0] += 2.0;
        }
        let f = one_step_error(&*m, &[&t, &more]);
        assert!(close(f.eps_q(), 2.01) && f.p99_q() > 1.0, "{f:?}");
        assert_eq!(f, one_step_error(&*m, &[&t, &more]), "deterministic");
        assert!(f.json().starts_with("{\"transitions\": 300, \"eps_q_rad\": 2.0"), "{}", f.json());
        // The simulator's own step as the model: only f32 rounding is left.
        let cfg = tiny();
        let (d, tally) = collect_random(&cfg).unwrap();
        let sim = crate::bridge::SimModel::new(crate::sim::Arm::new(episodes::task_config(&cfg).arm));
        let held: Vec<&Traj> = d.iter().filter(|t| t.val).collect();
        let p = one_step_error(&sim, &held);
        assert_eq!(p.transitions, 4 * 30);
        assert!(p.eps_q() < 1e-5 && p.eps_qd() < 1e-3, "{p:?}");
        // The held-out sources: disjoint, none trained on; the last iteration's episodes whole.
        let mut st = initial_state(&cfg, &d, tally).unwrap();
        st.iter = 2;
        let ep = |val| Traj { states: vec![[0.0; 4]; 3], actions: vec![[0.0; 2]; 2], val };
        let n = cfg.stage1.episodes_per_iter;
        st.d_rl = (0..2 * n).map(|i| ep(i % 3 == 0)).collect();
        let [(a, x), (b, y), (c, z)] = held_out(&cfg, &st, &d);
        assert_eq!((a, b, c), ("d_rand_validation", "d_rl_validation", "final_mpc_episodes"));
        assert_eq!((x.len(), y.len(), z.len()), (4, (0..n).filter(|i| i % 3 == 0).count(), n));
        let (total, json) = one_step_error_json(&cfg, &sim, &st, &d);
        assert_eq!(total.transitions, 4 * 30 + 2 * (y.len() + z.len()));
        assert!(
            json.contains("\"by_source\": {\"d_rand_validation\": {\"transitions\": 120,")
                && json.ends_with("}}\n"),
            "{json}"
        );
    }

    #[test]
    fn open_loop_error_is_zero_for_a_perfect_model_and_grows_otherwise() {
        // A model whose prediction is "no change" against trajectories that do not move.
        let still = Traj { states: vec![[0.3, -0.2, 0.0, 0.0]; 11], actions: vec![[0.0; 2]; 10], val: true };
        let mut m = boxed_zeroed::<LearnedDynamics<16, 16>>();
        m.input = Normalizer::IDENTITY;
        m.delta = Normalizer::IDENTITY;
        let geo = SimGeometry::default();
        let (rows, ex) = open_loop_error(&*m, &[&still], 4, 5, &geo);
        assert_eq!(rows.len(), 4);
        assert!(rows.iter().all(|r| r[1..].iter().all(|v| *v == 0.0)));
        assert_eq!(ex.len(), EXAMPLES * 5 * 4);
        // Moving truth: errors grow with the horizon.
        let mut moving = still.clone();
        for (k, s) in moving.states.iter_mut().enumerate() {
            s[0] += 0.01 * k as f32;
        }
        let (rows, _) = open_loop_error(&*m, &[&moving], 4, 5, &geo);
        assert!(rows.windows(2).all(|w| w[1][1] > w[0][1] && w[1][4] > w[0][4]));
        assert!((rows[0][4] - 0.01).abs() < 1e-6);
        assert_eq!(percentile(&[1.0, 2.0, 3.0, 4.0], 0.95), 4.0);
        assert_eq!(percentile(&[1.0, 2.0, 3.0, 4.0], 0.5), 2.0);
    }
}
