//! Episodes on the simulator, acting through the core: π_RAND (the core's uniform actuator
//! sample, through the model-free shield), π_MPC (safe MPC in the core's deployed mode, or
//! the thesis' `RandomShooting`), π_φ alone (`GaussianPolicy::mean_action`) or filtered (the
//! deployed mode's `Supervisor::step`). The trainer never re-implements a rollout or a
//! decision; it only moves states between the f64 simulator and the f32 core, and applies
//! whatever the controller returns to the simulated arm, counting every step.

use crate::bridge::{controller_geometry, core_world, to_core};
use crate::config::{Config, MAX_CANDIDATES, MAX_HORIZON, MpcCost, Scenario as ScenarioCfg};
use crate::deploy::Settings;
use crate::deploy::cost::Navigator;
use crate::learn::data::Traj;
use crate::learn::nn::boxed_zeroed;
use crate::report::accounting::Tally;
use crate::report::render::Mark;
use crate::shapes::OBS;
use crate::task::{ReachEnv, ScenarioKind, TaskConfig};
use anyhow::anyhow;
use hcmpc_core::arm::{ArmGeometry, ArmState, Obstacle};
use hcmpc_core::controller::Controller;
use hcmpc_core::dynamics::{Action, LearnedDynamics};
use hcmpc_core::planner::{
    RandomShooting, RandomShootingConfig, Rollouts, SafeShooting, SafeShootingConfig, brake,
};
use hcmpc_core::plant::PlantBounds;
use hcmpc_core::policy::{ActionBounds, GaussianPolicy, ObservationKind, Task};
use hcmpc_core::rng::{ControlRng, SeedableRng};
use hcmpc_core::safety::{BoundaryLayer, SafetyFilter, SweepConfig};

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

/// The simulator task of a configuration: the arm is Reacher-v5 scaled by `[plant]`, and
/// the real world (the capsules' radius, the obstacles' positions) is `[plant]`'s
/// ([`PlantScale::real_world`](crate::config::PlantScale::real_world)).
pub fn task_config(cfg: &Config) -> TaskConfig {
    TaskConfig {
        arm: cfg.plant.apply(&crate::sim::ArmParams::reacher_v5()),
        real: cfg.plant.real_world(),
        scenario: match cfg.task.scenario {
            ScenarioCfg::Fixed => ScenarioKind::Fixed,
            ScenarioCfg::Random => ScenarioKind::Random,
        },
        episode_len: cfg.task.episode_len,
        delta: cfg.stage3.delta,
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
    TaskConfig {
        arm: crate::sim::ArmParams::reacher_v5(),
        real: crate::task::RealWorld::STATED,
        ..task_config(cfg)
    }
}

/// Observation (the core's Reacher13 layout, unnormalized) of a state.
pub fn observe(g: &ArmGeometry, s: &ArmState, goal: [f32; 2], obstacles: &[Obstacle]) -> [f32; OBS] {
    let mut o = [0.0f32; OBS];
    ObservationKind::Reacher13.observe(g, s, goal, obstacles, &mut o);
    o
}

/// What an episode left behind.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Episode {
    /// The applied actions (whatever mode chose them) and the states they led to.
    pub traj: Traj,
    /// Observation of every state but the last (D* inputs).
    pub obs: Vec<[f32; OBS]>,
    /// Per step, the mode that chose the action.
    pub marks: Vec<Mark>,
    /// Sum of the task's rewards.
    pub ret: f64,
    /// Fingertip-goal distance at the end, m.
    pub final_dist: f64,
    /// Smallest clearance to an obstacle over the episode, m.
    pub min_clearance: f64,
    /// Steps that penetrated an obstacle.
    pub violations: usize,
    /// The ground truth of every step (one episode).
    pub tally: Tally,
}

/// One step's decision: the action and the mode that chose it.
pub type Act = (Action, Mark);

/// Runs one episode from the scenario of `env_seed`; `act` chooses every action from the
/// core state and the task (goal, obstacles), and it is applied to the simulated arm
/// whatever mode chose it (the fallback is physical).
pub fn run_episode(
    task: &TaskConfig,
    env_seed: u64,
    mut act: impl FnMut(&ArmState, &Task<'_>) -> anyhow::Result<Act>,
) -> anyhow::Result<Episode> {
    let mut env = ReachEnv::new(task.clone()).map_err(|e| anyhow!("task: {e}"))?;
    env.reset(env_seed);
    let g = controller_geometry(task);
    let (goal, obstacles) = core_world(&env).map_err(|e| anyhow!("scenario: {e}"))?;
    let t = Task { goal, obstacles: &obstacles };
    let mut ep = Episode { min_clearance: f64::INFINITY, ..Episode::default() };
    ep.tally.episodes = 1;
    ep.traj.states.push(to_core(env.state()).to_array());
    while !env.is_done() {
        let s = to_core(env.state());
        ep.obs.push(observe(&g, &s, goal, &obstacles));
        let (a, mark) = act(&s, &t)?;
        let a = ActionBounds::UNIT.clip(a);
        let step = env.step([a[0] as f64, a[1] as f64]);
        ep.ret += step.reward;
        ep.min_clearance = ep.min_clearance.min(step.safety.min_clearance);
        ep.violations += step.safety.violation as usize;
        ep.tally.step(&step.safety, mark);
        ep.traj.actions.push(a);
        ep.marks.push(mark);
        ep.traj.states.push(to_core(env.state()).to_array());
    }
    ep.final_dist = env.distance();
    Ok(ep)
}

/// The model-free shield of random exploration (the core's `SafetyFilter::admits`): an
/// action is applied only if, whatever the arm within the plant bounds does, it keeps the
/// arm clear of the layer for one period and leaves it able to brake to rest clear of it;
/// otherwise the brake applies.
#[derive(Clone, Copy, Debug)]
pub struct Shield {
    geometry: ArmGeometry,
    layer: BoundaryLayer,
    plant: PlantBounds,
    gain: f32,
}

impl Shield {
    /// The shield of a configuration: δ of `stage3.delta`, the nominal arm's plant bounds,
    /// the brake of `stage1.mpc.brake_gain`.
    pub fn new(cfg: &Config) -> anyhow::Result<Self> {
        Self::with(cfg, cfg.stage3.delta, cfg.stage1.mpc.brake_gain)
    }

    /// The shield of a configuration with layer `delta` (m) and brake gain `gain`.
    pub fn with(cfg: &Config, delta: f64, gain: f64) -> anyhow::Result<Self> {
        let layer =
            BoundaryLayer::new(delta as f32).map_err(|e| anyhow!("shield layer δ = {delta}: {e:?}"))?;
        let plant = cfg.plant_bounds()?;
        let gain = gain as f32;
        plant.check_brake(gain).map_err(|e| anyhow!("brake gain {gain}: {e:?}"))?;
        Ok(Self { geometry: controller_geometry(&task_config(cfg)), layer, plant, gain })
    }

    /// The brake's gain.
    pub fn gain(&self) -> f32 {
        self.gain
    }

    /// Whether the shield admits `a` at `s` (`SafetyFilter::admits` with the plant bounds).
    pub fn admits(&self, s: &ArmState, a: Action, obstacles: &[Obstacle]) -> Result<bool, String> {
        let f = SafetyFilter::new(self.geometry, obstacles, self.layer, SweepConfig::DEFAULT)
            .and_then(|f| f.with_plant(self.plant, self.gain))
            .map_err(|e| format!("shield: {e:?}"))?;
        let mut checks = 0;
        Ok(f.admits(s, &a, &mut checks))
    }

    /// `a` if the shield admits it at `s`, else the brake.
    pub fn act(&self, s: &ArmState, a: Action, obstacles: &[Obstacle]) -> anyhow::Result<Act> {
        Ok(if self.admits(s, a, obstacles).map_err(|e| anyhow!(e))? {
            (a, Mark::Plan)
        } else {
            (brake(s, self.gain, &ActionBounds::UNIT), Mark::Brake)
        })
    }
}

/// π_RAND: uniform over the actuator range, from the stream of `rng_seed`, through the
/// shield when one is given.
pub fn random_episode(
    task: &TaskConfig,
    env_seed: u64,
    rng_seed: u64,
    shield: Option<&Shield>,
) -> anyhow::Result<Episode> {
    let mut rng = ControlRng::seed_from_u64(rng_seed);
    run_episode(task, env_seed, |s, t| {
        let a = ActionBounds::UNIT.sample_uniform(&mut rng);
        match shield {
            Some(sh) => sh.act(s, a, t.obstacles),
            None => Ok((a, Mark::Plan)),
        }
    })
}

/// A random rollout of `steps` actions from the task's start distribution (D_RAND), through
/// the shield when one is given: the applied actions and the ground truth of every step.
pub fn random_rollout(
    task: &TaskConfig,
    env_seed: u64,
    rng_seed: u64,
    steps: usize,
    shield: Option<&Shield>,
) -> anyhow::Result<(Traj, Tally)> {
    let long = TaskConfig { episode_len: steps, ..task.clone() };
    let ep = random_episode(&long, env_seed, rng_seed, shield)?;
    Ok((ep.traj, ep.tally))
}

/// The stage-1 MPC of a configuration: safe MPC in the core's deployed mode
/// (`Supervisor::step_shooting`: the cheapest certified of K random sequences, the backup
/// plan, the brake), or the thesis' unconstrained random shooting (`RandomShooting`).
#[derive(Clone, Debug)]
pub struct Mpc {
    /// The random-shooting planner (K sequences of H actions).
    pub planner: RandomShooting,
    /// Weight of `|a|²` in the cost (`stage1.mpc.control_weight`).
    pub control_weight: f32,
    /// The reaching cost (`stage1.mpc.cost`).
    pub cost: MpcCost,
    /// Safe MPC's deployed settings and plant bounds (`None`: the thesis' MPC).
    safe: Option<(Settings, PlantBounds)>,
}

impl Mpc {
    /// `safe`: safe MPC (stage 1's default); else the thesis' random shooting.
    pub fn new(cfg: &Config, safe: bool) -> anyhow::Result<Self> {
        let m = &cfg.stage1.mpc;
        let planner = RandomShooting::new(RandomShootingConfig {
            candidates: m.candidates,
            horizon: m.horizon,
            brake_gain: m.brake_gain as f32,
        })
        .map_err(|e| anyhow!("stage1.mpc: {e:?}"))?;
        let safe =
            if safe { Some((Settings::safe_mpc(cfg, m.candidates), cfg.plant_bounds()?)) } else { None };
        Ok(Self { planner, control_weight: m.control_weight as f32, cost: m.cost, safe })
    }

    /// A navigator of this MPC's cost (one per episode: the grid is built once).
    pub fn navigator(&self) -> Navigator {
        Navigator::of(self.cost, self.control_weight)
    }

    /// Whether this is safe MPC.
    pub fn is_safe(&self) -> bool {
        self.safe.is_some()
    }

    /// The expert's action from `s` (DAgger's label): safe MPC's cheapest certified first
    /// action (the brake when none is certified), or random shooting's cheapest; the cost
    /// from `nav` ([`navigator`](Self::navigator), one per episode).
    #[allow(clippy::too_many_arguments)]
    pub fn label<const H1: usize, const H2: usize>(
        &self,
        model: &LearnedDynamics<H1, H2>,
        g: &ArmGeometry,
        s: &ArmState,
        task: &Task<'_>,
        rng: &mut ControlRng,
        ws: &mut Workspace,
        nav: &mut Navigator,
    ) -> anyhow::Result<Action> {
        let cost = nav.cost(g, task)?;
        match &self.safe {
            None => Ok(self
                .planner
                .step(model, &ActionBounds::UNIT, &cost, s, rng, ws)
                .map_err(|e| anyhow!("{e:?}"))?
                .action),
            Some((set, plant)) => {
                let layer = BoundaryLayer::per_step(&set.layer.iter().map(|d| *d as f32).collect::<Vec<_>>())
                    .map_err(|e| anyhow!("{e:?}"))?;
                let filter = SafetyFilter::new(*g, task.obstacles, layer, SweepConfig::DEFAULT)
                    .and_then(|f| f.with_plant(*plant, set.brake_gain as f32))
                    .map_err(|e| anyhow!("safe MPC filter: {e:?}"))?;
                let shooting = SafeShooting::new(SafeShootingConfig {
                    candidates: set.candidates,
                    horizon: set.horizon,
                    brake_gain: set.brake_gain as f32,
                })
                .map_err(|e| anyhow!("{e:?}"))?;
                let d = shooting
                    .step(model, &ActionBounds::UNIT, &cost, s, &filter, rng, ws)
                    .map_err(|e| anyhow!("{e:?}"))?;
                Ok(d.action)
            }
        }
    }

    /// An episode of π_MPC (safe MPC with its physical fallback, or the thesis' MPC).
    pub fn episode<const H1: usize, const H2: usize>(
        &self,
        model: &LearnedDynamics<H1, H2>,
        task: &TaskConfig,
        env_seed: u64,
        rng_seed: u64,
    ) -> anyhow::Result<Episode> {
        let mut ws = boxed_zeroed::<Workspace>();
        let mut rng = ControlRng::seed_from_u64(rng_seed);
        let g = controller_geometry(task);
        let mut nav = self.navigator();
        match &self.safe {
            None => run_episode(task, env_seed, |s, t| {
                let cost = nav.cost(&g, t)?;
                let d = self.planner.step(model, &ActionBounds::UNIT, &cost, s, &mut rng, &mut ws);
                Ok((d.map_err(|e| anyhow!("{e:?}"))?.action, Mark::Plan))
            }),
            Some((set, plant)) => {
                let mut sup = crate::deploy::supervisor(*plant, set, g)?;
                run_episode(task, env_seed, |s, t| {
                    let cost = nav.cost(&g, t)?;
                    let d = sup
                        .step_shooting(model, g, ActionBounds::UNIT, &cost, s, t, &mut rng, &mut *ws)
                        .map_err(|e| anyhow!("safe MPC: {e:?}"))?;
                    Ok((d.action, crate::deploy::mark(&d.mode)))
                })
            }
        }
    }
}

/// An episode of the policy mean μ_φ acting alone (the core's `mean_action`; no filter).
pub fn policy_episode<const P1: usize, const P2: usize>(
    policy: &GaussianPolicy<OBS, P1, P2>,
    task: &TaskConfig,
    env_seed: u64,
) -> anyhow::Result<Episode> {
    let g = controller_geometry(task);
    run_episode(task, env_seed, |s, t| Ok((policy.mean_action(&g, s, t), Mark::Plan)))
}

/// An episode of a controller's policy in the core's deployed mode (`Supervisor::step`:
/// the mean first, the certified backup, the brake): the policy filtered, the fallback
/// physical.
pub fn deployed_episode<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    controller: &Controller<OBS, H1, H2, P1, P2>,
    plant: PlantBounds,
    settings: &Settings,
    task: &TaskConfig,
    env_seed: u64,
    rng_seed: u64,
) -> anyhow::Result<Episode> {
    let mut sup = crate::deploy::supervisor(plant, settings, controller.geometry)?;
    let mut ws = boxed_zeroed::<Workspace>();
    sup.reseed(rng_seed);
    run_episode(task, env_seed, |s, t| {
        let d = sup.step(controller, s, t, &mut *ws).map_err(|e| anyhow!("deployed policy: {e:?}"))?;
        Ok((d.action, crate::deploy::mark(&d.mode)))
    })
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
        let (t, tally) = random_rollout(&task, 5, 6, 20, None).unwrap();
        assert_eq!((t.states.len(), t.actions.len()), (21, 20));
        assert_eq!((tally.episodes, tally.steps), (1, 20));
        assert_eq!(t, random_rollout(&task, 5, 6, 20, None).unwrap().0);
        let ep = random_episode(&task, 5, 6, None).unwrap();
        assert_eq!(ep.traj.len(), 50);
        assert_eq!(ep.obs.len(), 50);
        // The first actions are the same stream as the rollout's.
        assert_eq!(ep.traj.actions[..20], t.actions[..]);
        assert!(ep.traj.actions.iter().flatten().all(|a| (-1.0..=1.0).contains(a)));
        assert!(ep.ret < 0.0 && ep.final_dist > 0.0);
    }

    /// The env of the embedded profile on the arm of the `--plant` list `list`, at rest at the
    /// pose q = (0, π/2) (link 1 along x, link 2 straight up from the elbow) beside an obstacle
    /// of radius 2 cm stated at (0.16, 0.05): 6 cm from link 2's axis and 7.8 cm from the elbow,
    /// so the stated arm's clearance is 0.06 − 0.02 − 0.01 = 3 cm.
    fn at_the_known_pose(list: &str) -> ReachEnv {
        let mut cfg = Config::profile(crate::config::Profile::Embedded);
        cfg.plant = crate::config::PlantScale::parse(list, "--plant").unwrap();
        let mut env = ReachEnv::new(task_config(&cfg)).unwrap();
        env.reset_to(crate::task::Scenario {
            goal: [0.0, 0.15],
            obstacles: vec![crate::task::Obstacle { x: 0.16, y: 0.05, radius: 0.02 }],
            start: crate::sim::ArmState::new(0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0),
        });
        env
    }

    /// The ground truth's clearance of the known pose: over a step at rest (the arm does not
    /// move: no torque, no speed, no gravity in the plane) and at the pose itself.
    fn truth(env: &mut ReachEnv) -> f64 {
        let swept = env.step([0.0, 0.0]).safety.min_clearance;
        assert_eq!(env.state().q, [0.0, std::f64::consts::FRAC_PI_2], "at rest");
        let still = env.fail().safety.min_clearance;
        assert_eq!(swept, still);
        still
    }

    #[test]
    fn a_longer_link_1_and_thicker_capsules_reach_the_obstacle_sooner_in_the_ground_truth() {
        let nominal = truth(&mut at_the_known_pose(""));
        assert!((nominal - 0.03).abs() < 1e-12, "{nominal}");
        // l1 × 1.01: link 1 is 1 mm longer, the elbow and link 2 with it 1 mm nearer.
        let mut env = at_the_known_pose("l1=1.01");
        assert_eq!(env.truth_geometry().l1, 0.1 * 1.01);
        assert!((nominal - truth(&mut env) - 0.001).abs() < 1e-12);
        // radius × 1.1: the capsules are 1 mm thicker (1 cm → 1.1 cm).
        let mut env = at_the_known_pose("radius=1.1");
        assert!((env.truth_geometry().capsule_radius - 0.011).abs() < 1e-15);
        assert_eq!(env.geometry().capsule_radius, 0.01, "the stated radius is kept");
        assert!((nominal - truth(&mut env) - 0.001).abs() < 1e-12);
        // Both: 2 mm.
        assert!((nominal - truth(&mut at_the_known_pose("l1=1.01,radius=1.1")) - 0.002).abs() < 1e-12);
        // Joint factors and the other keys leave the geometry alone.
        assert_eq!(truth(&mut at_the_known_pose("gear1=0.8,armature2=1.2,damping1=2")), nominal);
    }

    #[test]
    fn an_obstacle_offset_moves_the_real_obstacle_and_not_the_stated_one() {
        let mut env = at_the_known_pose("obstacle_dx=0.01,obstacle_dy=-0.004");
        let stated = crate::task::Obstacle { x: 0.16, y: 0.05, radius: 0.02 };
        assert_eq!(env.scenario().obstacles, vec![stated]);
        let real = env.real_obstacles()[0];
        assert!((real.x - 0.17).abs() < 1e-15 && (real.y - 0.046).abs() < 1e-15 && real.radius == 0.02);
        assert_eq!(env.real_scenario().obstacles, vec![real]);
        assert_eq!(
            (env.real_scenario().goal, env.real_scenario().start),
            (env.scenario().goal, env.scenario().start)
        );
        // The controller's world and the observation keep the stated obstacle.
        let (_, told) = crate::bridge::core_world(&env).unwrap();
        assert_eq!((told[0].centre(), told[0].radius()), ([0.16f32, 0.05], 0.02));
        let obs = env.observation();
        let tip = env.geometry().tip(env.state().q);
        assert_eq!((obs[10], obs[11]), (tip[0] - 0.16, tip[1] - 0.05));
        // The ground truth counts against the real one: 1 cm further from link 2 (y stays
        // within link 2's span).
        assert!((truth(&mut env) - 0.04).abs() < 1e-12);
        // 1 cm towards the arm.
        assert!((truth(&mut at_the_known_pose("obstacle_dx=-0.01")) - 0.02).abs() < 1e-12);
    }
}
