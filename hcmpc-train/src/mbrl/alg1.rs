//! Alg. 1 on a system: D_RAND, then fit, MPC episodes, aggregation, per iteration.

use super::{Profile, ProfileName, RewardCost, Spec, SystemName};
use crate::deploy::episodes::{derive, par_map};
use crate::engine::systems::Env;
use crate::learn::data::{self, Dec, DecodeError, Enc};
use crate::learn::fit::{Samples, fit};
use crate::learn::nn::{Adam, Net};
use crate::report::table;
use crate::run::{RunDir, Stopped, write_atomic};
use anyhow::{Context, anyhow, bail};
use hcmpc_core::error::StepError;
use hcmpc_core::mlp::Activation;
use hcmpc_core::norm::Normalizer;
use hcmpc_core::rng::{ControlRng, SeedableRng, uniform};
use hcmpc_core::system::{
    Constraint, DeltaModel, RailStatus, RandomShooting, ShootingConfig, SystemModel, Unconstrained,
};
use std::path::PathBuf;

/// Magic of a checkpoint (`checkpoints/alg1_iterNNN.ckpt`).
pub const CKPT_MAGIC: &[u8; 8] = b"HCMPCA1S";
/// Prefix of the checkpoints' names.
pub const CKPT_PREFIX: &str = "alg1_iter";
/// Columns of `metrics/alg1.csv`, one row per iteration. `samples_fit`: the env transitions
/// of D_RAND ∪ D_RL when f_θ was fitted (its held-out part included); `samples`: with the
/// iteration's MPC episodes.
/// `one_step_rmse_*`: RMS over the state components of ŝ_{t+1} − s_{t+1} (raw units), on the
/// held-out trajectories and on the iteration's MPC episodes (not yet trained on). `*_steps`:
/// mean episode length (InvertedPendulum's alive steps). `max_abs_x`: the cart's largest |x|
/// per MPC episode, its mean and maximum (NaN without a cart).
pub const COLUMNS: [&str; 16] = [
    "iter",
    "samples_fit",
    "samples",
    "train_loss",
    "val_loss",
    "one_step_rmse_val",
    "one_step_rmse_mpc",
    "mpc_return_mean",
    "mpc_return_std",
    "mpc_steps_mean",
    "random_return_mean",
    "random_return_std",
    "random_steps_mean",
    "mpc_max_abs_x_mean",
    "mpc_max_abs_x_max",
    "mpc_refused_mean",
];
/// Columns of `metrics/alg1_episodes.csv` (`policy`: 1 = MPC, 0 = π_RAND); the `rail_*`
/// ones are the episode's [`RailTally`].
pub const EPISODE_COLUMNS: [&str; 10] = [
    "iter",
    "policy",
    "episode",
    "return",
    "steps",
    "max_abs_x",
    "rail_violations",
    "rail_worst_excess",
    "rail_brakes",
    "rail_uncertified",
];
/// Columns of `metrics/violations.csv`: per phase (`d_rand`, and each iteration's `mpc` and
/// `random` episodes) the env steps, the actual violations (steps that end with the cart
/// beyond `L − δ`, counted on the simulated cart), the largest `|x| − (L − δ)`, and the
/// shield's braked and uncertified periods. Only for a system with a rail.
pub const VIOLATION_COLUMNS: [&str; 8] =
    ["phase", "iter", "episodes", "steps", "violations", "worst_excess_m", "brakes", "uncertified"];

/// What the rail shield did over episodes (zero counts and a NaN excess without a rail).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RailTally {
    /// Env steps that ended with the cart beyond `L − δ`: actual violations.
    pub violations: usize,
    /// The largest `|x| − (L − δ)` over the states, m (NaN without a rail).
    pub worst_excess: f64,
    /// Periods the shield braked in place of the proposal (certified).
    pub brakes: usize,
    /// Periods nothing certified (the brake applied anyway).
    pub uncertified: usize,
}

/// A phase's episodes, env steps and rail tally.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhaseTally {
    /// Episodes.
    pub episodes: usize,
    /// Env steps.
    pub steps: usize,
    /// The rail shield's work.
    pub rail: RailTally,
}

impl RailTally {
    /// Nothing counted yet.
    pub const NONE: Self = Self { violations: 0, worst_excess: f64::NAN, brakes: 0, uncertified: 0 };

    /// Both tallies together.
    pub fn and(self, o: Self) -> Self {
        Self {
            violations: self.violations + o.violations,
            worst_excess: self.worst_excess.max(o.worst_excess),
            brakes: self.brakes + o.brakes,
            uncertified: self.uncertified + o.uncertified,
        }
    }
}

/// One trajectory `s_0, a_0, …, a_{T−1}, s_T` of a system.
#[derive(Clone, Debug, PartialEq)]
pub struct Rollout<const S: usize, const A: usize> {
    /// T + 1 states `[qpos, qvel]`.
    pub states: Vec<[f32; S]>,
    /// T actions.
    pub actions: Vec<[f32; A]>,
    /// Held out for validation.
    pub val: bool,
}

/// What an episode scored.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodeStats {
    /// Sum of the env's rewards.
    pub ret: f64,
    /// Env steps.
    pub steps: usize,
    /// The cart's largest |x| over the episode's states (NaN without a cart).
    pub max_abs_x: f64,
    /// Mean of the planner's refused candidates per step (0 for π_RAND).
    pub refused: f64,
    /// Wall time spent planning, s (not reproducible; timing only).
    pub plan_seconds: f64,
    /// The rail shield's work, for a system with a rail.
    pub rail: RailTally,
    /// A cart-pole's pole at the end, its angle from upright wrapped to `[0, π]` (NaN for
    /// other systems).
    pub final_angle: f64,
}

/// A cart-pole's pole angle from upright, `|θ|` wrapped to `[0, π]` (`qpos = [x, θ]`, θ = 0
/// upright); NaN for a system without a cart.
pub fn upright_error<const S: usize, const A: usize, const F: usize>(
    spec: &Spec<S, A, F>,
    qpos: &[f64],
) -> f64 {
    match (spec.system.rail_half_length, spec.system.nq, qpos.get(1)) {
        (Some(_), 2, Some(&t)) => t.sin().atan2(t.cos()).abs(),
        _ => f64::NAN,
    }
}

/// Everything after `iter` completed iterations.
#[derive(Clone, Debug, PartialEq)]
pub struct State<const S: usize, const A: usize, const F: usize> {
    /// Completed iterations.
    pub iter: usize,
    /// f_θ's training network.
    pub net: Net,
    /// Its optimiser state (warm start across iterations).
    pub adam: Adam,
    /// Normalizer of the features (from D_RAND's training part, fixed).
    pub input: Normalizer<F>,
    /// Normalizer of the state changes.
    pub delta: Normalizer<S>,
    /// D_RL: the MPC episodes aggregated so far.
    pub d_rl: Vec<Rollout<S, A>>,
    /// One row per iteration, [`COLUMNS`].
    pub rows: Vec<Vec<f64>>,
    /// [`EPISODE_COLUMNS`] rows.
    pub episodes: Vec<[f64; 10]>,
    /// `[iter, epoch, train, val]` per epoch.
    pub epochs: Vec<[f64; 4]>,
    /// `[iter, wall seconds, µs per MPC step]` per iteration (not reproducible).
    pub timing: Vec<[f64; 3]>,
}

fn encode_rollouts<const S: usize, const A: usize>(e: &mut Enc, r: &[Rollout<S, A>]) {
    e.usize(r.len());
    for t in r {
        e.bool(t.val);
        e.f32s(t.states.as_flattened());
        e.f32s(t.actions.as_flattened());
    }
}

fn rows_of<const N: usize>(v: Vec<f32>, what: &'static str) -> Result<Vec<[f32; N]>, DecodeError> {
    if !v.len().is_multiple_of(N) {
        return Err(DecodeError::Chunks { what, got: v.len(), of: N });
    }
    Ok(v.as_chunks::<N>().0.to_vec())
}

/// `v` as rows of `N` (a checkpoint's flattened table), refused when it does not divide.
pub(super) fn table<const N: usize>(v: Vec<f64>, what: &'static str) -> Result<Vec<[f64; N]>, DecodeError> {
    if !v.len().is_multiple_of(N) {
        return Err(DecodeError::Chunks { what, got: v.len(), of: N });
    }
    Ok(v.as_chunks::<N>().0.to_vec())
}

impl<const S: usize, const A: usize, const F: usize> State<S, A, F> {
    /// The checkpoint's bytes.
    pub fn encode(&self) -> Vec<u8> {
        let mut e = Enc::new(CKPT_MAGIC);
        for n in [S, A, F, self.iter] {
            e.usize(n);
        }
        self.net.encode(&mut e);
        self.adam.encode(&mut e);
        e.normalizer(&self.input);
        e.normalizer(&self.delta);
        encode_rollouts(&mut e, &self.d_rl);
        e.usize(self.rows.len());
        self.rows.iter().for_each(|r| e.f64s(r));
        e.f64s(self.episodes.as_flattened());
        e.f64s(self.epochs.as_flattened());
        e.f64s(self.timing.as_flattened());
        e.finish()
    }

    /// Reads a checkpoint, checking it whole (and that it is of this layout).
    pub fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        let mut d = Dec::new(bytes, CKPT_MAGIC)?;
        for (what, want) in [("state size", S), ("action size", A), ("feature count", F)] {
            let got = d.usize()?;
            if got != want {
                return Err(DecodeError::Count { what, got, want });
            }
        }
        let iter = d.usize()?;
        let net = Net::decode(&mut d)?;
        if net.sizes().first() != Some(&F) || net.sizes().last() != Some(&S) {
            return Err(DecodeError::Count { what: "network inputs", got: net.inputs(), want: F });
        }
        let adam = Adam::decode(&mut d, net.len())?;
        let input = d.normalizer()?;
        let delta = d.normalizer()?;
        let n = d.usize()?;
        let mut d_rl = Vec::new();
        for _ in 0..n {
            let val = d.bool()?;
            let states = rows_of::<S>(d.f32s()?, "states")?;
            let actions = rows_of::<A>(d.f32s()?, "actions")?;
            if states.len() != actions.len() + 1 {
                return Err(DecodeError::Trajectory);
            }
            d_rl.push(Rollout { states, actions, val });
        }
        let rows_n = d.usize()?;
        if rows_n != iter {
            return Err(DecodeError::Rows { rows: rows_n, iters: iter });
        }
        let rows = (0..rows_n).map(|_| d.f64s()).collect::<Result<Vec<_>, _>>()?;
        if let Some(r) = rows.iter().find(|r| r.len() != COLUMNS.len()) {
            return Err(DecodeError::Count { what: "metric row", got: r.len(), want: COLUMNS.len() });
        }
        let episodes = table::<10>(d.f64s()?, "episodes")?;
        let epochs = table::<4>(d.f64s()?, "epochs")?;
        let timing = table::<3>(d.f64s()?, "timing")?;
        d.end()?;
        Ok(Self { iter, net, adam, input, delta, d_rl, rows, episodes, epochs, timing })
    }

    /// The core's f_θ with these parameters (allocated zeroed on the heap, loaded in place).
    pub fn model<const H1: usize, const H2: usize>(
        &self,
        spec: &Spec<S, A, F>,
    ) -> anyhow::Result<Box<DeltaModel<S, A, F, H1, H2>>> {
        let mut m = hcmpc_core::zeroable::boxed::<DeltaModel<S, A, F, H1, H2>>();
        self.net.write_mlp(m.net_mut()).map_err(|e| anyhow!("{}: f_θ: {e}", spec.system.name))?;
        m.set_layout(self.input.clone(), self.delta.clone(), spec.features)
            .map_err(|e| anyhow!("{}: f_θ's layout refused: {e:?}", spec.system.name))?;
        if !m.is_valid() {
            bail!("{}: f_θ diverged (non-finite weights)", spec.system.name);
        }
        Ok(m)
    }
}

/// One episode on `env` from the reset of `seed`, at most `max_steps` env steps (and the
/// system's episode length), `act` choosing each action from the model's state.
pub fn episode<const S: usize, const A: usize, const F: usize>(
    spec: &Spec<S, A, F>,
    env: &mut Env,
    seed: u64,
    max_steps: usize,
    mut act: impl FnMut(&[f32; S]) -> anyhow::Result<([f32; A], u32)>,
) -> anyhow::Result<(Rollout<S, A>, EpisodeStats)> {
    let (r, s, _) = episode_until(spec, env, seed, max_steps, |s| act(s).map(Some))?;
    Ok((r, s))
}

/// [`episode`] whose `act` may end it before acting (`None`: Alg. 2's failure, which ends
/// the episode where the system is), with each step's reward.
pub fn episode_until<const S: usize, const A: usize, const F: usize>(
    spec: &Spec<S, A, F>,
    env: &mut Env,
    seed: u64,
    max_steps: usize,
    mut act: impl FnMut(&[f32; S]) -> anyhow::Result<Option<([f32; A], u32)>>,
) -> anyhow::Result<(Rollout<S, A>, EpisodeStats, Vec<f64>)> {
    env.reset(seed).with_context(|| format!("{}: reset {seed}", spec.system.name))?;
    let cart = spec.system.rail_half_length.is_some();
    let x_of = |env: &Env| if cart { env.qpos().first().map_or(f64::NAN, |x| x.abs()) } else { f64::NAN };
    let mut s = spec.state(env.qpos(), env.qvel());
    let (mut states, mut actions) = (vec![s], Vec::new());
    let (mut ret, mut max_abs_x, mut refused, mut plan) = (0.0, x_of(env), 0u64, 0.0);
    let mut rail = RailTally::NONE;
    let excess = |env: &Env, r: &crate::engine::systems::CartPoleRail| {
        r.excess(env.qpos().first().copied().unwrap_or(f64::NAN))
    };
    if let Some(r) = &spec.rail {
        rail.worst_excess = excess(env, r);
    }
    let mut action = vec![0.0f64; A];
    let mut rewards = Vec::new();
    for _ in 0..max_steps {
        let t0 = std::time::Instant::now();
        let Some((mut a, r)) = act(&s)? else { break };
        plan += t0.elapsed().as_secs_f64();
        refused += u64::from(r);
        // Every action the system gets passes the rail shield, whoever proposed it; the
        // trajectory records what was applied.
        if let (Some(r), Some(u)) = (&spec.rail, a.first_mut()) {
            let d = r.shield(env.qpos(), env.qvel(), *u);
            match d.status {
                RailStatus::Proposed => {}
                RailStatus::Brake => rail.brakes += 1,
                RailStatus::Uncertified => rail.uncertified += 1,
            }
            *u = d.action;
        }
        for (x, v) in action.iter_mut().zip(a) {
            *x = v as f64;
        }
        let step =
            env.step(&action).with_context(|| format!("{}: step {}", spec.system.name, actions.len() + 1))?;
        ret += step.reward;
        rewards.push(step.reward);
        s = spec.state(env.qpos(), env.qvel());
        states.push(s);
        actions.push(a);
        max_abs_x = max_abs_x.max(x_of(env));
        if let Some(r) = &spec.rail {
            let e = excess(env, r);
            rail.worst_excess = rail.worst_excess.max(e);
            rail.violations += usize::from(e > 0.0 || e.is_nan());
        }
        if step.terminated || step.truncated {
            break;
        }
    }
    let steps = actions.len();
    let stats = EpisodeStats {
        ret,
        steps,
        max_abs_x,
        refused: refused as f64 / steps.max(1) as f64,
        plan_seconds: plan,
        rail,
        final_angle: upright_error(spec, env.qpos()),
    };
    Ok((Rollout { states, actions, val: false }, stats, rewards))
}

/// A π_RAND episode: each action uniform in the range, drawn from `act_seed`.
pub fn random_episode<const S: usize, const A: usize, const F: usize>(
    spec: &Spec<S, A, F>,
    env: &mut Env,
    env_seed: u64,
    act_seed: u64,
    max_steps: usize,
) -> anyhow::Result<(Rollout<S, A>, EpisodeStats)> {
    let (low, high) = spec.bounds();
    let mut rng = ControlRng::seed_from_u64(act_seed);
    episode(spec, env, env_seed, max_steps, |_| {
        Ok((core::array::from_fn(|i| uniform(&mut rng, low[i], high[i])), 0))
    })
}

/// The planner of a profile: K, H, the hold, the system's action range, the middle of it as fallback.
pub fn planner<const S: usize, const A: usize, const F: usize>(
    spec: &Spec<S, A, F>,
    p: &Profile,
) -> anyhow::Result<RandomShooting<A>> {
    let (low, high) = spec.bounds();
    let fallback = core::array::from_fn(|i| 0.5 * (low[i] + high[i]));
    RandomShooting::new(ShootingConfig {
        candidates: p.candidates,
        horizon: p.horizon,
        hold: p.hold,
        low,
        high,
        fallback,
    })
    .map_err(|e| anyhow!("{}: planner settings refused: {e:?}", spec.system.name))
}

/// One MPC decision from state `s` (the core's random shooting through f_θ under the
/// system's reward): the action and the candidates refused; a refused state is the core's
/// [`StepError`].
pub fn mpc_action<const S: usize, const A: usize, M: SystemModel<S, A> + ?Sized>(
    planner: &RandomShooting<A>,
    model: &M,
    cost: &RewardCost<'_>,
    s: &[f32; S],
    rng: &mut ControlRng,
) -> Result<([f32; A], u32), StepError> {
    mpc_action_within(planner, model, cost, &Unconstrained, s, rng)
}

/// [`mpc_action`] keeping the predicted states within `constraint` (a rail's set).
pub fn mpc_action_within<const S: usize, const A: usize, M, G>(
    planner: &RandomShooting<A>,
    model: &M,
    cost: &RewardCost<'_>,
    constraint: &G,
    s: &[f32; S],
    rng: &mut ControlRng,
) -> Result<([f32; A], u32), StepError>
where
    M: SystemModel<S, A> + ?Sized,
    G: Constraint<S> + ?Sized,
{
    let d = planner.step(model, cost, constraint, s, rng)?;
    Ok((d.action, d.refused))
}

/// The planner's constraint of a system: for a cart on a rail, its set on the cart's position
/// (state 0) and velocity (state `nq`) and the pole's admitted rate (state `nq + 1`); or none.
pub fn constraint_of<const S: usize, const A: usize, const F: usize>(
    spec: &Spec<S, A, F>,
) -> Box<dyn Constraint<S> + Sync + '_> {
    let nq = spec.system.nq;
    match &spec.rail {
        Some(r) => Box::new(r.constraint(0, nq, nq + 1)),
        None => Box::new(Unconstrained),
    }
}

/// D_RAND: `rand_rollouts` π_RAND rollouts, deterministic in the seed; a seeded choice of
/// whole rollouts is held out.
pub fn collect_random<const S: usize, const A: usize, const F: usize>(
    spec: &Spec<S, A, F>,
    p: &Profile,
    seed: u64,
) -> anyhow::Result<Vec<Rollout<S, A>>> {
    Ok(collect_random_tallied(spec, p, seed)?.0)
}

/// [`collect_random`] and the rail shield's work over D_RAND.
pub fn collect_random_tallied<const S: usize, const A: usize, const F: usize>(
    spec: &Spec<S, A, F>,
    p: &Profile,
    seed: u64,
) -> anyhow::Result<(Vec<Rollout<S, A>>, PhaseTally)> {
    let out = par_map(p.rand_rollouts, p.threads, |r| {
        let mut env = Env::new(spec.system.clone())?;
        let r = r as u64;
        random_episode(
            spec,
            &mut env,
            derive(seed, "alg1-rand-env", r, 0),
            derive(seed, "alg1-rand-act", r, 0),
            p.rand_steps,
        )
    });
    let out = out.into_iter().collect::<anyhow::Result<Vec<_>>>().context("D_RAND")?;
    let tally = PhaseTally {
        episodes: out.len(),
        steps: out.iter().map(|(_, s)| s.steps).sum(),
        rail: out.iter().fold(RailTally::NONE, |t, (_, s)| t.and(s.rail)),
    };
    let mut d: Vec<Rollout<S, A>> = out.into_iter().map(|(t, _)| t).collect();
    hold_out(&mut d, p.val_fraction, seed, 0);
    Ok((d, tally))
}

/// Marks `round(fraction · n)` of the rollouts, a seeded choice, as held out.
fn hold_out<const S: usize, const A: usize>(d: &mut [Rollout<S, A>], fraction: f64, seed: u64, iter: u64) {
    let n_val = ((d.len() as f64) * fraction).round() as usize;
    let mut keyed: Vec<(u64, usize)> =
        (0..d.len()).map(|i| (derive(seed, "alg1-split", iter, i as u64), i)).collect();
    keyed.sort_unstable();
    for (_, i) in keyed.into_iter().take(n_val) {
        d[i].val = true;
    }
}

/// Normalized training arrays (features through the core's `FeatureMap`, eq. 2.3) of the
/// chosen rollouts.
fn arrays<'a, const S: usize, const A: usize, const F: usize>(
    spec: &Spec<S, A, F>,
    input: &Normalizer<F>,
    delta: &Normalizer<S>,
    trajs: impl Iterator<Item = &'a Rollout<S, A>>,
) -> Samples {
    let (mut x, mut y) = (Vec::new(), Vec::new());
    for tr in trajs {
        for (t, a) in tr.actions.iter().enumerate() {
            let (s, n) = (&tr.states[t], &tr.states[t + 1]);
            x.extend_from_slice(&input.normalize(&spec.features.raw(s, a)));
            let d: [f32; S] = core::array::from_fn(|i| n[i] - s[i]);
            y.extend_from_slice(&delta.normalize(&d));
        }
    }
    Samples::new(x, y, F, S)
}

/// Fresh state: normalizers from D_RAND's training part, a seeded initialisation.
pub fn initial_state<const S: usize, const A: usize, const F: usize>(
    spec: &Spec<S, A, F>,
    p: &Profile,
    seed: u64,
    d_rand: &[Rollout<S, A>],
) -> anyhow::Result<State<S, A, F>> {
    let (mut feats, mut deltas) = (Vec::new(), Vec::new());
    for tr in d_rand.iter().filter(|t| !t.val) {
        for (t, a) in tr.actions.iter().enumerate() {
            let (s, n) = (&tr.states[t], &tr.states[t + 1]);
            feats.push(spec.features.raw(s, a));
            deltas.push(core::array::from_fn::<f32, S, _>(|i| n[i] - s[i]));
        }
    }
    let name = spec.system.name;
    let input = data::normalizer(&feats, p.epsilon).map_err(|e| anyhow!("{name}: D_RAND features: {e}"))?;
    let delta = data::normalizer(&deltas, p.epsilon).map_err(|e| anyhow!("{name}: D_RAND deltas: {e}"))?;
    let [h1, h2] = p.hidden;
    let mut net = Net::new(&[F, h1, h2, S], Activation::Relu, Activation::Identity);
    net.init(&mut ControlRng::seed_from_u64(derive(seed, "alg1-init", 0, 0)), 1.0);
    let adam = Adam::new(net.len(), p.learning_rate as f32);
    Ok(State {
        iter: 0,
        net,
        adam,
        input,
        delta,
        d_rl: vec![],
        rows: vec![],
        episodes: vec![],
        epochs: vec![],
        timing: vec![],
    })
}

/// RMS over the state components of `model`'s one-step error on every transition of `trajs`.
pub fn one_step_rmse<'a, const S: usize, const A: usize, M: SystemModel<S, A> + ?Sized>(
    model: &M,
    trajs: impl Iterator<Item = &'a Rollout<S, A>>,
) -> f64 {
    let (mut sum, mut n) = (0.0f64, 0usize);
    for tr in trajs {
        for (t, a) in tr.actions.iter().enumerate() {
            let p = model.predict(&tr.states[t], a);
            sum += p.iter().zip(&tr.states[t + 1]).map(|(p, s)| (*p as f64 - *s as f64).powi(2)).sum::<f64>();
            n += S;
        }
    }
    if n == 0 { f64::NAN } else { (sum / n as f64).sqrt() }
}

/// Mean and (population) standard deviation; NaN for none.
pub fn mean_std(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let v: Vec<f64> = v.collect();
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    (m, (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n).sqrt())
}

/// One Alg. 1 run: where, on what, how.
#[derive(Clone, Debug)]
pub struct Options {
    /// The system.
    pub system: SystemName,
    /// The profile's name (the run directory's and `alg1.toml`'s).
    pub profile_name: ProfileName,
    /// The hyperparameters.
    pub profile: Profile,
    /// Master seed.
    pub seed: u64,
    /// The run directory.
    pub dir: PathBuf,
    /// Print a line per iteration.
    pub verbose: bool,
    /// Stop (as if killed) once this many checkpoints were committed (the resume test's hook).
    pub stop_after: Option<usize>,
}

impl Options {
    /// `runs_dir/<system>-<profile>-s<seed>/`.
    pub fn default_dir(
        runs_dir: &std::path::Path,
        system: SystemName,
        profile: ProfileName,
        seed: u64,
    ) -> PathBuf {
        runs_dir.join(format!("{}-{}-s{seed}", system.name(), profile.name()))
    }

    /// The run's `alg1.toml`: what makes it this run (threads excluded: they change nothing).
    pub fn describe(&self) -> String {
        format!(
            "system = \"{}\"\nprofile = \"{}\"\nseed = {}\n{}",
            self.system.name(),
            self.profile_name.name(),
            self.seed,
            self.profile.to_toml()
        )
    }
}

/// What a finished run leaves: its metric rows, per-episode rows, and the iteration times.
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome {
    /// [`COLUMNS`] rows.
    pub rows: Vec<Vec<f64>>,
    /// [`EPISODE_COLUMNS`] rows.
    pub episodes: Vec<[f64; 10]>,
    /// D_RAND's episodes, env steps and rail tally.
    pub d_rand_rail: PhaseTally,
    /// `[iter, wall seconds, µs per MPC step]`.
    pub timing: Vec<[f64; 3]>,
}

/// Opens the run directory: a new one gets `alg1.toml`; an existing one must hold the same.
fn open(o: &Options) -> anyhow::Result<RunDir> {
    let dir = RunDir::new(&o.dir);
    dir.create()?;
    same_settings(&dir, "alg1.toml", &o.describe(), "another Alg. 1 run")?;
    Ok(dir)
}

/// The run's settings file `file`: written when it is new; refused, naming the first line that
/// differs, when it holds other settings than `want` (`what` says whose).
pub fn same_settings(dir: &RunDir, file: &str, want: &str, what: &str) -> anyhow::Result<()> {
    let p = dir.path(file);
    if !p.exists() {
        return write_atomic(&p, want.as_bytes());
    }
    let have = String::from_utf8(dir.read(&p)?).with_context(|| format!("{}: not text", p.display()))?;
    if have != want {
        let diff = have
            .lines()
            .zip(want.lines())
            .find(|(a, b)| a != b)
            .map(|(a, b)| format!("{a:?} here, {b:?} asked"));
        bail!(
            "{} holds {what} ({}); choose another --name or remove it",
            p.display(),
            diff.unwrap_or_else(|| "a different length".into())
        );
    }
    Ok(())
}

/// Runs (or resumes) Alg. 1 with f_θ's hidden sizes `H1, H2`.
pub fn run_with<
    const S: usize,
    const A: usize,
    const F: usize,
    const P: usize,
    const H1: usize,
    const H2: usize,
>(
    spec: &Spec<S, A, F>,
    o: &Options,
) -> anyhow::Result<Outcome> {
    let p = &o.profile;
    let name = spec.system.name;
    if p.hidden != [H1, H2] {
        bail!("{name}: profile hidden sizes {:?} run as [{H1}, {H2}]", p.hidden);
    }
    if p.iterations == 0 || p.mpc_episodes == 0 || p.rand_rollouts == 0 || p.batch_size == 0 {
        bail!(
            "{name}: the profile needs at least one iteration, MPC episode, D_RAND rollout and a batch size"
        );
    }
    let dir = open(o)?;
    let (d_rand, d_rand_rail) = collect_random_tallied(spec, p, o.seed)?;
    let mut st = match dir.latest(CKPT_PREFIX)? {
        Some((_, path)) => {
            let s = State::<S, A, F>::decode(&dir.read(&path)?)
                .map_err(|e| anyhow!("{}: {e:?}", path.display()))?;
            if s.iter > p.iterations {
                bail!(
                    "{}: checkpoint of iteration {} exceeds the profile's {}",
                    path.display(),
                    s.iter,
                    p.iterations
                );
            }
            if s.iter < p.iterations && o.verbose {
                println!("{name}: resuming after iteration {}", s.iter);
            }
            s
        }
        None => initial_state(spec, p, o.seed, &d_rand)?,
    };
    let planner = planner(spec, p)?;
    let constraint = constraint_of(spec);
    let dt = Env::new(spec.system.clone())?.dt();
    let mut committed = 0usize;
    while st.iter < p.iterations {
        let iter = st.iter + 1;
        let t0 = std::time::Instant::now();
        // Fit on D_RAND ∪ D_RL (warm start: the previous iteration's weights and Adam state).
        let train = arrays(spec, &st.input, &st.delta, d_rand.iter().chain(&st.d_rl).filter(|t| !t.val));
        let val = arrays(spec, &st.input, &st.delta, d_rand.iter().chain(&st.d_rl).filter(|t| t.val));
        let samples_fit = d_rand.iter().chain(&st.d_rl).map(|t| t.actions.len()).sum::<usize>();
        let epochs = if iter == 1 { p.epochs_initial } else { p.epochs };
        let losses = fit(
            &mut st.net,
            &mut st.adam,
            &train,
            &val,
            epochs,
            p.batch_size,
            derive(o.seed, "alg1-fit", iter as u64, 0),
            |_, _| {},
        );
        for (e, l) in losses.iter().enumerate() {
            st.epochs.push([iter as f64, (e + 1) as f64, l.train, l.val]);
        }
        let last = losses.last().map_or((f64::NAN, f64::NAN), |l| (l.train, l.val));
        let model = st.model::<H1, H2>(spec)?;
        let rmse_val = one_step_rmse(&*model, d_rand.iter().chain(&st.d_rl).filter(|t| t.val));
        // MPC episodes (the core's planner) and π_RAND for reference, one Env per task.
        let n_mpc = p.mpc_episodes;
        let steps = p.mpc_steps.min(spec.system.episode_steps);
        let runs = par_map(n_mpc + p.random_episodes, p.threads, |k| {
            let mut env = Env::new(spec.system.clone())?;
            if k < n_mpc {
                let k = k as u64;
                let cost = RewardCost::new(&spec.system, dt);
                let mut rng = ControlRng::seed_from_u64(derive(o.seed, "alg1-mpc-act", iter as u64, k));
                episode(spec, &mut env, derive(o.seed, "alg1-mpc-env", iter as u64, k), steps, |s| {
                    mpc_action_within(&planner, &*model, &cost, &*constraint, s, &mut rng)
                        .map_err(|e| anyhow!("{name}: MPC step refused: {e:?}"))
                })
            } else {
                let k = (k - n_mpc) as u64;
                let (env_seed, act_seed) = (
                    derive(o.seed, "alg1-ref-env", iter as u64, k),
                    derive(o.seed, "alg1-ref-act", iter as u64, k),
                );
                random_episode(spec, &mut env, env_seed, act_seed, steps)
            }
        });
        let runs = runs
            .into_iter()
            .collect::<anyhow::Result<Vec<_>>>()
            .with_context(|| format!("iteration {iter}"))?;
        let (mpc, random) = runs.split_at(n_mpc);
        let mut fresh: Vec<Rollout<S, A>> = mpc.iter().map(|(t, _)| t.clone()).collect();
        let rmse_mpc = one_step_rmse(&*model, fresh.iter());
        hold_out(&mut fresh, p.val_fraction, o.seed, iter as u64);
        let samples = samples_fit + fresh.iter().map(|t| t.actions.len()).sum::<usize>();
        st.d_rl.extend(fresh);
        for (policy, set) in [(1.0, mpc), (0.0, random)] {
            for (e, (_, s)) in set.iter().enumerate() {
                let r = s.rail;
                st.episodes.push([
                    iter as f64,
                    policy,
                    e as f64,
                    s.ret,
                    s.steps as f64,
                    s.max_abs_x,
                    r.violations as f64,
                    r.worst_excess,
                    r.brakes as f64,
                    r.uncertified as f64,
                ]);
            }
        }
        let (m_ret, m_std) = mean_std(mpc.iter().map(|(_, s)| s.ret));
        let (r_ret, r_std) = mean_std(random.iter().map(|(_, s)| s.ret));
        let m_steps = mean_std(mpc.iter().map(|(_, s)| s.steps as f64)).0;
        let r_steps = mean_std(random.iter().map(|(_, s)| s.steps as f64)).0;
        let x_mean = mean_std(mpc.iter().map(|(_, s)| s.max_abs_x)).0;
        let x_max = mpc.iter().map(|(_, s)| s.max_abs_x).fold(f64::NAN, f64::max);
        let refused = mean_std(mpc.iter().map(|(_, s)| s.refused)).0;
        st.rows.push(vec![
            iter as f64,
            samples_fit as f64,
            samples as f64,
            last.0,
            last.1,
            rmse_val,
            rmse_mpc,
            m_ret,
            m_std,
            m_steps,
            r_ret,
            r_std,
            r_steps,
            x_mean,
            x_max,
            refused,
        ]);
        let plan: f64 = mpc.iter().map(|(_, s)| s.plan_seconds).sum();
        let plan_steps: usize = mpc.iter().map(|(_, s)| s.steps).sum();
        let us = 1e6 * plan / plan_steps.max(1) as f64;
        let secs = t0.elapsed().as_secs_f64();
        st.timing.push([iter as f64, secs, us]);
        st.iter = iter;
        write_atomic(&dir.checkpoint(&format!("{CKPT_PREFIX}{iter:03}")), &st.encode())?;
        append_timing(&dir, iter, secs, us)?;
        write_outputs(&dir, o, &st, spec, d_rand_rail)?;
        if o.verbose {
            println!(
                "{name} iter {iter}: samples {samples}, val loss {:.4}, MPC return {m_ret:.2} ± {m_std:.2} ({m_steps:.0} steps), π_RAND {r_ret:.2}, {us:.0} µs per MPC step, {secs:.1} s",
                last.1
            );
        }
        committed += 1;
        if o.stop_after.is_some_and(|n| committed >= n) {
            return Err(Stopped(committed).into());
        }
    }
    write_outputs(&dir, o, &st, spec, d_rand_rail)?;
    super::hybrid::run::<S, A, F, P, H1, H2>(spec, o, &dir, &st, d_rand_rail)?;
    Ok(Outcome { rows: st.rows, episodes: st.episodes, d_rand_rail, timing: st.timing })
}

fn append_timing(dir: &RunDir, iter: usize, secs: f64, us: f64) -> anyhow::Result<()> {
    dir.time(&format!("alg1_iter{iter:03}"), secs)?;
    dir.time(&format!("alg1_iter{iter:03}_mpc_step_us"), us)
}

/// `metrics/alg1.csv`, `alg1_episodes.csv`, `alg1_epochs.csv`, `plots/alg1_return.png`,
/// `report.md`.
fn write_outputs<const S: usize, const A: usize, const F: usize>(
    dir: &RunDir,
    o: &Options,
    st: &State<S, A, F>,
    spec: &Spec<S, A, F>,
    d_rand_rail: PhaseTally,
) -> anyhow::Result<()> {
    if spec.rail.is_some() {
        write_atomic(&dir.path("metrics/violations.csv"), violations_csv(st, d_rand_rail).as_bytes())?;
    }
    write_atomic(&dir.path("metrics/alg1.csv"), table::csv(&COLUMNS, st.rows.iter().cloned()).as_bytes())?;
    write_atomic(
        &dir.path("metrics/alg1_episodes.csv"),
        table::csv(&EPISODE_COLUMNS, st.episodes.iter().map(|r| r.to_vec())).as_bytes(),
    )?;
    write_atomic(
        &dir.path("metrics/alg1_epochs.csv"),
        table::csv(&["iter", "epoch", "train_loss", "val_loss"], st.epochs.iter().map(|r| r.to_vec()))
            .as_bytes(),
    )?;
    super::report::plot(&dir.path("plots/alg1_return.png"), o, &st.rows)?;
    write_atomic(
        &dir.path("report.md"),
        super::report::markdown(o, &st.rows, &st.episodes, &st.timing).as_bytes(),
    )
}

/// `metrics/violations.csv` ([`VIOLATION_COLUMNS`]).
pub fn violations_csv<const S: usize, const A: usize, const F: usize>(
    st: &State<S, A, F>,
    d_rand: PhaseTally,
) -> String {
    let mut out = VIOLATION_COLUMNS.join(",");
    out.push('\n');
    let line = |phase: &str, iter: usize, p: PhaseTally| {
        let t = p.rail;
        format!(
            "{phase},{iter},{},{},{},{},{},{}\n",
            p.episodes, p.steps, t.violations, t.worst_excess, t.brakes, t.uncertified
        )
    };
    out.push_str(&line("d_rand", 0, d_rand));
    for iter in 1..=st.iter {
        for (policy, phase) in [(1.0, "mpc"), (0.0, "random")] {
            let rows: Vec<&[f64; 10]> =
                st.episodes.iter().filter(|e| e[0] == iter as f64 && e[1] == policy).collect();
            let t = rows.iter().fold(RailTally::NONE, |t, e| {
                t.and(RailTally {
                    violations: e[6] as usize,
                    worst_excess: e[7],
                    brakes: e[8] as usize,
                    uncertified: e[9] as usize,
                })
            });
            let steps = rows.iter().map(|e| e[4] as usize).sum();
            out.push_str(&line(phase, iter, PhaseTally { episodes: rows.len(), steps, rail: t }));
        }
    }
    out
}
