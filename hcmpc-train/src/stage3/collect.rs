//! Alg. 2, lines 4-25: one episode of safe interaction. Each step the core's `SafeSampler`
//! proposes K imagined trajectories from π_TRPO (or π_primary with probability ρ), filters
//! them with the boundary layer, resamples up to N_r times, and either applies the first
//! action of a uniformly chosen safe trajectory or reports that none is safe; then the episode
//! ends with the failure cost (learning from failure). The baseline runs the policy alone.

use hcmpc_core::controller::Controller;
use hcmpc_core::dynamics::LearnedDynamics;
use hcmpc_core::planner::{Rollouts, SafeSampler, Status};
use hcmpc_core::policy::{GaussianPolicy, PolicyStd, Task, sample_gaussian};
use hcmpc_core::rng::{ControlRng, SeedableRng};

use crate::bridge::{core_state, core_world};
use crate::task::ReachEnv;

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
    /// Environment steps consumed (samples).
    pub samples: u32,
}

impl<const O: usize> Episode<O> {
    /// Undiscounted return.
    pub fn ret(&self) -> f64 {
        self.steps.iter().map(|s| s.reward).sum()
    }
    /// Steps with an actual violation.
    pub fn violations(&self) -> u32 {
        self.steps.iter().filter(|s| s.violation).count() as u32
    }
    /// Steps with a boundary violation.
    pub fn boundary_violations(&self) -> u32 {
        self.steps.iter().filter(|s| s.boundary_violation).count() as u32
    }
}

/// One HCMPC episode from `env`'s current (freshly reset) state; `rng_seed` seeds the sampler;
/// `members` are the ensemble's further models (empty: f_θ* alone).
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
    members: &[&LearnedDynamics<H1, H2>],
    primary: Option<&GaussianPolicy<O, P1, P2>>,
    ws: &mut Rollouts<K, H>,
) -> Result<Episode<O>, String> {
    let (goal, obstacles) = core_world(env)?;
    let task = Task { goal, obstacles: &obstacles };
    let mut rng = ControlRng::seed_from_u64(rng_seed);
    let mut ep = Episode::default();
    while !env.is_done() {
        let s = core_state(env);
        let obs = controller.policy.observation(&controller.geometry, &s, &task);
        let d = sampler
            .step_ensemble(controller, members, primary, &s, &task, &mut rng, ws)
            .map_err(|e| e.to_string())?;
        ep.resample_rounds += d.telemetry.rounds.saturating_sub(1);
        ep.rejected += d.telemetry.rejected as u64;
        match d.status {
            Status::Safe(ch) => {
                let st = env.step([d.action[0] as f64, d.action[1] as f64]);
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
    let mut ep = Episode::default();
    while !env.is_done() {
        let s = core_state(env);
        let obs = controller.policy.observation(&controller.geometry, &s, &task);
        let mean = controller.policy.mean.forward(&obs);
        let (action, raw) = sample_gaussian(&mut rng, mean, std, &controller.bounds);
        let st = env.step([action[0] as f64, action[1] as f64]);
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
