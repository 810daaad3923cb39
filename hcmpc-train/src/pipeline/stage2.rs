//! Stage 2: imitation of the stage-1 MPC (thesis 2.2.2, eq. 2.8), with optional DAgger.
//!
//! * Round 0: N* episodes of the expert (by default safe MPC on the final stage-1 model in
//!   the deployed mode, its fallback physical; `stage2.expert = "thesis"`: the unconstrained
//!   random shooting) → D* of (observation, applied action) pairs; the observation
//!   normalizer comes from D*'s training part (fixed afterwards); μ_φ is fit by behaviour
//!   cloning, `min ½‖a − μ_φ(o)‖²`, with Adam.
//! * Rounds 1..=dagger_iterations (Ross et al.; Nagabandi's MB-MF): episodes of the current
//!   policy **through the filter** (the core's deployed mode with f_θ*), every visited state
//!   labelled with the expert's action from that state, added to D*, refit (warm).
//! * The policy's per-round return and the evaluation (expert, the filtered imitation
//!   policy, π_RAND through the shield on the same `eval_episodes` scenarios) run in the
//!   obstacle's world like every other episode, and are counted ([`crate::report::accounting`]).

use crate::config::Config;
use crate::config::Expert;
use crate::deploy::Settings;
use crate::deploy::episodes::{self, Episode, Mpc, derive, par_map};
use crate::learn::data::{self, Dec, Enc, Pairs};
use crate::learn::fit::{Samples, fit_logged};
use crate::learn::nn::{Adam, Net, boxed_zeroed};
use crate::report::accounting::Tally;
use crate::run::Ctx;
use crate::shapes::{OBS, OBSERVATION};
use anyhow::{Context, anyhow};
use hcmpc_core::dynamics::LearnedDynamics;
use hcmpc_core::norm::Normalizer;
use hcmpc_core::policy::GaussianPolicy;
use hcmpc_core::rng::{ControlRng, SeedableRng};

/// Magic of a stage-2 checkpoint.
pub const CKPT_MAGIC: &[u8; 8] = b"HCMPCS2D";
/// Magic of stage 2's evaluation file.
pub const EVAL_MAGIC: &[u8; 8] = b"HCMPCS2F";
/// Columns of `metrics/stage2.csv`.
pub const ROUND_COLUMNS: [&str; 6] =
    ["round", "pairs", "train_loss", "val_loss", "policy_return_mean", "policy_final_dist_mean"];
/// Everything after `round + 1` fits.
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    /// DAgger rounds done after the first fit.
    pub round: usize,
    /// μ_φ's training network.
    pub net: Net,
    /// Its optimiser state.
    pub adam: Adam,
    /// Normalizer of the observations (from D*'s first training part).
    pub obs_norm: Normalizer<OBS>,
    /// D*: the expert-labelled pairs so far.
    pub d_star: Pairs,
    /// [`ROUND_COLUMNS`] per round.
    pub rows: Vec<Vec<f64>>,
    /// `[round, epoch, train, val]`.
    pub epochs: Vec<[f64; 4]>,
    /// Return of each expert episode of round 0.
    pub expert_returns: Vec<f64>,
    /// [`model_id`] of the stage-1 model the expert was: stage 2 refuses to continue on
    /// another one.
    pub model_id: u32,
    /// Ground truth of the expert's episodes (round 0).
    pub expert_tally: Tally,
    /// Of the DAgger rounds' (filtered) learner episodes.
    pub dagger_tally: Tally,
    /// Of the per-round (filtered) policy episodes.
    pub policy_tally: Tally,
}

/// Identity of a stage-1 model: CRC-32 of its parameters and statistics.
pub fn model_id(s1: &crate::pipeline::stage1::State) -> u32 {
    let mut e = Enc::new(b"MODEL-ID");
    s1.net.encode(&mut e);
    e.normalizer(&s1.input);
    e.normalizer(&s1.delta);
    hcmpc_core::blob::crc32(&e.buf)
}

impl State {
    /// The checkpoint's bytes.
    pub fn encode(&self) -> Vec<u8> {
        let mut e = Enc::new(CKPT_MAGIC);
        e.usize(self.round);
        self.net.encode(&mut e);
        self.adam.encode(&mut e);
        e.normalizer(&self.obs_norm);
        e.pairs(&self.d_star);
        e.usize(self.rows.len());
        self.rows.iter().for_each(|r| e.f64s(r));
        e.f64s(self.epochs.as_flattened());
        e.f64s(&self.expert_returns);
        e.u64(self.model_id as u64);
        for t in [&self.expert_tally, &self.dagger_tally, &self.policy_tally] {
            t.encode(&mut e);
        }
        e.finish()
    }

    /// Reads a checkpoint, checking it whole.
    pub fn decode(bytes: &[u8]) -> Result<Self, crate::learn::data::DecodeError> {
        let mut d = Dec::new(bytes, CKPT_MAGIC)?;
        let round = d.usize()?;
        let net = Net::decode(&mut d)?;
        let adam = Adam::decode(&mut d, net.len())?;
        let obs_norm = d.normalizer()?;
        let d_star = d.pairs()?;
        let n = d.usize()?;
        if n != round + 1 {
            return Err(crate::learn::data::DecodeError::RoundRows { rows: n, round });
        }
        let rows = (0..n).map(|_| d.f64s()).collect::<Result<Vec<_>, _>>()?;
        let ep = d.f64s()?;
        if !ep.len().is_multiple_of(4) {
            return Err(crate::learn::data::DecodeError::Width("epoch table"));
        }
        let epochs = ep.as_chunks::<4>().0.to_vec();
        let expert_returns = d.f64s()?;
        let model_id = u32::try_from(d.u64()?).map_err(|_| crate::learn::data::DecodeError::ModelId)?;
        let (expert_tally, dagger_tally, policy_tally) =
            (Tally::decode(&mut d)?, Tally::decode(&mut d)?, Tally::decode(&mut d)?);
        d.end()?;
        Ok(Self {
            round,
            net,
            adam,
            obs_norm,
            d_star,
            rows,
            epochs,
            expert_returns,
            model_id,
            expert_tally,
            dagger_tally,
            policy_tally,
        })
    }

    /// The core's policy with these parameters.
    pub fn policy<const P1: usize, const P2: usize>(
        &self,
    ) -> anyhow::Result<Box<GaussianPolicy<OBS, P1, P2>>> {
        let mut p = boxed_zeroed::<GaussianPolicy<OBS, P1, P2>>();
        self.net.write_mlp(&mut p.mean).map_err(|e| anyhow!("policy checkpoint: {e}"))?;
        p.obs_norm = self.obs_norm.clone();
        p.obs = OBSERVATION;
        Ok(p)
    }
}

/// Returns on the evaluation scenarios.
#[derive(Clone, Debug, PartialEq)]
pub struct Eval {
    /// Per episode: `[expert return, policy return, random return, expert final dist, policy
    /// final dist, random final dist, expert violation steps, policy violation steps, random
    /// violation steps]` (the policy filtered, π_RAND shielded).
    pub rows: Vec<[f64; 9]>,
    /// Ground truth of all of them.
    pub tally: Tally,
}

impl Eval {
    /// The evaluation file's bytes.
    pub fn encode(&self) -> Vec<u8> {
        let mut e = Enc::new(EVAL_MAGIC);
        e.f64s(self.rows.as_flattened());
        self.tally.encode(&mut e);
        e.finish()
    }
    /// Reads an evaluation file, checking it whole.
    pub fn decode(bytes: &[u8]) -> Result<Self, crate::learn::data::DecodeError> {
        let mut d = Dec::new(bytes, EVAL_MAGIC)?;
        let v = d.f64s()?;
        let tally = Tally::decode(&mut d)?;
        d.end()?;
        if !v.len().is_multiple_of(9) {
            return Err(crate::learn::data::DecodeError::Width("evaluation table"));
        }
        Ok(Self { rows: v.as_chunks::<9>().0.to_vec(), tally })
    }
    /// Column means.
    pub fn means(&self) -> [f64; 9] {
        let n = self.rows.len().max(1) as f64;
        core::array::from_fn(|k| self.rows.iter().map(|r| r[k]).sum::<f64>() / n)
    }
}

/// Pairs of episodes, each held out for validation with probability `val_fraction`.
fn pairs_of(eps: &[Episode], val_of: impl Fn(usize) -> bool) -> Pairs {
    let mut p = Pairs::default();
    for (e, ep) in eps.iter().enumerate() {
        let v = val_of(e);
        p.obs.extend_from_slice(&ep.obs);
        p.actions.extend_from_slice(&ep.traj.actions);
        p.val.extend(std::iter::repeat_n(v, ep.obs.len()));
    }
    p
}

/// BC arrays: normalized observations → actions.
pub fn bc_samples(d: &Pairs, norm: &Normalizer<OBS>, val: bool) -> Samples {
    let (mut x, mut y) = (Vec::new(), Vec::new());
    for ((o, a), v) in d.obs.iter().zip(&d.actions).zip(&d.val) {
        if *v == val {
            x.extend_from_slice(&norm.normalize(o));
            y.extend_from_slice(a);
        }
    }
    Samples::new(x, y, OBS, 2)
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    s / n.max(1) as f64
}

fn split(cfg: &Config, tag: &str, round: usize, e: usize) -> bool {
    (derive(cfg.seed, tag, round as u64, e as u64) as f64 / u64::MAX as f64) < cfg.stage2.val_fraction
}

/// The deployed mode the imitation policy runs in (filtered): stage 3's K and H, δ of
/// `stage3.delta`, Σ of `policy.std`.
fn filter_settings(cfg: &Config) -> Settings {
    Settings::policy(cfg, vec![cfg.stage3.delta])
}

/// Episodes of `policy` through the filter (the core's deployed mode with f_θ*), from the
/// scenarios of `env_seed(e)`.
fn filtered_episodes<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    cfg: &Config,
    model: &LearnedDynamics<H1, H2>,
    policy: &GaussianPolicy<OBS, P1, P2>,
    n: usize,
    seeds: impl Fn(usize) -> (u64, u64) + Sync,
) -> anyhow::Result<Vec<Episode>> {
    let task = episodes::task_config(cfg);
    let ctl = crate::deploy::export::controller::<OBS, H1, H2, P1, P2>(cfg, model, policy)?;
    let plant = cfg.plant_bounds()?;
    let set = filter_settings(cfg);
    par_map(n, cfg.threads, |e| {
        let (env, rng) = seeds(e);
        episodes::deployed_episode(&*ctl, plant, &set, &task, env, rng)
    })
    .into_iter()
    .collect()
}

/// Policy return on the diagnostic scenarios of a round (the policy filtered).
fn policy_returns<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    cfg: &Config,
    model: &LearnedDynamics<H1, H2>,
    policy: &GaussianPolicy<OBS, P1, P2>,
    round: usize,
) -> anyhow::Result<Vec<Episode>> {
    let n = cfg.stage2.dagger_episodes.max(1);
    filtered_episodes(cfg, model, policy, n, |e| {
        (
            derive(cfg.seed, "s2-pol-env", round as u64, e as u64),
            derive(cfg.seed, "s2-pol-ctl", round as u64, e as u64),
        )
    })
}

fn fit_round<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    ctx: &Ctx<'_>,
    model: &LearnedDynamics<H1, H2>,
    st: &mut State,
    round: usize,
    epochs: usize,
) -> anyhow::Result<Vec<Episode>> {
    let cfg = ctx.cfg;
    let s2 = &cfg.stage2;
    let (train, val) =
        (bc_samples(&st.d_star, &st.obs_norm, false), bc_samples(&st.d_star, &st.obs_norm, true));
    let last = fit_logged(
        ctx,
        &format!("π_φ round {round}"),
        round,
        &mut st.net,
        &mut st.adam,
        (&train, &val),
        (epochs, s2.batch_size, derive(cfg.seed, "bc-fit", round as u64, 0)),
        &mut st.epochs,
    );
    let policy = st.policy::<P1, P2>()?;
    let eps = policy_returns(cfg, model, &policy, round)?;
    for e in &eps {
        st.policy_tally.merge(&e.tally);
    }
    st.rows.push(vec![
        round as f64,
        st.d_star.len() as f64,
        last.train,
        last.val,
        mean(eps.iter().map(|e| e.ret)),
        mean(eps.iter().map(|e| e.final_dist)),
    ]);
    st.round = round;
    Ok(eps)
}

/// The latest stage-2 checkpoint, if any.
pub fn load_latest(ctx: &Ctx<'_>) -> anyhow::Result<Option<State>> {
    match ctx.dir.latest("stage2_round")? {
        None => Ok(None),
        Some((_, p)) => {
            let bytes = ctx.dir.read(&p)?;
            Ok(Some(State::decode(&bytes).map_err(|e| anyhow!("{}: {e}", p.display()))?))
        }
    }
}

/// Loads the evaluation if it was done.
pub fn load_eval(ctx: &Ctx<'_>) -> anyhow::Result<Option<Eval>> {
    let p = ctx.dir.checkpoint("stage2_eval");
    if !p.exists() {
        return Ok(None);
    }
    let bytes = ctx.dir.read(&p)?;
    Ok(Some(Eval::decode(&bytes).map_err(|e| anyhow!("{}: {e}", p.display()))?))
}

/// Runs (or resumes) stage 2 with the final stage-1 model.
pub fn run<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    ctx: &mut Ctx<'_>,
    model: &LearnedDynamics<H1, H2>,
    model_id: u32,
) -> anyhow::Result<(State, Eval)> {
    let cfg = ctx.cfg;
    let s2 = &cfg.stage2;
    let task = episodes::task_config(cfg);
    let mpc = Mpc::new(cfg, s2.expert == Expert::SafeMpc)?;
    let mut st = match load_latest(ctx)? {
        Some(s) => {
            check_model(ctx, &s, model_id)?;
            if s.round > s2.dagger_iterations {
                anyhow::bail!("stage-2 checkpoint of round {} exceeds stage2.dagger_iterations", s.round);
            }
            s
        }
        None => {
            let t0 = std::time::Instant::now();
            let bar = ctx.bar(s2.expert_trajectories, "D* (MPC)");
            let eps = par_map(s2.expert_trajectories, cfg.threads, |e| {
                let ep = mpc.episode(
                    model,
                    &task,
                    derive(cfg.seed, "s2-env", 0, e as u64),
                    derive(cfg.seed, "s2-mpc", 0, e as u64),
                );
                bar.inc(1);
                ep
            });
            bar.finish_and_clear();
            let eps = eps.into_iter().collect::<anyhow::Result<Vec<_>>>().context("stage 2 expert")?;
            let d_star = pairs_of(&eps, |e| split(cfg, "s2-split", 0, e));
            let train_obs: Vec<[f32; OBS]> =
                d_star.obs.iter().zip(&d_star.val).filter(|(_, v)| !**v).map(|(o, _)| *o).collect();
            let obs_norm =
                data::normalizer(&train_obs, s2.epsilon).map_err(|e| anyhow!("D* observations: {e}"))?;
            let [p1, p2] = cfg.policy.hidden;
            let mut net = Net::new(
                &[OBS, p1, p2, 2],
                cfg.policy.activation.core(),
                cfg.policy.output_activation.core(),
            );
            net.init(&mut ControlRng::seed_from_u64(derive(cfg.seed, "pol-init", 0, 0)), 0.1);
            let adam = Adam::new(net.len(), s2.learning_rate as f32);
            let mut st = State {
                round: 0,
                net,
                adam,
                obs_norm,
                d_star,
                rows: vec![],
                epochs: vec![],
                expert_returns: eps.iter().map(|e| e.ret).collect(),
                model_id,
                expert_tally: Tally::sum(eps.iter().map(|e| &e.tally)),
                dagger_tally: Tally::EMPTY,
                policy_tally: Tally::EMPTY,
            };
            let pol = fit_round::<H1, H2, P1, P2>(ctx, model, &mut st, 0, s2.epochs)?;
            let secs = t0.elapsed().as_secs_f64();
            report_round(ctx, &st, &pol, secs);
            ctx.commit("stage2_round000", &st.encode(), "stage2_round0", secs)?;
            st
        }
    };
    while st.round < s2.dagger_iterations {
        let round = st.round + 1;
        let t0 = std::time::Instant::now();
        // The previous round's policy visits states (through the filter); the expert labels
        // them.
        let policy = st.policy::<P1, P2>()?;
        let bar = ctx.bar(s2.dagger_episodes, &format!("DAgger {round}"));
        let eps = filtered_episodes(cfg, model, &policy, s2.dagger_episodes, |e| {
            (
                derive(cfg.seed, "dagger-env", round as u64, e as u64),
                derive(cfg.seed, "dagger-ctl", round as u64, e as u64),
            )
        })?;
        let labelled = par_map(eps.len(), cfg.threads, |e| -> anyhow::Result<Episode> {
            let mut ep = eps[e].clone();
            let env_seed = derive(cfg.seed, "dagger-env", round as u64, e as u64);
            let mut ws = boxed_zeroed::<episodes::Workspace>();
            let mut rng = ControlRng::seed_from_u64(derive(cfg.seed, "dagger-mpc", round as u64, e as u64));
            let g = crate::bridge::controller_geometry(&task);
            let mut env = crate::task::ReachEnv::new(task.clone()).map_err(|e| anyhow!("{e}"))?;
            env.reset(env_seed);
            let (goal, obstacles) = crate::bridge::core_world(&env).map_err(|e| anyhow!("{e}"))?;
            let t = hcmpc_core::policy::Task { goal, obstacles: &obstacles };
            let mut nav = mpc.navigator();
            for (k, a) in ep.traj.actions.iter_mut().enumerate() {
                let s = hcmpc_core::arm::ArmState::from_array(ep.traj.states[k]);
                *a = mpc.label(model, &g, &s, &t, &mut rng, &mut ws, &mut nav)?;
            }
            bar.inc(1);
            Ok(ep)
        });
        bar.finish_and_clear();
        let eps = labelled.into_iter().collect::<anyhow::Result<Vec<_>>>().context("DAgger labels")?;
        for e in &eps {
            st.dagger_tally.merge(&e.tally);
        }
        st.d_star.extend(&pairs_of(&eps, |e| split(cfg, "dagger-split", round, e)));
        let pol = fit_round::<H1, H2, P1, P2>(ctx, model, &mut st, round, s2.dagger_epochs)?;
        let secs = t0.elapsed().as_secs_f64();
        report_round(ctx, &st, &pol, secs);
        ctx.commit(&format!("stage2_round{round:03}"), &st.encode(), &format!("stage2_round{round}"), secs)?;
    }
    crate::run::write_atomic(&ctx.dir.path("datasets/d_star.bin"), &data::encode_pairs(&st.d_star))?;
    let ev = match load_eval(ctx)? {
        Some(e) => e,
        None => {
            let t0 = std::time::Instant::now();
            let policy = st.policy::<P1, P2>()?;
            let bar = ctx.bar(s2.eval_episodes, "evaluation");
            let shield = if cfg.stage1.safe { Some(episodes::Shield::new(cfg)?) } else { None };
            let filtered = filtered_episodes(cfg, model, &policy, s2.eval_episodes, |e| {
                (derive(cfg.seed, "eval-env", 0, e as u64), derive(cfg.seed, "eval-pol", 0, e as u64))
            })?;
            let rows = par_map(s2.eval_episodes, cfg.threads, |e| -> anyhow::Result<([f64; 9], Tally)> {
                let env_seed = derive(cfg.seed, "eval-env", 0, e as u64);
                let m = mpc.episode(model, &task, env_seed, derive(cfg.seed, "eval-mpc", 0, e as u64))?;
                let p = &filtered[e];
                let r = episodes::random_episode(
                    &task,
                    env_seed,
                    derive(cfg.seed, "eval-rand", 0, e as u64),
                    shield.as_ref(),
                )?;
                bar.inc(1);
                Ok((
                    [
                        m.ret,
                        p.ret,
                        r.ret,
                        m.final_dist,
                        p.final_dist,
                        r.final_dist,
                        m.violations as f64,
                        p.violations as f64,
                        r.violations as f64,
                    ],
                    Tally::sum([&m.tally, &p.tally, &r.tally]),
                ))
            });
            bar.finish_and_clear();
            let rows = rows.into_iter().collect::<anyhow::Result<Vec<_>>>().context("stage 2 evaluation")?;
            let tally = Tally::sum(rows.iter().map(|(_, t)| t));
            let rows: Vec<[f64; 9]> = rows.into_iter().map(|(r, _)| r).collect();
            let ev = Eval { rows, tally };
            let m = ev.means();
            let secs = t0.elapsed().as_secs_f64();
            ctx.say(&format!(
                "stage 2 evaluation ({} episodes): return MPC {:.2}, imitation {:.2}, random {:.2}; final distance {:.1} / {:.1} / {:.1} mm, {secs:.1} s",
                ev.rows.len(),
                m[0],
                m[1],
                m[2],
                m[3] * 1e3,
                m[4] * 1e3,
                m[5] * 1e3
            ));
            ctx.commit("stage2_eval", &ev.encode(), "stage2_eval", secs)?;
            ev
        }
    };
    Ok((st, ev))
}

/// Refuses stage-2 state made with another stage-1 model (stage 1 rerun or extended).
pub fn check_model(ctx: &Ctx<'_>, s: &State, model_id: u32) -> anyhow::Result<()> {
    if s.model_id != model_id {
        anyhow::bail!(
            "{}: the stage-2 checkpoints were made with another stage-1 model (was stage 1 rerun?); \
             remove checkpoints/stage2_* to redo stage 2",
            ctx.dir.root.display()
        );
    }
    Ok(())
}

fn report_round(ctx: &Ctx<'_>, st: &State, eps: &[Episode], secs: f64) {
    let r = st.rows.last().expect("a row per round");
    ctx.say(&format!(
        "stage 2 round {}/{}: {} pairs, BC loss train {:.5} val {:.5}, policy return {:.2} over {} episodes, {secs:.1} s",
        st.round,
        ctx.cfg.stage2.dagger_iterations,
        st.d_star.len(),
        r[2],
        r[3],
        r[4],
        eps.len()
    ));
}
