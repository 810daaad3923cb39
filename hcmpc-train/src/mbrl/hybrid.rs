//! Stages 2 and 3 on a system, after Alg. 1 (`HybridProfile`): imitation of the stage-1
//! MPC, Alg. 2 with TRPO, and the held-out evaluation of the three stages' controllers.
//!
//! * Stage 2 (eq. 2.8, with DAgger): D* from the expert's episodes (the final f_θ's MPC, its
//!   planner kept within the system's constraint), each pair a state and the expert's
//!   proposal; μ_φ fit by behaviour cloning; then rounds of the policy's own episodes
//!   through the filter, every visited state labelled by the expert, refit warm.
//! * Stage 3 (Alg. 2): π_TRPO starts at μ_φ; each step the core's [`ImaginedFilter`] draws
//!   K trajectories from π_TRPO (or, with probability ρ, from π_primary = μ_φ) through f_θ,
//!   keeps those within the constraint, applies the first action of the first safe one; N_r
//!   new sets, and then a failure: the failure cost, and the episode ends where the system is.
//!   TRPO on the iteration's episodes (eq. 2.14), ρ decreased. HCMPC deploys the iterate
//!   that collected the best mean return (training episodes only).
//! * Evaluation: the same held-out episodes (their own seeds) for the MPC expert (the first
//!   `eval_mpc_episodes` of them), the imitation policy and π_TRPO, both through the filter
//!   (ρ = 0); a filter failure here applies μ(s) and goes on, as a controller would.
//!
//! Every action any of them proposes reaches the system through the rail shield (the
//! episode runner, [`super::alg1::episode_until`]); the ground truth counts the cart.

use super::alg1::{
    self, EpisodeStats, RailTally, Rollout, State as Alg1State, constraint_of, episode_until, mean_std,
    mpc_action_within,
};
use super::{HybridProfile, Options, RewardCost, Spec};
use crate::deploy::episodes::{derive, par_map};
use crate::engine::systems::Env;
use crate::learn::data::{self, Dec, DecodeError, Enc};
use crate::learn::fit::{Samples, fit};
use crate::learn::nn::{Adam, Net};
use crate::learn::trpo::baseline::LinearFeatureBaseline;
use crate::pipeline::stage3::update::{Batch, Settings, advantages_of, trpo_step};
use crate::report::table;
use crate::run::{RunDir, write_atomic};
use anyhow::{Context, anyhow, bail};
use hcmpc_core::mlp::Activation;
use hcmpc_core::norm::Normalizer;
use hcmpc_core::rng::{ControlRng, SeedableRng, bernoulli};
use hcmpc_core::system::{
    Constraint, DeltaModel, Feature, FeatureMap, ImaginedConfig, ImaginedFilter, ImaginedStatus, PolicyNet,
    RandomShooting,
};
use std::fmt::Write as _;

/// μ_φ's hidden width (two tanh layers).
pub const POLICY_HIDDEN: usize = 64;
/// The core's policy of a system.
pub type Policy<const S: usize, const P: usize, const A: usize> =
    PolicyNet<S, P, POLICY_HIDDEN, POLICY_HIDDEN, A>;

/// Magic of stage 2's checkpoint (`checkpoints/hybrid_stage2.ckpt`).
pub const S2_MAGIC: &[u8; 8] = b"HCMPCY2S";
/// Magic of stage 3's checkpoints (`checkpoints/hybrid_iterNNN.ckpt`).
pub const S3_MAGIC: &[u8; 8] = b"HCMPCY3S";
/// Prefix of stage 3's checkpoints.
pub const S3_PREFIX: &str = "hybrid_iter";
/// A pole within this of upright (rad) at the episode's end is a successful swing-up.
pub const UPRIGHT: f64 = 0.2;

/// Columns of `metrics/stage2.csv`: per fit, D*'s pairs, the losses, and the policy's
/// episodes of that round (through the filter).
pub const STAGE2_COLUMNS: [&str; 7] = [
    "round",
    "pairs",
    "train_loss",
    "val_loss",
    "policy_return_mean",
    "policy_final_angle_mean",
    "violations",
];
/// Columns of `metrics/stage3.csv`, one row per Alg. 2 iteration.
pub const STAGE3_COLUMNS: [&str; 13] = [
    "iter",
    "samples",
    "return_mean",
    "return_std",
    "final_angle_mean",
    "failures",
    "rejected_mean",
    "resampled_share",
    "rho",
    "kl",
    "violations",
    "brakes",
    "uncertified",
];
/// Columns of `metrics/evaluation.csv`, one row per held-out episode and controller
/// (`controller`: 0 the MPC expert, 1 the imitation policy, 2 HCMPC).
pub const EVAL_COLUMNS: [&str; 11] = [
    "controller",
    "episode",
    "return",
    "steps",
    "final_angle",
    "success",
    "violations",
    "worst_excess_m",
    "brakes",
    "uncertified",
    "filter_failures",
];
/// The controllers of the evaluation, by their `controller` number.
pub const CONTROLLERS: [&str; 3] = ["mpc", "imitation", "hcmpc"];

/// The policy's layout: the model's features without the actions.
pub fn policy_features<const S: usize, const A: usize, const F: usize, const P: usize>(
    spec: &Spec<S, A, F>,
) -> anyhow::Result<FeatureMap<P>> {
    let kept: Vec<Feature> =
        spec.features.features().iter().copied().filter(|f| !matches!(f, Feature::Action(_))).collect();
    let arr: [Feature; P] = kept.try_into().map_err(|v: Vec<Feature>| {
        anyhow!("{}: {} state features, the policy reads {P}", spec.system.name, v.len())
    })?;
    FeatureMap::new(arr, S, 0).map_err(|e| anyhow!("{}: policy layout refused: {e:?}", spec.system.name))
}

/// μ_φ's training network, `P → 64 → 64 → A`, tanh hidden, linear output.
fn policy_net<const P: usize, const A: usize>(seed: u64) -> Net {
    let mut net = Net::new(&[P, POLICY_HIDDEN, POLICY_HIDDEN, A], Activation::Tanh, Activation::Identity);
    net.init(&mut ControlRng::seed_from_u64(derive(seed, "hybrid-policy-init", 0, 0)), 0.01);
    net
}

/// The core's policy with these parameters.
fn core_policy<const S: usize, const P: usize, const A: usize>(
    net: &Net,
    norm: &Normalizer<P>,
    map: FeatureMap<P>,
) -> anyhow::Result<Box<Policy<S, P, A>>> {
    let mut p = hcmpc_core::zeroable::boxed::<Policy<S, P, A>>();
    net.write_mlp(p.net_mut()).map_err(|e| anyhow!("μ_φ: {e}"))?;
    p.set_layout(norm.clone(), map).map_err(|e| anyhow!("μ_φ's layout refused: {e:?}"))?;
    if !hcmpc_core::system::SystemPolicy::is_valid(&*p) {
        bail!("μ_φ diverged (non-finite weights)");
    }
    Ok(p)
}

/// The tallies of a set of episodes: `[episodes, steps, violations, worst excess, brakes,
/// uncertified]`.
fn tally(stats: &[EpisodeStats]) -> [f64; 6] {
    let r = stats.iter().fold(RailTally::NONE, |t, s| t.and(s.rail));
    [
        stats.len() as f64,
        stats.iter().map(|s| s.steps).sum::<usize>() as f64,
        r.violations as f64,
        r.worst_excess,
        r.brakes as f64,
        r.uncertified as f64,
    ]
}

/// Everything after stage 2.
#[derive(Clone, Debug, PartialEq)]
struct Stage2 {
    net: Net,
    norm: Vec<f32>,
    rows: Vec<Vec<f64>>,
    /// `[phase (0 expert, 1 DAgger learner, 2 policy), tally…]`.
    tallies: Vec<[f64; 7]>,
}

/// Everything after `iter` Alg. 2 iterations.
#[derive(Clone, Debug, PartialEq)]
struct Stage3 {
    iter: usize,
    net: Net,
    log_std: Vec<f64>,
    baseline: LinearFeatureBaseline,
    rho: f64,
    rows: Vec<Vec<f64>>,
    tallies: Vec<[f64; 6]>,
}

impl Stage2 {
    fn encode(&self) -> Vec<u8> {
        let mut e = Enc::new(S2_MAGIC);
        self.net.encode(&mut e);
        e.f32s(&self.norm);
        e.usize(self.rows.len());
        self.rows.iter().for_each(|r| e.f64s(r));
        e.f64s(self.tallies.as_flattened());
        e.finish()
    }
    fn decode(b: &[u8]) -> Result<Self, DecodeError> {
        let mut d = Dec::new(b, S2_MAGIC)?;
        let net = Net::decode(&mut d)?;
        let norm = d.f32s()?;
        let n = d.usize()?;
        let rows = (0..n).map(|_| d.f64s()).collect::<Result<Vec<_>, _>>()?;
        let tallies = alg1::table::<7>(d.f64s()?, "tallies")?;
        d.end()?;
        Ok(Self { net, norm, rows, tallies })
    }
}

impl Stage3 {
    fn encode(&self) -> Vec<u8> {
        let mut e = Enc::new(S3_MAGIC);
        e.usize(self.iter);
        self.net.encode(&mut e);
        e.f64s(&self.log_std);
        e.f64s(self.baseline.coeffs());
        e.f64(self.baseline.reg);
        e.f64(self.rho);
        e.usize(self.rows.len());
        self.rows.iter().for_each(|r| e.f64s(r));
        e.f64s(self.tallies.as_flattened());
        e.finish()
    }
    fn decode(b: &[u8]) -> Result<Self, DecodeError> {
        let mut d = Dec::new(b, S3_MAGIC)?;
        let iter = d.usize()?;
        let net = Net::decode(&mut d)?;
        let log_std = d.f64s()?;
        let coeffs = d.f64s()?;
        let reg = d.f64()?;
        let rho = d.f64()?;
        let n = d.usize()?;
        if n != iter {
            return Err(DecodeError::Rows { rows: n, iters: iter });
        }
        let rows = (0..n).map(|_| d.f64s()).collect::<Result<Vec<_>, _>>()?;
        let tallies = alg1::table::<6>(d.f64s()?, "tallies")?;
        d.end()?;
        Ok(Self {
            iter,
            net,
            log_std,
            baseline: LinearFeatureBaseline::from_coeffs(coeffs, reg),
            rho,
            rows,
            tallies,
        })
    }
}

/// The pieces every episode of the stages shares.
struct Kit<
    'a,
    const S: usize,
    const A: usize,
    const F: usize,
    const P: usize,
    const H1: usize,
    const H2: usize,
> {
    spec: &'a Spec<S, A, F>,
    h: &'a HybridProfile,
    model: &'a DeltaModel<S, A, F, H1, H2>,
    planner: RandomShooting<A>,
    constraint: Box<dyn Constraint<S> + Sync + 'a>,
    filter: ImaginedFilter<A>,
    map: FeatureMap<P>,
    dt: f64,
    seed: u64,
    threads: usize,
}

/// An expert episode: the states it visited, its proposals there, its stats.
type Demonstration<const S: usize, const A: usize> = (Vec<[f32; S]>, Vec<[f32; A]>, EpisodeStats);

/// One episode's record for TRPO: the policy inputs, the draws, the rewards (a failure's
/// cost on its own last entry).
struct Trace<const P: usize, const A: usize> {
    obs: Vec<[f32; P]>,
    draws: Vec<[f32; A]>,
    rewards: Vec<f64>,
    failed: bool,
    rejected: u64,
    resampled: usize,
    stats: EpisodeStats,
}

impl<'a, const S: usize, const A: usize, const F: usize, const P: usize, const H1: usize, const H2: usize>
    Kit<'a, S, A, F, P, H1, H2>
{
    /// The expert's proposal at `s` (the final f_θ's MPC within the constraint).
    fn expert(&self, cost: &RewardCost<'_>, s: &[f32; S], rng: &mut ControlRng) -> anyhow::Result<[f32; A]> {
        mpc_action_within(&self.planner, self.model, cost, &*self.constraint, s, rng)
            .map(|(a, _)| a)
            .map_err(|e| anyhow!("{}: MPC step refused: {e:?}", self.spec.system.name))
    }

    /// An expert episode: the states it visited and its proposals there.
    fn expert_episode(&self, env_seed: u64, act_seed: u64) -> anyhow::Result<Demonstration<S, A>> {
        let mut env = Env::new(self.spec.system.clone())?;
        let cost = RewardCost::new(&self.spec.system, self.dt);
        let mut rng = ControlRng::seed_from_u64(act_seed);
        let (mut states, mut labels) = (Vec::new(), Vec::new());
        let (_, stats, _) = episode_until(self.spec, &mut env, env_seed, self.h.steps, |s| {
            let a = self.expert(&cost, s, &mut rng)?;
            states.push(*s);
            labels.push(a);
            Ok(Some((a, 0)))
        })?;
        Ok((states, labels, stats))
    }

    /// A policy's episode through the filter (ρ = 0, failures apply μ(s) and go on): the
    /// visited states, the stats, the failures.
    fn policy_episode(
        &self,
        policy: &Policy<S, P, A>,
        env_seed: u64,
        act_seed: u64,
    ) -> anyhow::Result<(Rollout<S, A>, EpisodeStats, usize)> {
        let mut env = Env::new(self.spec.system.clone())?;
        let mut rng = ControlRng::seed_from_u64(act_seed);
        let mut failures = 0usize;
        let (r, stats, _) = episode_until(self.spec, &mut env, env_seed, self.h.steps, |s| {
            let d = self
                .filter
                .step(self.model, policy, &*self.constraint, s, &mut rng)
                .map_err(|e| anyhow!("{}: filter step refused: {e:?}", self.spec.system.name))?;
            failures += usize::from(d.status == ImaginedStatus::Failure);
            Ok(Some((d.action, d.rejected)))
        })?;
        Ok((r, stats, failures))
    }

    /// An Alg. 2 training episode.
    fn hcmpc_episode(
        &self,
        trpo: &Policy<S, P, A>,
        primary: &Policy<S, P, A>,
        rho: f64,
        env_seed: u64,
        act_seed: u64,
    ) -> anyhow::Result<Trace<P, A>> {
        let mut env = Env::new(self.spec.system.clone())?;
        let mut rng = ControlRng::seed_from_u64(act_seed);
        let (mut obs, mut draws) = (Vec::new(), Vec::new());
        let (mut failed, mut rejected, mut resampled) = (false, 0u64, 0usize);
        let (_, stats, mut rewards) = episode_until(self.spec, &mut env, env_seed, self.h.steps, |s| {
            let from_primary = bernoulli(&mut rng, rho as f32);
            let policy = if from_primary { primary } else { trpo };
            let d = self
                .filter
                .step(self.model, policy, &*self.constraint, s, &mut rng)
                .map_err(|e| anyhow!("{}: filter step refused: {e:?}", self.spec.system.name))?;
            obs.push(trpo.input_of(s));
            draws.push(d.draw);
            rejected += u64::from(d.rejected);
            match d.status {
                ImaginedStatus::Failure => {
                    failed = true;
                    Ok(None)
                }
                ImaginedStatus::Safe { round, .. } => {
                    resampled += usize::from(round > 0);
                    Ok(Some((d.action, d.rejected)))
                }
            }
        })?;
        if failed {
            rewards.push(self.h.failure_cost);
        }
        Ok(Trace { obs, draws, rewards, failed, rejected, resampled, stats })
    }

    /// The policy's normalizer and a fit of μ_φ on D*.
    fn fit_policy(
        &self,
        net: &mut Net,
        adam: &mut Adam,
        norm: &Normalizer<P>,
        pairs: &[([f32; S], [f32; A], bool)],
        epochs: usize,
        round: usize,
    ) -> (f64, f64) {
        let mut sets = [(Vec::new(), Vec::new()), (Vec::new(), Vec::new())];
        for (s, a, val) in pairs {
            let (x, y) = &mut sets[usize::from(*val)];
            x.extend_from_slice(&norm.normalize(&self.map.raw(s, &[0.0f32; 0])));
            y.extend_from_slice(a);
        }
        let [(tx, ty), (vx, vy)] = sets;
        let (train, val) = (Samples::new(tx, ty, P, A), Samples::new(vx, vy, P, A));
        let losses = fit(
            net,
            adam,
            &train,
            &val,
            epochs,
            self.h.bc_batch,
            derive(self.seed, "hybrid-bc", round as u64, 0),
            |_, _| {},
        );
        losses.last().map_or((f64::NAN, f64::NAN), |l| (l.train, l.val))
    }
}

/// Stages 2 and 3 and the evaluation, after Alg. 1 has finished in `dir`; resumes from their
/// checkpoints. Appends to `violations.csv` and `report.md`.
pub fn run<
    const S: usize,
    const A: usize,
    const F: usize,
    const P: usize,
    const H1: usize,
    const H2: usize,
>(
    spec: &Spec<S, A, F>,
    o: &Options,
    dir: &RunDir,
    st1: &Alg1State<S, A, F>,
    d_rand: alg1::PhaseTally,
) -> anyhow::Result<()> {
    let Some(h) = &o.profile.hybrid else { return Ok(()) };
    let name = spec.system.name;
    if h.expert_episodes == 0 || h.iterations == 0 || h.episodes == 0 || h.eval_episodes == 0 || h.steps == 0
    {
        bail!("{name}: stages 2-3 need expert, training and evaluation episodes and steps");
    }
    // The stages' settings are the run's too: a resumed run must have the same.
    alg1::same_settings(dir, "hybrid.toml", &h.to_toml(), "other stage 2-3 settings")?;
    let model = st1.model::<H1, H2>(spec)?;
    let (low, high) = spec.bounds();
    let filter = ImaginedFilter::new(ImaginedConfig {
        candidates: h.candidates,
        horizon: h.horizon,
        resample_rounds: h.resample_rounds,
        std: [h.std as f32; A],
        low,
        high,
    })
    .map_err(|e| anyhow!("{name}: filter settings refused: {e:?}"))?;
    let kit = Kit::<S, A, F, P, H1, H2> {
        spec,
        h,
        model: &model,
        planner: alg1::planner(spec, &o.profile)?,
        constraint: constraint_of(spec),
        filter,
        map: policy_features::<S, A, F, P>(spec)?,
        dt: Env::new(spec.system.clone())?.dt(),
        seed: o.seed,
        threads: o.profile.threads,
    };
    let s2 = stage2(&kit, dir, o.verbose)?;
    let norm = normalizer_of::<P>(&s2.norm)?;
    let primary = core_policy::<S, P, A>(&s2.net, &norm, kit.map)?;
    let s3 = stage3(&kit, dir, &s2, &norm, &primary, o.verbose)?;
    let (chosen, chosen_net) = selected(dir, &s2, &s3)?;
    let trpo = core_policy::<S, P, A>(&chosen_net, &norm, kit.map)?;
    let eval = evaluate(&kit, &primary, &trpo)?;
    write_atomic(
        &dir.path("metrics/stage2.csv"),
        table::csv(&STAGE2_COLUMNS, s2.rows.iter().cloned()).as_bytes(),
    )?;
    write_atomic(
        &dir.path("metrics/stage3.csv"),
        table::csv(&STAGE3_COLUMNS, s3.rows.iter().cloned()).as_bytes(),
    )?;
    write_atomic(
        &dir.path("metrics/evaluation.csv"),
        table::csv(&EVAL_COLUMNS, eval.iter().map(|r| r.to_vec())).as_bytes(),
    )?;
    if spec.rail.is_some() {
        let mut v = alg1::violations_csv(st1, d_rand);
        let mut line = |phase: &str, iter: usize, t: &[f64]| {
            let _ = writeln!(v, "{phase},{iter},{},{},{},{},{},{}", t[0], t[1], t[2], t[3], t[4], t[5]);
        };
        for t in &s2.tallies {
            line(["stage2_expert", "stage2_dagger", "stage2_policy"][t[0] as usize], 0, &t[1..]);
        }
        for (i, t) in s3.tallies.iter().enumerate() {
            line("stage3_hcmpc", i + 1, t);
        }
        for (c, ctl) in CONTROLLERS.iter().enumerate() {
            let rows: Vec<&[f64; 11]> = eval.iter().filter(|r| r[0] == c as f64).collect();
            let t = [
                rows.len() as f64,
                rows.iter().map(|r| r[3]).sum(),
                rows.iter().map(|r| r[6]).sum(),
                rows.iter().map(|r| r[7]).fold(f64::NAN, f64::max),
                rows.iter().map(|r| r[8]).sum(),
                rows.iter().map(|r| r[9]).sum(),
            ];
            line(&format!("eval_{ctl}"), 0, &t);
        }
        write_atomic(&dir.path("metrics/violations.csv"), v.as_bytes())?;
    }
    let mut report = String::from_utf8(dir.read(&dir.path("report.md"))?).context("report.md is not text")?;
    report.push_str(&markdown(h, &s2, &s3, chosen, &eval));
    write_atomic(&dir.path("report.md"), report.as_bytes())
}

fn normalizer_of<const P: usize>(v: &[f32]) -> anyhow::Result<Normalizer<P>> {
    if v.len() != 2 * P + 1 {
        bail!("stage 2's normalizer has {} numbers, not {}", v.len(), 2 * P + 1);
    }
    let mean: [f32; P] = core::array::from_fn(|i| v[i]);
    let std: [f32; P] = core::array::from_fn(|i| v[P + i]);
    Normalizer::new(mean, std, v[2 * P]).map_err(|e| anyhow!("stage 2's normalizer refused: {e:?}"))
}

fn stage2<
    const S: usize,
    const A: usize,
    const F: usize,
    const P: usize,
    const H1: usize,
    const H2: usize,
>(
    kit: &Kit<'_, S, A, F, P, H1, H2>,
    dir: &RunDir,
    verbose: bool,
) -> anyhow::Result<Stage2> {
    let path = dir.checkpoint("hybrid_stage2");
    if path.exists() {
        return Stage2::decode(&dir.read(&path)?).map_err(|e| anyhow!("{}: {e:?}", path.display()));
    }
    let (h, seed, name) = (kit.h, kit.seed, kit.spec.system.name);
    let experts = par_map(h.expert_episodes, kit.threads, |k| {
        let k = k as u64;
        kit.expert_episode(derive(seed, "hybrid-expert-env", k, 0), derive(seed, "hybrid-expert-act", k, 0))
    });
    let experts =
        experts.into_iter().collect::<anyhow::Result<Vec<_>>>().context("stage 2: expert episodes")?;
    let mut tallies = vec![];
    let stats: Vec<EpisodeStats> = experts.iter().map(|e| e.2).collect();
    tallies.push(with_phase(0.0, tally(&stats)));
    // Every fifth pair is held out for the fit's validation loss.
    let mut pairs: Vec<([f32; S], [f32; A], bool)> = Vec::new();
    for (states, labels, _) in experts {
        pairs.extend(states.into_iter().zip(labels).map(|(s, a)| (s, a, false)));
    }
    held_out(&mut pairs);
    let feats: Vec<[f32; P]> =
        pairs.iter().filter(|p| !p.2).map(|(s, _, _)| kit.map.raw(s, &[0.0f32; 0])).collect();
    let norm = data::normalizer(&feats, 1e-8).map_err(|e| anyhow!("{name}: D* features: {e}"))?;
    let mut net = policy_net::<P, A>(seed);
    let mut adam = Adam::new(net.len(), kit.h.bc_learning_rate as f32);
    let mut rows = vec![];
    for round in 0..=h.dagger_rounds {
        let epochs = if round == 0 { h.bc_epochs } else { (h.bc_epochs / 2).max(1) };
        let (train, val) = kit.fit_policy(&mut net, &mut adam, &norm, &pairs, epochs, round);
        let policy = core_policy::<S, P, A>(&net, &norm, kit.map)?;
        let last = round == h.dagger_rounds;
        // DAgger's learner episodes (labelled), or after the last fit the policy's own.
        let n = if last { h.dagger_episodes.max(1) } else { h.dagger_episodes };
        let runs = par_map(n, kit.threads, |k| {
            let k = k as u64;
            let r = round as u64;
            let (traj, stats, _) = kit.policy_episode(
                &policy,
                derive(seed, "hybrid-dagger-env", r, k),
                derive(seed, "hybrid-dagger-act", r, k),
            )?;
            let labels = if last {
                vec![]
            } else {
                let cost = RewardCost::new(&kit.spec.system, kit.dt);
                let mut rng = ControlRng::seed_from_u64(derive(seed, "hybrid-dagger-label", r, k));
                let visited = &traj.states[..traj.actions.len()];
                visited
                    .iter()
                    .map(|s| kit.expert(&cost, s, &mut rng).map(|a| (*s, a)))
                    .collect::<anyhow::Result<Vec<_>>>()?
            };
            Ok::<_, anyhow::Error>((labels, stats))
        });
        let runs = runs
            .into_iter()
            .collect::<anyhow::Result<Vec<_>>>()
            .with_context(|| format!("stage 2, round {round}"))?;
        let stats: Vec<EpisodeStats> = runs.iter().map(|r| r.1).collect();
        tallies.push(with_phase(if last { 2.0 } else { 1.0 }, tally(&stats)));
        let ret = mean_std(stats.iter().map(|s| s.ret)).0;
        let angle = mean_std(stats.iter().map(|s| s.final_angle)).0;
        rows.push(vec![round as f64, pairs.len() as f64, train, val, ret, angle, tally(&stats)[2]]);
        if verbose {
            println!(
                "{name} stage 2 round {round}: {} pairs, val loss {val:.4}, policy return {ret:.1}, final angle {angle:.2} rad",
                pairs.len()
            );
        }
        for (labels, _) in runs {
            pairs.extend(labels.into_iter().map(|(s, a)| (s, a, false)));
        }
        held_out(&mut pairs);
    }
    let mut flat = norm.mean().to_vec();
    flat.extend_from_slice(norm.std());
    flat.push(norm.eps());
    let s2 = Stage2 { net, norm: flat, rows, tallies };
    write_atomic(&path, &s2.encode())?;
    Ok(s2)
}

/// Every fifth pair of D* is held out (the same ones as it grows).
fn held_out<const S: usize, const A: usize>(pairs: &mut [([f32; S], [f32; A], bool)]) {
    for (i, p) in pairs.iter_mut().enumerate() {
        p.2 = i % 5 == 4;
    }
}

fn with_phase(phase: f64, t: [f64; 6]) -> [f64; 7] {
    [phase, t[0], t[1], t[2], t[3], t[4], t[5]]
}

fn stage3<
    const S: usize,
    const A: usize,
    const F: usize,
    const P: usize,
    const H1: usize,
    const H2: usize,
>(
    kit: &Kit<'_, S, A, F, P, H1, H2>,
    dir: &RunDir,
    s2: &Stage2,
    norm: &Normalizer<P>,
    primary: &Policy<S, P, A>,
    verbose: bool,
) -> anyhow::Result<Stage3> {
    let (h, seed, name) = (kit.h, kit.seed, kit.spec.system.name);
    let mut st = match dir.latest(S3_PREFIX)? {
        Some((_, path)) => {
            Stage3::decode(&dir.read(&path)?).map_err(|e| anyhow!("{}: {e:?}", path.display()))?
        }
        None => Stage3 {
            iter: 0,
            net: s2.net.clone(),
            log_std: vec![h.std.ln(); A],
            baseline: LinearFeatureBaseline::new(),
            rho: h.rho,
            rows: vec![],
            tallies: vec![],
        },
    };
    if st.log_std.len() != A || st.iter > h.iterations {
        bail!(
            "{name}: stage 3's checkpoint holds {} log-stds and {} iterations, for {A} actions and at most {}",
            st.log_std.len(),
            st.iter,
            h.iterations
        );
    }
    let settings = Settings::new(h.max_kl, h.gamma, h.lambda, false, 10, 1e-3);
    while st.iter < h.iterations {
        let iter = st.iter + 1;
        let trpo = core_policy::<S, P, A>(&st.net, norm, kit.map)?;
        let rho = st.rho;
        let runs = par_map(h.episodes, kit.threads, |k| {
            let (i, k) = (iter as u64, k as u64);
            kit.hcmpc_episode(
                &trpo,
                primary,
                rho,
                derive(seed, "hybrid-s3-env", i, k),
                derive(seed, "hybrid-s3-act", i, k),
            )
        });
        let runs = runs
            .into_iter()
            .collect::<anyhow::Result<Vec<_>>>()
            .with_context(|| format!("stage 3, iteration {iter}"))?;
        let obs: Vec<Vec<Vec<f64>>> = runs
            .iter()
            .map(|t| t.obs.iter().map(|o| o.iter().map(|&x| x as f64).collect()).collect())
            .collect();
        let rewards: Vec<Vec<f64>> = runs.iter().map(|t| t.rewards.clone()).collect();
        let adv = advantages_of(&obs, &rewards, &mut st.baseline, h.gamma, h.lambda);
        let n = adv.len();
        let mut x = vec![0.0f32; P * n];
        let mut actions = Vec::with_capacity(n);
        for (k, (o, a)) in runs.iter().flat_map(|t| t.obs.iter().zip(&t.draws)).enumerate() {
            for i in 0..P {
                x[i * n + k] = o[i];
            }
            actions.push(core::array::from_fn::<f64, A, _>(|d| a[d] as f64));
        }
        let batch = Batch::<A> { n, obs: x, actions, adv };
        let mut log_std: [f64; A] = core::array::from_fn(|d| st.log_std[d]);
        let report = trpo_step(&mut st.net, &mut log_std, &batch, &settings);
        let stats: Vec<EpisodeStats> = runs.iter().map(|t| t.stats).collect();
        let t = tally(&stats);
        let (ret, ret_std) = mean_std(stats.iter().map(|s| s.ret));
        let steps: usize = runs.iter().map(|t| t.obs.len()).sum();
        st.rows.push(vec![
            iter as f64,
            t[1],
            ret,
            ret_std,
            mean_std(stats.iter().map(|s| s.final_angle)).0,
            runs.iter().filter(|t| t.failed).count() as f64,
            runs.iter().map(|t| t.rejected).sum::<u64>() as f64 / steps.max(1) as f64,
            runs.iter().map(|t| t.resampled).sum::<usize>() as f64 / steps.max(1) as f64,
            rho,
            report.outcome.kl,
            t[2],
            t[4],
            t[5],
        ]);
        st.tallies.push(t);
        st.rho = (st.rho - h.rho_decrement).max(0.0);
        st.iter = iter;
        write_atomic(&dir.checkpoint(&format!("{S3_PREFIX}{iter:03}")), &st.encode())?;
        if verbose {
            println!(
                "{name} stage 3 iter {iter}: return {ret:.1} ± {ret_std:.1}, {} failures, ρ {rho:.2}, KL {:.4}, {} violations",
                runs.iter().filter(|t| t.failed).count(),
                report.outcome.kl,
                t[2]
            );
        }
    }
    Ok(st)
}

/// [`EVAL_COLUMNS`] rows: each controller on the same held-out episodes.
fn evaluate<
    const S: usize,
    const A: usize,
    const F: usize,
    const P: usize,
    const H1: usize,
    const H2: usize,
>(
    kit: &Kit<'_, S, A, F, P, H1, H2>,
    imitation: &Policy<S, P, A>,
    hcmpc: &Policy<S, P, A>,
) -> anyhow::Result<Vec<[f64; 11]>> {
    let (h, seed) = (kit.h, kit.seed);
    let (n, n_mpc) = (h.eval_episodes, h.eval_mpc_episodes.min(h.eval_episodes));
    // The expert's episodes first, then each policy's, every one from held-out seed k.
    let rows = par_map(n_mpc + 2 * n, kit.threads, |j| {
        let (c, k) = if j < n_mpc { (0, j as u64) } else { (1 + (j - n_mpc) / n, ((j - n_mpc) % n) as u64) };
        let env_seed = derive(seed, "hybrid-eval-env", k, 0);
        let act_seed = derive(seed, "hybrid-eval-act", c as u64, k);
        let (stats, failures) = match c {
            0 => (kit.expert_episode(env_seed, act_seed)?.2, 0),
            1 => {
                let (_, s, f) = kit.policy_episode(imitation, env_seed, act_seed)?;
                (s, f)
            }
            _ => {
                let (_, s, f) = kit.policy_episode(hcmpc, env_seed, act_seed)?;
                (s, f)
            }
        };
        let r = stats.rail;
        Ok::<_, anyhow::Error>([
            c as f64,
            k as f64,
            stats.ret,
            stats.steps as f64,
            stats.final_angle,
            f64::from(u8::from(stats.final_angle <= UPRIGHT)),
            r.violations as f64,
            r.worst_excess,
            r.brakes as f64,
            r.uncertified as f64,
            failures as f64,
        ])
    });
    rows.into_iter().collect::<anyhow::Result<Vec<_>>>().context("evaluation")
}

/// HCMPC's deployed π_TRPO: the iterate that collected the best mean return over Alg. 2's
/// iterations (training episodes only; the held-out ones judge it), the earliest of equals:
/// iteration `i`'s episodes were collected by the policy after `i − 1` updates (μ_φ for the
/// first). TRPO's steps are bounded in KL, not in return, and a late update can undo the
/// earlier ones.
fn selected(dir: &RunDir, s2: &Stage2, s3: &Stage3) -> anyhow::Result<(usize, Net)> {
    let mut best: Option<(usize, f64)> = None;
    for r in &s3.rows {
        let (i, ret) = (r[0] as usize, r[2]);
        if ret.is_finite() && best.is_none_or(|(_, b)| ret > b) {
            best = Some((i, ret));
        }
    }
    let i = best.map_or(s3.iter + 1, |(i, _)| i);
    let net = if i == 1 {
        s2.net.clone()
    } else if i > s3.iter {
        s3.net.clone()
    } else {
        let path = dir.checkpoint(&format!("{S3_PREFIX}{:03}", i - 1));
        Stage3::decode(&dir.read(&path)?).map_err(|e| anyhow!("{}: {e:?}", path.display()))?.net
    };
    Ok((i, net))
}

fn markdown(h: &HybridProfile, s2: &Stage2, s3: &Stage3, chosen: usize, eval: &[[f64; 11]]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "\n## Stages 2-3 and the held-out evaluation\n");
    let _ = writeln!(s, "Settings (`hybrid.toml`):\n\n```toml\n{}```\n", h.to_toml());
    if let Some(r) = s2.rows.last() {
        let _ = writeln!(
            s,
            "Stage 2: {} pairs in D* after {} DAgger rounds; last validation loss {:.4}.\n",
            r[1], h.dagger_rounds, r[3]
        );
    }
    if let Some(r) = s3.rows.last() {
        let _ = writeln!(
            s,
            "Stage 3: {} iterations; the last's return {:.1} ± {:.1}, {} failures. HCMPC deploys the \
             policy that collected iteration {chosen} (the best mean return; {} updates).\n",
            s3.iter,
            r[2],
            r[3],
            r[5],
            chosen - 1
        );
    }
    let _ = writeln!(
        s,
        "{} held-out episodes per policy, the first {} of them for the MPC expert (success: the pole within {UPRIGHT} rad of upright at the end):\n",
        h.eval_episodes,
        h.eval_mpc_episodes.min(h.eval_episodes)
    );
    let _ = writeln!(
        s,
        "| controller | return | success | final angle (rad) | violations | brakes | uncertified | filter failures |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for (c, name) in CONTROLLERS.iter().enumerate() {
        let rows: Vec<&[f64; 11]> = eval.iter().filter(|r| r[0] == c as f64).collect();
        let (ret, sd) = mean_std(rows.iter().map(|r| r[2]));
        let _ = writeln!(
            s,
            "| {name} | {} | {ret:.1} ± {sd:.1} | {:.2} | {:.2} | {} | {} | {} | {} |",
            rows.len(),
            mean_std(rows.iter().map(|r| r[5])).0,
            mean_std(rows.iter().map(|r| r[4])).0,
            rows.iter().map(|r| r[6]).sum::<f64>(),
            rows.iter().map(|r| r[8]).sum::<f64>(),
            rows.iter().map(|r| r[9]).sum::<f64>(),
            rows.iter().map(|r| r[10]).sum::<f64>(),
        );
    }
    s
}
