//! Episodes on the simulator, acting through the core: π_RAND (the core's uniform actuator
//! sample), π_MPC (the core's `RandomShooting` + `ReacherCost` over the learned model) and
//! π_φ (the core's `GaussianPolicy::mean_action`). The trainer never re-implements a rollout
//! or a decision; it only moves states between the f64 simulator and the f32 core.

use crate::bridge::{controller_geometry, core_world, to_core};
use crate::config::{Config, MAX_CANDIDATES, MAX_HORIZON, Scenario as ScenarioCfg};
use crate::data::Traj;
use crate::nn::boxed_zeroed;
use crate::task::{ReachEnv, ScenarioKind, TaskConfig};
use hcmpc_core::arm::{ArmGeometry, ArmState, Obstacle};
use hcmpc_core::dynamics::{Action, LearnedDynamics};
use hcmpc_core::planner::{RandomShooting, RandomShootingConfig, ReacherCost, Rollouts};
use hcmpc_core::policy::{ActionBounds, GaussianPolicy, ObservationKind, Task};
use hcmpc_core::rng::{ControlRng, SeedableRng};

/// The planner workspace of stage 1 (K ≤ [`MAX_CANDIDATES`], H ≤ [`MAX_HORIZON`]).
pub type Workspace = Rollouts<MAX_CANDIDATES, MAX_HORIZON>;

/// A seed for one purpose of one run: splitmix64 over the master seed, a tag and indices, so
/// every stream is independent of how many others were drawn before it (resume-safe).
pub fn derive(seed: u64, tag: &str, a: u64, b: u64) -> u64 {
    fn mix(mut z: u64) -> u64 {
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for b in tag.bytes() {
        h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
    }
    mix(mix(mix(seed ^ mix(h)) ^ a) ^ b.wrapping_mul(0xD6E8_FEB8_6659_FD93))
}

/// The simulator task of a configuration: the arm is Reacher-v5 scaled by `[plant]`.
pub fn task_config(cfg: &Config) -> TaskConfig {
    TaskConfig {
        arm: cfg.plant.apply(&crate::sim::ArmParams::reacher_v5()),
        scenario: match cfg.task.scenario {
            ScenarioCfg::Fixed => ScenarioKind::Fixed,
            ScenarioCfg::Random => ScenarioKind::Random,
        },
        episode_len: cfg.task.episode_len,
        reward: crate::task::RewardParams {
            failure_weight: cfg.stage3.failure_cost_weight,
            ..crate::task::RewardParams::default()
        },
        ..TaskConfig::default()
    }
}

/// The task of a configuration on the nominal arm (`[plant]` ignored): what the controller
/// is told of the arm (its geometry, its plant bounds), whatever arm it runs on.
pub fn nominal_task(cfg: &Config) -> TaskConfig {
    TaskConfig { arm: crate::sim::ArmParams::reacher_v5(), ..task_config(cfg) }
}

/// Observation (the core's Reacher13 layout, unnormalized) of a state.
pub fn observe(g: &ArmGeometry, s: &ArmState, goal: [f32; 2], obstacles: &[Obstacle]) -> [f32; 13] {
    let mut o = [0.0f32; 13];
    ObservationKind::Reacher13.observe(g, s, goal, obstacles, &mut o);
    o
}

/// What an episode left behind.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Episode {
    pub traj: Traj,
    /// Observation of every state but the last (D* inputs).
    pub obs: Vec<[f32; 13]>,
    /// Sum of the task's rewards.
    pub ret: f64,
    /// Fingertip-goal distance at the end, m.
    pub final_dist: f64,
    /// Smallest clearance to an obstacle over the episode, m.
    pub min_clearance: f64,
    /// Steps that penetrated an obstacle (stages 1-2 are unconstrained; reported only).
    pub violations: usize,
}

/// Runs one episode from the scenario of `env_seed`; `act` chooses every action from the
/// core state, the goal and the obstacles.
pub fn run_episode(
    task: &TaskConfig,
    env_seed: u64,
    mut act: impl FnMut(&ArmState, [f32; 2], &[Obstacle]) -> Action,
) -> Episode {
    let mut env = ReachEnv::new(task.clone()).expect("valid task");
    env.reset(env_seed);
    let g = controller_geometry(task);
    let (goal, obstacles) = core_world(&env).expect("scenario obstacles are valid");
    let mut ep = Episode { min_clearance: f64::INFINITY, ..Episode::default() };
    ep.traj.states.push(to_core(env.state()).to_array());
    while !env.is_done() {
        let s = to_core(env.state());
        ep.obs.push(observe(&g, &s, goal, &obstacles));
        let a = ActionBounds::UNIT.clip(act(&s, goal, &obstacles));
        let step = env.step([a[0] as f64, a[1] as f64]);
        ep.ret += step.reward;
        ep.min_clearance = ep.min_clearance.min(step.safety.min_clearance);
        ep.violations += step.safety.violation as usize;
        ep.traj.actions.push(a);
        ep.traj.states.push(to_core(env.state()).to_array());
    }
    ep.final_dist = env.distance();
    ep
}

/// π_RAND: uniform over the actuator range, from the stream of `rng_seed`.
pub fn random_episode(task: &TaskConfig, env_seed: u64, rng_seed: u64) -> Episode {
    let mut rng = ControlRng::seed_from_u64(rng_seed);
    run_episode(task, env_seed, |_, _, _| ActionBounds::UNIT.sample_uniform(&mut rng))
}

/// A random rollout of `steps` actions from the task's start distribution (D_RAND): the arm
/// alone, no episode limit.
pub fn random_rollout(task: &TaskConfig, env_seed: u64, rng_seed: u64, steps: usize) -> Traj {
    let mut env = ReachEnv::new(task.clone()).expect("valid task");
    env.reset(env_seed);
    let arm = env.arm().clone();
    let mut s = *env.state();
    let mut rng = ControlRng::seed_from_u64(rng_seed);
    let mut t = Traj { states: vec![to_core(&s).to_array()], actions: Vec::with_capacity(steps), val: false };
    for _ in 0..steps {
        let a = ActionBounds::UNIT.sample_uniform(&mut rng);
        arm.step(&mut s, [a[0] as f64, a[1] as f64]);
        t.actions.push(a);
        t.states.push(to_core(&s).to_array());
    }
    t
}

/// The stage-1 MPC of a configuration (the core's planner and cost settings).
#[derive(Clone, Copy, Debug)]
pub struct Mpc {
    pub planner: RandomShooting,
    pub control_weight: f32,
}

impl Mpc {
    pub fn new(cfg: &Config) -> Self {
        let m = &cfg.stage1.mpc;
        let planner = RandomShooting::new(RandomShootingConfig {
            candidates: m.candidates,
            horizon: m.horizon,
            brake_gain: m.brake_gain as f32,
        })
        .expect("validated configuration");
        Self { planner, control_weight: m.control_weight as f32 }
    }

    /// One decision of π_MPC from `s` (the core's `RandomShooting::step`).
    pub fn act<const H1: usize, const H2: usize>(
        &self,
        model: &LearnedDynamics<H1, H2>,
        g: &ArmGeometry,
        s: &ArmState,
        goal: [f32; 2],
        rng: &mut ControlRng,
        ws: &mut Workspace,
    ) -> Action {
        let cost = ReacherCost::new(*g, goal, self.control_weight).expect("finite goal and weight");
        match self.planner.step(model, &ActionBounds::UNIT, &cost, s, rng, ws) {
            Ok(d) => d.action,
            // Unreachable for finite states (the simulator's are); brake as the core would.
            Err(_) => hcmpc_core::planner::brake(s, 0.25, &ActionBounds::UNIT),
        }
    }

    /// An episode of π_MPC.
    pub fn episode<const H1: usize, const H2: usize>(
        &self,
        model: &LearnedDynamics<H1, H2>,
        task: &TaskConfig,
        env_seed: u64,
        rng_seed: u64,
    ) -> Episode {
        let mut ws = boxed_zeroed::<Workspace>();
        let mut rng = ControlRng::seed_from_u64(rng_seed);
        let g = controller_geometry(task);
        run_episode(task, env_seed, |s, goal, _| self.act(model, &g, s, goal, &mut rng, &mut ws))
    }
}

/// An episode of the policy mean μ_φ (the core's `mean_action`).
pub fn policy_episode<const P1: usize, const P2: usize>(
    policy: &GaussianPolicy<13, P1, P2>,
    task: &TaskConfig,
    env_seed: u64,
) -> Episode {
    let g = controller_geometry(task);
    run_episode(task, env_seed, |s, goal, obstacles| policy.mean_action(&g, s, &Task { goal, obstacles }))
}

/// `f(0..n)` on up to `threads` threads; results in index order (so they do not depend on
/// the thread count).
pub fn par_map<T: Send>(n: usize, threads: usize, f: impl Fn(usize) -> T + Sync) -> Vec<T> {
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicUsize, Ordering};
    let next = AtomicUsize::new(0);
    let slots: Mutex<Vec<Option<T>>> = Mutex::new((0..n).map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..threads.clamp(1, n.max(1)) {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= n {
                        break;
                    }
                    let v = f(i);
                    slots.lock().expect("no worker panicked")[i] = Some(v);
                }
            });
        }
    });
    slots.into_inner().expect("no worker panicked").into_iter().map(|v| v.expect("every index ran")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_differ_by_purpose_and_index() {
        let a = derive(1, "rand", 0, 0);
        assert_ne!(a, derive(1, "rand", 1, 0));
        assert_ne!(a, derive(1, "rand", 0, 1));
        assert_ne!(a, derive(1, "mpc", 0, 0));
        assert_ne!(a, derive(2, "rand", 0, 0));
        assert_eq!(a, derive(1, "rand", 0, 0));
    }

    #[test]
    fn par_map_keeps_order() {
        assert_eq!(par_map(7, 3, |i| i * i), (0..7).map(|i| i * i).collect::<Vec<_>>());
        assert!(par_map(0, 2, |i| i).is_empty());
    }

    #[test]
    fn random_rollouts_follow_the_simulator() {
        let cfg = Config::profile(crate::config::Profile::Embedded);
        let task = task_config(&cfg);
        let t = random_rollout(&task, 5, 6, 20);
        assert_eq!((t.states.len(), t.actions.len()), (21, 20));
        assert_eq!(t, random_rollout(&task, 5, 6, 20));
        let ep = random_episode(&task, 5, 6);
        assert_eq!(ep.traj.len(), 50);
        assert_eq!(ep.obs.len(), 50);
        // The first actions are the same stream as the rollout's.
        assert_eq!(ep.traj.actions[..20], t.actions[..]);
        assert!(ep.traj.actions.iter().flatten().all(|a| (-1.0..=1.0).contains(a)));
        assert!(ep.ret < 0.0 && ep.final_dist > 0.0);
    }
}
