//! Held-out episodes in the deployed mode, scored: one closed-loop episode of a controller
//! on the simulated arm (`Supervisor::step`, the mode the firmware ships, or the policy mean
//! alone), one [`Row`] per episode (the simulator's ground truth of every step and the modes
//! that chose them), a [`Summary`] per controller; and the seeds such episodes are played on,
//! disjoint from every episode a run trained on ([`evaluation_seeds`] for `evaluate`,
//! [`selection_seeds`] for stage 3's choice of its final controller).
//!
//! **The fallback is physical**: whatever the controller returns (a new plan, the backup, the
//! brake) drives the simulated arm; nothing is frozen or reset within an episode.

use crate::bridge::{controller_geometry, core_state, core_world};
use crate::config::{Config, PlantScale, Scenario};
use crate::deploy::episodes::{Workspace, derive, par_map};
use crate::deploy::{self, Settings};
use crate::learn::nn::boxed_zeroed;
use crate::report::render::Mark;
use crate::shapes::OBS;
use crate::sim::ArmState as SimState;
use crate::task::{ReachEnv, Scenario as World, TaskConfig};
use anyhow::anyhow;
use hcmpc_core::arm::ArmState;
use hcmpc_core::dynamics::Action;
use hcmpc_core::policy::{ActionBounds, MeanPolicy, Task};
use hcmpc_core::rng::{ControlRng, SeedableRng};
use std::collections::HashSet;

/// Columns of `evaluation/<label>.csv`.
pub const COLUMNS: [&str; 15] = [
    "episode",
    "env_seed",
    "return",
    "final_distance_m",
    "success",
    "actual_violations",
    "boundary_violations",
    "new_plan_steps",
    "backup_steps",
    "brake_steps",
    "stop_steps",
    "uncertified_steps",
    "degraded_steps",
    "min_clearance_m",
    "us_per_step",
];

/// One evaluated episode.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Row {
    /// Index of the episode in its evaluation.
    pub episode: usize,
    /// Seed of the episode's scenario.
    pub env_seed: u64,
    /// Sum of the task's rewards.
    pub ret: f64,
    /// Fingertip-goal distance at the end, m.
    pub final_distance: f64,
    /// Final fingertip distance < 2 cm and no actual violation.
    pub success: bool,
    /// Steps whose swept clearance was < 0 (the arm touched the obstacle).
    pub violations: usize,
    /// Steps whose swept clearance was < δ.
    pub boundary: usize,
    /// Steps a newly certified plan drove.
    pub new_plan: usize,
    /// Steps the backup plan drove.
    pub backup: usize,
    /// Steps the brake drove (no certified plan held, or the stop out of the bounds).
    pub brake: usize,
    /// Of those, the stop's (`Mode::Stop`: the arm found out of the plant bounds).
    pub stop: usize,
    /// Backup steps whose re-check failed, plus brake steps.
    pub uncertified: usize,
    /// Steps the monitor marked degraded.
    pub degraded: usize,
    /// Smallest swept clearance of the episode, m.
    pub min_clearance: f64,
    /// Mean wall time of the controller's decision, µs.
    pub us_per_step: f64,
}

impl Row {
    /// The row's numbers in [`COLUMNS`] order.
    pub fn values(&self) -> Vec<f64> {
        vec![
            self.episode as f64,
            self.env_seed as f64,
            self.ret,
            self.final_distance,
            self.success as u8 as f64,
            self.violations as f64,
            self.boundary as f64,
            self.new_plan as f64,
            self.backup as f64,
            self.brake as f64,
            self.stop as f64,
            self.uncertified as f64,
            self.degraded as f64,
            self.min_clearance,
            self.us_per_step,
        ]
    }
}

/// The summary of one controller on one arm.
#[derive(Clone, Debug, PartialEq)]
pub struct Summary {
    /// `hcmpc`, `imitation`, `imitation-filtered`, `safe-mpc`.
    pub controller: String,
    /// The evaluation arm as a `--plant` list (`nominal`).
    pub plant: String,
    /// `fixed` or `random`.
    pub scenario: String,
    /// Episodes evaluated.
    pub episodes: usize,
    /// Mean return over the episodes.
    pub return_mean: f64,
    /// Standard deviation of the return over the episodes.
    pub return_std: f64,
    /// Share of the episodes that were a success ([`Row::success`]).
    pub success_rate: f64,
    /// Mean final fingertip distance, mm.
    pub final_distance_mm_mean: f64,
    /// Steps that penetrated an obstacle, over all episodes.
    pub actual_violations: usize,
    /// Steps that entered the δ layer, over all episodes.
    pub boundary_violations: usize,
    /// Steps the backup plan drove, over all episodes.
    pub backup_steps: usize,
    /// Steps the brake drove, over all episodes.
    pub brake_steps: usize,
    /// Steps of the stop out of the bounds (counted in `brake_steps` too).
    pub stop_steps: usize,
    /// Episodes in which the arm was stopped.
    pub stopped_episodes: usize,
    /// Smallest swept clearance over all episodes, mm.
    pub min_clearance_mm: f64,
    /// Mean wall time of a decision, µs.
    pub us_per_step: f64,
    /// File stem of this controller's outputs.
    pub label: String,
}

impl Summary {
    /// The summary of `rows`, the episodes of `controller` on the arm `plant` and `scenario`,
    /// written under `label`.
    pub fn of(controller: &str, plant: &PlantScale, scenario: Scenario, label: &str, rows: &[Row]) -> Self {
        let n = rows.len().max(1) as f64;
        let mean = |f: &dyn Fn(&Row) -> f64| rows.iter().map(f).sum::<f64>() / n;
        let ret = mean(&|r| r.ret);
        let var = mean(&|r| (r.ret - ret).powi(2));
        Self {
            controller: controller.to_string(),
            plant: plant.list(),
            scenario: scenario_name(scenario).to_string(),
            episodes: rows.len(),
            return_mean: ret,
            return_std: var.sqrt(),
            success_rate: mean(&|r| r.success as u8 as f64),
            final_distance_mm_mean: 1e3 * mean(&|r| r.final_distance),
            actual_violations: rows.iter().map(|r| r.violations).sum(),
            boundary_violations: rows.iter().map(|r| r.boundary).sum(),
            backup_steps: rows.iter().map(|r| r.backup).sum(),
            brake_steps: rows.iter().map(|r| r.brake).sum(),
            stop_steps: rows.iter().map(|r| r.stop).sum(),
            stopped_episodes: rows.iter().filter(|r| r.stop > 0).count(),
            min_clearance_mm: 1e3 * rows.iter().map(|r| r.min_clearance).fold(f64::INFINITY, f64::min),
            us_per_step: mean(&|r| r.us_per_step),
            label: label.to_string(),
        }
    }

    /// One JSON object (the fields of `--json`; a non-finite number is `null`).
    pub fn json(&self) -> String {
        let num = |v: f64| if v.is_finite() { format!("{v}") } else { "null".into() };
        let text = |s: &str| format!("\"{}\"", s.replace('\\', "\\\\").replace('"', "\\\""));
        let fields: [(&str, String); 17] = [
            ("controller", text(&self.controller)),
            ("plant", text(&self.plant)),
            ("scenario", text(&self.scenario)),
            ("episodes", self.episodes.to_string()),
            ("return_mean", num(self.return_mean)),
            ("return_std", num(self.return_std)),
            ("success_rate", num(self.success_rate)),
            ("final_distance_mm_mean", num(self.final_distance_mm_mean)),
            ("actual_violations", self.actual_violations.to_string()),
            ("boundary_violations", self.boundary_violations.to_string()),
            ("backup_steps", self.backup_steps.to_string()),
            ("brake_steps", self.brake_steps.to_string()),
            ("stop_steps", self.stop_steps.to_string()),
            ("stopped_episodes", self.stopped_episodes.to_string()),
            ("min_clearance_mm", num(self.min_clearance_mm)),
            ("us_per_step", num(self.us_per_step)),
            ("label", text(&self.label)),
        ];
        let body: Vec<String> = fields.iter().map(|(k, v)| format!("\"{k}\": {v}")).collect();
        format!("{{{}}}", body.join(", "))
    }
}

pub(crate) fn scenario_name(s: Scenario) -> &'static str {
    match s {
        Scenario::Fixed => "fixed",
        Scenario::Random => "random",
    }
}

/// Every env seed the run's pipeline draws a scenario from (for the default episode
/// counts of its configuration): the evaluation's seeds avoid them.
pub fn training_env_seeds(cfg: &Config) -> HashSet<u64> {
    let mut s = HashSet::new();
    let seed = cfg.seed;
    let (s1, s2, s3) = (&cfg.stage1, &cfg.stage2, &cfg.stage3);
    for r in 0..s1.rand_rollouts as u64 {
        s.insert(derive(seed, "rand-env", r, 0));
    }
    for it in 1..=s1.maxiter as u64 {
        for e in 0..s1.episodes_per_iter as u64 {
            s.insert(derive(seed, "s1-env", it, e));
        }
    }
    for e in 0..s2.expert_trajectories as u64 {
        s.insert(derive(seed, "s2-env", 0, e));
    }
    for round in 0..=s2.dagger_iterations as u64 {
        for e in 0..s2.dagger_episodes.max(1) as u64 {
            s.insert(derive(seed, "dagger-env", round, e));
            s.insert(derive(seed, "s2-pol-env", round, e));
        }
    }
    for e in 0..s2.eval_episodes as u64 {
        s.insert(derive(seed, "eval-env", 0, e));
    }
    // The baseline runs four times stage 3's iterations by default.
    for it in 0..4 * s3.iterations as u64 {
        for e in 0..s3.episodes_per_iter as u64 {
            s.insert(derive(seed, "s3-env", it, e));
        }
    }
    s
}

/// The evaluation's env seeds: a stream of its own, skipping any seed of
/// [`training_env_seeds`].
pub fn evaluation_seeds(cfg: &Config, n: usize) -> Vec<u64> {
    let train = training_env_seeds(cfg);
    (0u64..).map(|i| derive(cfg.seed, "evaluate-env", i, 0)).filter(|s| !train.contains(s)).take(n).collect()
}

/// Seeds of stage 3's selection of its final controller ([`deployed_rows`] on them): a
/// stream of their own, disjoint from every training episode and from the first 10 000 of
/// [`evaluation_seeds`], so that `evaluate` does not judge on the episodes the choice was
/// made on.
pub fn selection_seeds(cfg: &Config, n: usize) -> Vec<u64> {
    let mut skip = training_env_seeds(cfg);
    skip.extend(evaluation_seeds(cfg, 10_000));
    (0u64..).map(|i| derive(cfg.seed, "select-env", i, 0)).filter(|s| !skip.contains(s)).take(n).collect()
}

/// One episode of `c` in the deployed mode (`Supervisor::step`, the firmware's) with `set`,
/// told the nominal arm's `plant` bounds (unless `set` names its own) and `geometry`; `rng`
/// draws its samples. `model`, `policy`: the candidates through another model of the
/// dynamics and around another policy mean (`Supervisor::step_with`; int16) instead of
/// `c`'s own.
#[allow(clippy::too_many_arguments)]
pub(crate) fn deployed_episode<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    c: &hcmpc_core::controller::Controller<OBS, H1, H2, P1, P2>,
    model: Option<&(dyn hcmpc_core::dynamics::Model + Sync)>,
    policy: Option<&(dyn MeanPolicy + Sync)>,
    set: &Settings,
    plant: hcmpc_core::plant::PlantBounds,
    geometry: hcmpc_core::arm::ArmGeometry,
    task: &TaskConfig,
    env_seed: u64,
    episode: usize,
    rng: &mut ControlRng,
) -> anyhow::Result<Played> {
    let mut sup = deploy::supervisor(plant, set, geometry)?;
    let mut ws = boxed_zeroed::<Workspace>();
    play(task, env_seed, episode, |s, t, tip| {
        // The end-effector measurement, when the settings have one: the real fingertip.
        if set.tip.is_some() {
            sup.observe_tip(tip);
        }
        let d = match (model, policy) {
            (None, None) => sup.step_rng(c, s, t, rng, &mut *ws),
            (Some(m), None) => sup.step_model(m, c, s, t, rng, &mut *ws),
            (m, Some(p)) => {
                let m: &dyn hcmpc_core::dynamics::Model = match m {
                    Some(m) => m,
                    None => &c.dynamics,
                };
                sup.step_with(m, p, c, s, t, rng, &mut *ws)
            }
        };
        let d = d.map_err(|e| anyhow!("deployed controller: {e:?}"))?;
        Ok(decision(&d))
    })
}

/// `c` in the deployed mode with `set` on the episodes `seeds` of `cfg`'s task (δ of the
/// layer's first step), `stream` naming the samples' random stream: one row per episode.
/// `model`, `policy`: the candidates through them (int16) instead of `c`'s networks.
#[allow(clippy::too_many_arguments)]
pub fn deployed_rows<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    cfg: &Config,
    c: &hcmpc_core::controller::Controller<OBS, H1, H2, P1, P2>,
    model: Option<&(dyn hcmpc_core::dynamics::Model + Sync)>,
    policy: Option<&(dyn MeanPolicy + Sync)>,
    set: &Settings,
    seeds: &[u64],
    stream: &str,
) -> anyhow::Result<Vec<Row>> {
    let task = crate::deploy::episodes::task_config(cfg);
    let task = TaskConfig { delta: set.layer.first().copied().unwrap_or(cfg.stage3.delta), ..task };
    let geometry = controller_geometry(&task);
    let plant = cfg.plant_bounds()?;
    let played = par_map(seeds.len(), cfg.threads, |e| -> anyhow::Result<Row> {
        let mut rng = ControlRng::seed_from_u64(derive(cfg.seed, stream, e as u64, 0));
        Ok(deployed_episode(c, model, policy, set, plant, geometry, &task, seeds[e], e, &mut rng)?.row)
    });
    played.into_iter().collect()
}

/// `c`'s policy mean acting alone, unfiltered, on the episodes `seeds` of `cfg`'s task (δ of
/// `stage3.delta`): one row per episode.
pub fn mean_rows<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    cfg: &Config,
    c: &hcmpc_core::controller::Controller<OBS, H1, H2, P1, P2>,
    seeds: &[u64],
) -> anyhow::Result<Vec<Row>> {
    let task = crate::deploy::episodes::task_config(cfg);
    let played = par_map(seeds.len(), cfg.threads, |e| -> anyhow::Result<Row> {
        Ok(mean_episode(c, &task, seeds[e], e)?.row)
    });
    played.into_iter().collect()
}

/// One episode of `c`'s policy mean alone.
pub(crate) fn mean_episode<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    c: &hcmpc_core::controller::Controller<OBS, H1, H2, P1, P2>,
    task: &TaskConfig,
    env_seed: u64,
    episode: usize,
) -> anyhow::Result<Played> {
    play(task, env_seed, episode, |s, t, _| {
        let action = c.policy.mean_action(&c.geometry, s, t);
        Ok(Decision { action, mark: Mark::Plan, certified: true, degraded: false, stop: false })
    })
}

/// An episode as played, for the row and the picture.
pub(crate) struct Played {
    pub(crate) row: Row,
    /// The episode's world as it really is (the real obstacles: what the ground truth
    /// counted and a picture draws).
    pub(crate) world: World,
    pub(crate) states: Vec<SimState>,
    pub(crate) actions: Vec<[f64; 2]>,
    pub(crate) marks: Vec<Mark>,
}

/// What the controller of one step returned.
pub(crate) struct Decision {
    pub(crate) action: Action,
    pub(crate) mark: Mark,
    pub(crate) certified: bool,
    pub(crate) degraded: bool,
    /// The stop out of the plant bounds.
    pub(crate) stop: bool,
}

/// One closed-loop episode: `act` decides every step from the measured state (and the real
/// fingertip, for an end-effector measurement); its action is applied to the simulated arm
/// whatever mode chose it.
pub(crate) fn play(
    task: &TaskConfig,
    env_seed: u64,
    episode: usize,
    mut act: impl FnMut(&ArmState, &Task<'_>, [f32; 2]) -> anyhow::Result<Decision>,
) -> anyhow::Result<Played> {
    let mut env = ReachEnv::new(task.clone()).map_err(|e| anyhow!("evaluation task: {e}"))?;
    env.reset(env_seed);
    let (goal, obstacles) = core_world(&env).map_err(|e| anyhow!("scenario: {e}"))?;
    let t = Task { goal, obstacles: &obstacles };
    let mut row = Row { episode, env_seed, min_clearance: f64::INFINITY, ..Row::default() };
    let mut states = vec![*env.state()];
    let (mut actions, mut marks) = (Vec::new(), Vec::new());
    let mut micros = 0.0;
    while !env.is_done() {
        let s = core_state(&env);
        let t0 = std::time::Instant::now();
        let tip = env.fingertip();
        let d = act(&s, &t, [tip[0] as f32, tip[1] as f32])?;
        micros += t0.elapsed().as_secs_f64() * 1e6;
        let a = ActionBounds::UNIT.clip(d.action);
        let a = [a[0] as f64, a[1] as f64];
        let st = env.step(a);
        row.ret += st.reward;
        row.violations += st.safety.violation as usize;
        row.boundary += st.safety.boundary_violation as usize;
        row.min_clearance = row.min_clearance.min(st.safety.min_clearance);
        match d.mark {
            Mark::Plan => row.new_plan += 1,
            Mark::Backup => row.backup += 1,
            Mark::Brake => row.brake += 1,
        }
        row.stop += d.stop as usize;
        row.uncertified += !d.certified as usize;
        row.degraded += d.degraded as usize;
        states.push(*env.state());
        actions.push(a);
        marks.push(d.mark);
    }
    row.final_distance = env.distance();
    row.success = row.final_distance < 0.02 && row.violations == 0;
    row.us_per_step = micros / actions.len().max(1) as f64;
    Ok(Played { row, world: env.real_scenario(), states, actions, marks })
}

pub(crate) fn decision(d: &hcmpc_core::supervisor::Supervised) -> Decision {
    use hcmpc_core::supervisor::Mode;
    let certified = match d.mode {
        Mode::NewPlan(_) => true,
        Mode::Backup { certified, .. } => certified,
        Mode::Brake | Mode::Stop { .. } => false,
    };
    let stop = matches!(d.mode, Mode::Stop { .. });
    Decision { action: d.action, mark: deploy::mark(&d.mode), certified, degraded: d.degraded, stop }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Profile;

    #[test]
    fn evaluation_seeds_are_disjoint_from_training_and_distinct() {
        let cfg = Config::profile(Profile::Embedded);
        let train = training_env_seeds(&cfg);
        assert!(train.len() > 1000, "{}", train.len());
        let eval = evaluation_seeds(&cfg, 500);
        assert_eq!(eval.len(), 500);
        assert!(eval.iter().all(|s| !train.contains(s)));
        assert_eq!(eval.iter().collect::<HashSet<_>>().len(), 500);
        assert_eq!(eval, evaluation_seeds(&cfg, 500), "deterministic");
        assert_eq!(eval[..10], evaluation_seeds(&cfg, 10)[..], "a prefix of the longer list");
    }

    #[test]
    fn every_action_drives_the_arm_and_every_step_is_counted() {
        // The "controller" brakes from the first step: the arm still moves (it starts with
        // a speed), the brake steps are counted, nothing is frozen.
        let task = TaskConfig { episode_len: 12, ..TaskConfig::default() };
        let mut env = ReachEnv::new(task.clone()).unwrap();
        env.reset(3);
        let start = *env.state();
        let mut n = 0;
        let p = play(&task, 3, 0, |s, _, _| {
            n += 1;
            let mark = if n % 3 == 0 { Mark::Backup } else { Mark::Brake };
            let action = if n < 4 { [1.0, -1.0] } else { [-0.25 * s.qd[0], -0.25 * s.qd[1]] };
            Ok(Decision { action, mark, certified: false, degraded: false, stop: false })
        })
        .unwrap();
        assert_eq!(p.actions.len(), 12);
        assert_eq!(p.states.len(), 13);
        assert_eq!(p.states[0], start);
        assert_eq!(p.actions[0], [1.0, -1.0]);
        assert!(p.states[3].qd[0] > 1.0, "the arm was driven: {:?}", p.states[3]);
        assert_eq!((p.row.brake, p.row.backup, p.row.new_plan, p.row.uncertified), (8, 4, 0, 12));
        // The same physics as a plain env stepped with the same actions.
        let mut env = ReachEnv::new(task.clone()).unwrap();
        env.reset(3);
        for (a, s) in p.actions.iter().zip(&p.states[1..]) {
            env.step(*a);
            assert_eq!(env.state(), s);
        }
        assert_eq!(p.row.final_distance, env.distance());
    }

    #[test]
    fn the_controller_is_told_the_stated_obstacle_and_the_ground_truth_uses_the_real_one() {
        let mut cfg = Config::profile(Profile::Embedded);
        cfg.task.episode_len = 5;
        let stated = crate::deploy::episodes::task_config(&cfg);
        cfg.plant = PlantScale::parse("obstacle_dx=0.02,obstacle_dy=-0.01,radius=1.5", "--plant").unwrap();
        let task = crate::deploy::episodes::task_config(&cfg);
        let brake = |s: &ArmState| [-0.25 * s.qd[0], -0.25 * s.qd[1]];
        let mut told = Vec::new();
        let p = play(&task, 7, 0, |s, t, _| {
            told.push(t.obstacles.iter().map(|o| (o.centre(), o.radius())).collect::<Vec<_>>());
            Ok(Decision {
                action: brake(s),
                mark: Mark::Brake,
                certified: false,
                degraded: false,
                stop: false,
            })
        })
        .unwrap();
        let q = play(&stated, 7, 0, |s, _, _| {
            Ok(Decision {
                action: brake(s),
                mark: Mark::Brake,
                certified: false,
                degraded: false,
                stop: false,
            })
        })
        .unwrap();
        // The same episode (the scenario is drawn as stated), the same motion.
        assert_eq!(p.states, q.states);
        let o = q.world.obstacles[0];
        assert_eq!(told.len(), 5);
        assert!(told.iter().all(|w| *w == vec![([o.x as f32, o.y as f32], o.radius as f32)]), "{told:?}");
        // What the picture draws and the ground truth counted: the displaced obstacle.
        let r = p.world.obstacles[0];
        assert_eq!((r.x, r.y, r.radius), (o.x + 0.02, o.y - 0.01, o.radius));
        assert_ne!(p.row.min_clearance, q.row.min_clearance);
        // The controller's geometry is the stated arm's (1 cm capsules).
        assert_eq!(controller_geometry(&task), controller_geometry(&stated));
    }

    #[test]
    fn the_summary_prints_as_one_json_object() {
        let rows = vec![
            Row { ret: -1.0, final_distance: 0.01, success: true, min_clearance: 0.004, ..Row::default() },
            Row {
                ret: -3.0,
                final_distance: 0.05,
                violations: 2,
                boundary: 3,
                backup: 4,
                brake: 1,
                min_clearance: -0.001,
                ..Row::default()
            },
        ];
        let s = Summary::of(
            "hcmpc",
            &PlantScale { gear: 0.8, ..PlantScale::NOMINAL },
            Scenario::Fixed,
            "x",
            &rows,
        );
        assert_eq!((s.return_mean, s.return_std, s.success_rate), (-2.0, 1.0, 0.5));
        assert_eq!((s.actual_violations, s.boundary_violations, s.backup_steps, s.brake_steps), (2, 3, 4, 1));
        assert!((s.final_distance_mm_mean - 30.0).abs() < 1e-9 && (s.min_clearance_mm + 1.0).abs() < 1e-9);
        let j = s.json();
        assert!(j.starts_with("{\"controller\": \"hcmpc\", \"plant\": \"gear=0.8\""), "{j}");
        assert!(
            j.contains("\"success_rate\": 0.5") && j.contains("\"brake_steps\": 1") && j.ends_with('}'),
            "{j}"
        );
        assert!(!j.contains('\n'));
    }
}
