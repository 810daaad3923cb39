//! Alg. 2, lines 4-25: one episode of safe interaction. Each step the core's `SafeSampler`
//! proposes K imagined trajectories from π_TRPO (or π_primary with probability ρ), filters
//! them with the boundary layer, resamples up to N_r times, and either applies the first
//! action of a uniformly chosen safe trajectory or reports that none is safe. Then learning
//! from failure: the failing transition pays the failure cost `w · n_remaining · d_dist`
//! and the episode is over for the learner. What the arm does next:
//!
//! * [`OnFailure::Physical`](crate::config::OnFailure::Physical) (the default): the fallback is physical. The filter certifies
//!   the real arm under the plant bounds (curved motion, a stop box under the brake after
//!   every plan), so under the model the last chosen plan's remainder and then the brake
//!   are a certified way to rest. After a failure the arm keeps moving until it is at rest,
//!   every step counted by the ground truth: each step brakes when the model-free shield
//!   (`SafetyFilter::admits`: one period under the action, whatever the arm within the plant
//!   bounds does, keeps it clear of the layer and leaves it able to brake to rest clear of
//!   it) admits the brake — a certificate that does not trust the model, which is thinnest
//!   where stage 3 explores (fast, close to the obstacle) — and once braking, keeps braking
//!   (the brake from a state the shield admitted stays inside the box it certified);
//!   otherwise the plan's next action applies (the backup, certified under the model only),
//!   and without one the brake. The deployed `Supervisor` applies the remainder first; its
//!   backup has no shield (`docs/training.md`, "Safe from the first sample").
//! * [`OnFailure::Reset`](crate::config::OnFailure::Reset) (the thesis): the thesis' filter, the episode ends where the arm
//!   is.
//!
//! The baseline runs the policy alone.

use hcmpc_core::controller::Controller;
use hcmpc_core::dynamics::{Action, LearnedDynamics};
use hcmpc_core::planner::{Evaluation, LAZY_CHUNK, Rollouts, SafeSampler, Status, brake};
use hcmpc_core::policy::{GaussianPolicy, PolicyStd, Task, sample_gaussian};
use hcmpc_core::qdynamics::QuantizedDynamics;
use hcmpc_core::rng::{ControlRng, SeedableRng};

use crate::bridge::{core_state, core_world};
use crate::deploy::episodes::Shield;
use crate::report::accounting::Tally;
use crate::report::render::Mark;
use crate::task::ReachEnv;

/// The arm is at rest when both joint speeds are below this (rad/s).
pub const AT_REST: f64 = 1e-3;
/// Most brake steps of a physical fallback (the brake stops Reacher from 100 rad/s in ~20).
pub const MAX_BRAKE_STEPS: usize = 200;

/// What TRPO and the metrics need of one executed step.
#[derive(Clone, Debug, PartialEq)]
pub struct StepRecord<const O: usize> {
    /// Normalized policy observation at s_t, exactly as the core's policy saw it.
    pub obs: [f32; O],
    /// The unclipped Gaussian draw (its density enters the likelihood ratio).
    pub raw_action: [f32; 2],
    /// π's mean at s_t when the draw was made.
    pub mean: [f32; 2],
    /// Drawn from π_primary (exploration) instead of π_TRPO.
    pub from_primary: bool,
    /// Reward of the transition (failure cost included on the last step of a failed episode).
    pub reward: f64,
    /// Ground truth: a link penetrated an obstacle during this step.
    pub violation: bool,
    /// Ground truth: the arm entered the δ layer during this step.
    pub boundary_violation: bool,
    /// Minimum ground-truth clearance over the step, m.
    pub min_clearance: f64,
}

/// One episode.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Episode<const O: usize> {
    /// Executed steps (a failed episode's last record carries the failure cost).
    pub steps: Vec<StepRecord<O>>,
    /// Ended because no safe trajectory was found (HCMPC only).
    pub failed: bool,
    /// Resampling rounds used over the episode (beyond the first sampling of each step).
    pub resample_rounds: u32,
    /// Imagined trajectories the filter rejected over the episode.
    pub rejected: u64,
    /// Fallback steps the shield's certified brake drove (the rest of the fallback followed
    /// the plan's remainder).
    pub shield_brakes: u32,
    /// Environment steps consumed (samples), the fallback's included.
    pub samples: u32,
    /// Ground truth of every step the arm took, the fallback's included.
    pub tally: Tally,
}

impl<const O: usize> Episode<O> {
    /// Undiscounted return.
    pub fn ret(&self) -> f64 {
        self.steps.iter().map(|s| s.reward).sum()
    }
    /// Steps with an actual violation (the fallback's included).
    pub fn violations(&self) -> u32 {
        self.tally.actual as u32
    }
    /// Steps with a boundary violation (the fallback's included).
    pub fn boundary_violations(&self) -> u32 {
        self.tally.boundary as u32
    }
}

/// One HCMPC episode from `env`'s current (freshly reset) state; `rng_seed` seeds the sampler;
/// `members` are the ensemble's further models (empty: f_θ* alone); `quantized`, f_θ* in
/// int16, rolls the candidates out instead of f_θ* (`stage3.precision = "i16"`).
#[allow(clippy::too_many_arguments)]
pub fn hcmpc_episode<
    const O: usize,
    const H1: usize,
    const H2: usize,
    const P1: usize,
    const P2: usize,
    const K: usize,
    const H: usize,
>(
    env: &mut ReachEnv,
    rng_seed: u64,
    sampler: &SafeSampler,
    controller: &Controller<O, H1, H2, P1, P2>,
    quantized: Option<&QuantizedDynamics<H1, H2>>,
    members: &[&LearnedDynamics<H1, H2>],
    primary: Option<&GaussianPolicy<O, P1, P2>>,
    ws: &mut Rollouts<K, H>,
    shield: Option<&Shield>,
) -> Result<Episode<O>, String> {
    let (goal, obstacles) = core_world(env)?;
    let task = Task { goal, obstacles: &obstacles };
    let mut rng = ControlRng::seed_from_u64(rng_seed);
    let mut ep = Episode { tally: Tally { episodes: 1, ..Tally::EMPTY }, ..Episode::default() };
    let cfg = *sampler.config();
    // The workspace slot of the chosen candidate: a lazy round's chunk lives in the slots
    // [0, chunk), a full round's K candidates in [0, K) (checked below).
    let chunk = match cfg.evaluation {
        Evaluation::Full => cfg.candidates,
        Evaluation::Lazy => LAZY_CHUNK.min(cfg.candidates),
    };
    // The last chosen plan (its first action was applied).
    let mut plan: Vec<Action> = Vec::new();
    while !env.is_done() {
        let s = core_state(env);
        let obs = controller.policy.observation(&controller.geometry, &s, &task);
        let d = match quantized {
            None => sampler.step_ensemble(controller, members, primary, &s, &task, &mut rng, ws),
            Some(q) => sampler.step_model(q, controller, members, primary, &s, &task, &mut rng, ws),
        }
        .map_err(|e| e.to_string())?;
        ep.resample_rounds += d.telemetry.rounds.saturating_sub(1);
        ep.rejected += d.telemetry.rejected as u64;
        match d.status {
            Status::Safe(ch) => {
                if shield.is_some() {
                    let slot = ch.index as usize % chunk.max(1);
                    // H actions, or with the brake tail the certified prefix (then the brake).
                    plan = ws.action_sequence(slot, ch.plan_len as usize).copied().collect();
                    let first = plan.first().copied().map(|a| controller.bounds.clip(a));
                    if first != Some(d.action) || ws.first_raw.get(slot) != Some(&ch.raw) {
                        return Err(format!(
                            "the chosen plan is not in workspace slot {slot} (candidate {}): the core's workspace layout changed",
                            ch.index
                        ));
                    }
                }
                let st = env.step([d.action[0] as f64, d.action[1] as f64]);
                ep.tally.step(&st.safety, Mark::Plan);
                ep.samples += 1;
                ep.steps.push(StepRecord {
                    obs,
                    raw_action: ch.raw,
                    mean: ch.mean,
                    from_primary: ch.from_primary,
                    reward: st.reward,
                    violation: st.safety.violation,
                    boundary_violation: st.safety.boundary_violation,
                    min_clearance: st.safety.min_clearance,
                });
            }
            Status::NoSafeTrajectory => {
                let st = env.fail();
                ep.failed = true;
                if let Some(sh) = shield {
                    // The arm keeps moving until it is at rest, every step counted.
                    let mut remainder = plan.iter().skip(1);
                    let mut braking = false;
                    for _ in 0..cfg.horizon + MAX_BRAKE_STEPS {
                        if env.state().qd.iter().all(|v| v.abs() < AT_REST) {
                            break;
                        }
                        let s = core_state(env);
                        let b = brake(&s, sh.gain(), &controller.bounds);
                        if !braking && sh.admits(&s, b, &obstacles)? {
                            braking = true;
                            ep.shield_brakes += 1;
                        }
                        let (a, mark) = match (braking, remainder.next()) {
                            (false, Some(a)) => (controller.bounds.clip(*a), Mark::Backup),
                            _ => (b, Mark::Brake),
                        };
                        braking |= mark == Mark::Brake;
                        let m = env.keep_moving([a[0] as f64, a[1] as f64]);
                        ep.tally.step(&m.safety, mark);
                        ep.samples += 1;
                    }
                }
                // The failure cost belongs to the last executed action's return; a failure
                // at t = 0 has no action to blame and is recorded with the policy's mean.
                match ep.steps.last_mut() {
                    Some(last) => last.reward += st.reward,
                    None => ep.steps.push(StepRecord {
                        obs,
                        raw_action: controller.policy.mean.forward(&obs),
                        mean: controller.policy.mean.forward(&obs),
                        from_primary: false,
                        reward: st.reward,
                        violation: st.safety.violation,
                        boundary_violation: st.safety.boundary_violation,
                        min_clearance: st.safety.min_clearance,
                    }),
                }
            }
        }
    }
    Ok(ep)
}

/// One episode of the baseline: the Gaussian policy acts alone (no model, no filter); each
/// step with an actual violation costs `violation_cost` (thesis fig. 3.9-3.10: 20 and 100).
/// Runs from `env`'s current (freshly reset) state.
pub fn policy_episode<const O: usize, const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    env: &mut ReachEnv,
    rng_seed: u64,
    controller: &Controller<O, H1, H2, P1, P2>,
    std: &PolicyStd,
    violation_cost: f64,
) -> Result<Episode<O>, String> {
    let (goal, obstacles) = core_world(env)?;
    let task = Task { goal, obstacles: &obstacles };
    let mut rng = ControlRng::seed_from_u64(rng_seed);
    let mut ep = Episode { tally: Tally { episodes: 1, ..Tally::EMPTY }, ..Episode::default() };
    while !env.is_done() {
        let s = core_state(env);
        let obs = controller.policy.observation(&controller.geometry, &s, &task);
        let mean = controller.policy.mean.forward(&obs);
        let (action, raw) = sample_gaussian(&mut rng, mean, std, &controller.bounds);
        let st = env.step([action[0] as f64, action[1] as f64]);
        ep.tally.step(&st.safety, Mark::Plan);
        ep.samples += 1;
        let cost = if st.safety.violation { violation_cost } else { 0.0 };
        ep.steps.push(StepRecord {
            obs,
            raw_action: raw,
            mean,
            from_primary: false,
            reward: st.reward - cost,
            violation: st.safety.violation,
            boundary_violation: st.safety.boundary_violation,
            min_clearance: st.safety.min_clearance,
        });
    }
    Ok(ep)
}
