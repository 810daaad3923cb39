//! The Gym-like environment: `reset(seed)`, `step(action)`, and `fail()` for learning from
//! failure.

use super::geometry::{ArmGeometry, Obstacle};
use super::observation::{Observation, observe};
use super::reward::RewardTerms;
use super::scenario::Scenario;
use super::{TaskConfig, sweep};
use crate::rng::seeded;
use crate::sim::{Arm, ArmState};

/// The constraint's ground truth for one step, from the continuous check.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Safety {
    /// Minimum clearance over the whole step (within `sweep_tol`), m.
    pub min_clearance: f64,
    /// Actual violation: a link capsule (fingertip included) penetrated an obstacle.
    pub violation: bool,
    /// Boundary violation: the arm entered the δ layer (actual violations included).
    pub boundary_violation: bool,
}

impl Safety {
    /// The flags of a step with this minimum clearance and layer width δ.
    pub fn new(min_clearance: f64, delta: f64) -> Self {
        Self { min_clearance, violation: min_clearance < 0.0, boundary_violation: min_clearance < delta }
    }

    /// Boundary violation for another layer width δ.
    pub fn boundary_violation_for(&self, delta: f64) -> bool {
        self.min_clearance < delta
    }
}

/// What one transition returns.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step {
    /// The observation after the step.
    pub obs: Observation,
    /// The task's reward of the step.
    pub reward: f64,
    /// Its terms.
    pub terms: RewardTerms,
    /// The swept clearance of the step against δ and 0.
    pub safety: Safety,
    /// The episode is over (time limit or failure); call `reset` before stepping again.
    pub done: bool,
    /// The episode ended through [`ReachEnv::fail`].
    pub failed: bool,
}

/// The constrained reaching environment.
#[derive(Clone, Debug)]
pub struct ReachEnv {
    cfg: TaskConfig,
    arm: Arm,
    geo: ArmGeometry,
    /// The real arm's shape for the ground truth ([`TaskConfig::truth_geometry`]).
    truth_geo: ArmGeometry,
    scenario: Scenario,
    /// The scenario's obstacles where they really are ([`super::RealWorld`]).
    real_obstacles: Vec<Obstacle>,
    state: ArmState,
    t: usize,
    done: bool,
    substeps: Vec<ArmState>,
}

impl ReachEnv {
    /// An environment for `cfg`, reset with seed 0.
    pub fn new(cfg: TaskConfig) -> Result<Self, crate::sim::ParamError> {
        let arm = Arm::try_new(cfg.arm.clone())?;
        for (name, v) in [
            ("capsule_radius", cfg.capsule_radius),
            ("sweep_tol", cfg.sweep_tol),
            ("real.radius_factor", cfg.real.radius_factor),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(crate::sim::ParamError::NotPositive { name, value: v });
            }
        }
        for (name, v) in [
            ("real.obstacle_offset[0]", cfg.real.obstacle_offset[0]),
            ("real.obstacle_offset[1]", cfg.real.obstacle_offset[1]),
        ] {
            if !v.is_finite() {
                return Err(crate::sim::ParamError::NotFinite { name, value: v });
            }
        }
        if !cfg.delta.is_finite() || cfg.delta < 0.0 || cfg.episode_len == 0 {
            return Err(crate::sim::ParamError::Task);
        }
        let geo = cfg.geometry();
        let truth_geo = cfg.truth_geometry();
        let scenario = Scenario { goal: [0.0; 2], obstacles: vec![], start: ArmState::default() };
        let mut env = Self {
            cfg,
            arm,
            geo,
            truth_geo,
            scenario,
            real_obstacles: Vec::new(),
            state: ArmState::default(),
            t: 0,
            done: false,
            substeps: Vec::with_capacity(8),
        };
        env.reset(0);
        Ok(env)
    }

    /// Starts an episode in the scenario drawn from `seed` (same seed, same episode).
    pub fn reset(&mut self, seed: u64) -> Observation {
        let mut rng = seeded(seed);
        let sc =
            self.cfg.scenario.sample(&self.cfg.scenario_params, &self.geo, self.cfg.arm.q2_limit, &mut rng);
        self.reset_to(sc)
    }

    /// Starts an episode in a given scenario (as stated: its obstacles are where the
    /// controller is told they are; the real ones are displaced by the task's
    /// [`RealWorld`](super::RealWorld)).
    pub fn reset_to(&mut self, scenario: Scenario) -> Observation {
        self.real_obstacles = self.cfg.real.obstacles(&scenario.obstacles);
        self.state = scenario.start;
        self.scenario = scenario;
        self.t = 0;
        self.done = false;
        self.observation()
    }

    /// Applies `action` for one env step (0.02 s).
    ///
    /// # Panics
    /// If the episode is over.
    pub fn step(&mut self, action: [f64; 2]) -> Step {
        assert!(!self.done, "step after the episode ended; call reset");
        let before = self.state;
        self.arm.step_recording(&mut self.state, action, &mut self.substeps);
        self.substeps.insert(0, before);
        let c = sweep::min_clearance(
            &self.truth_geo,
            &self.real_obstacles,
            &self.substeps,
            self.cfg.arm.timestep,
            self.cfg.sweep_tol,
        );
        self.t += 1;
        self.done = self.t >= self.cfg.episode_len;
        let terms = self.cfg.reward.step_terms(self.distance(), action);
        Step {
            obs: self.observation(),
            reward: terms.total(&self.cfg.reward),
            terms,
            safety: Safety::new(c, self.cfg.delta),
            done: self.done,
            failed: false,
        }
    }

    /// Learning from failure: no safe trajectory exists from here, so the episode ends now
    /// with the failure cost `n_remaining * d_dist` (`n_remaining` = steps left). The arm does
    /// not move here: the thesis' reset leaves it at that; a physical fallback then moves it
    /// on with [`keep_moving`](Self::keep_moving).
    ///
    /// # Panics
    /// If the episode is over.
    pub fn fail(&mut self) -> Step {
        assert!(!self.done, "fail after the episode ended; call reset");
        let terms = self.cfg.reward.failure_terms(self.distance(), self.remaining());
        self.done = true;
        let c = self.truth_geo.clearance(self.state.q, &self.real_obstacles);
        Step {
            obs: self.observation(),
            reward: terms.total(&self.cfg.reward),
            terms,
            safety: Safety::new(c, self.cfg.delta),
            done: true,
            failed: true,
        }
    }

    /// The arm keeps moving after the episode ended (a failure, or the time limit): one env
    /// step under `action`, with its ground truth, as [`step`](Self::step) reports it. The
    /// reward is that of an ordinary step (no learner uses it).
    pub fn keep_moving(&mut self, action: [f64; 2]) -> Step {
        let was_done = self.done;
        self.done = false;
        let mut st = self.step(action);
        self.done = was_done || st.done;
        st.done = self.done;
        st
    }

    /// The observation of the current state (of the stated obstacles).
    pub fn observation(&self) -> Observation {
        observe(&self.geo, &self.state, self.scenario.goal, &self.scenario.obstacles)
    }

    /// The real fingertip now (the real arm's link lengths), m: what an end-effector
    /// measurement sees.
    pub fn fingertip(&self) -> [f64; 2] {
        self.truth_geo.tip(self.state.q)
    }

    /// Fingertip-goal distance now, m.
    pub fn distance(&self) -> f64 {
        super::geometry::distance(self.geo.tip(self.state.q), self.scenario.goal)
    }

    /// Steps left in the episode.
    pub fn remaining(&self) -> usize {
        self.cfg.episode_len.saturating_sub(self.t)
    }

    /// Steps taken in this episode.
    pub fn t(&self) -> usize {
        self.t
    }

    /// Whether the episode is over.
    pub fn is_done(&self) -> bool {
        self.done
    }

    /// The current state.
    pub fn state(&self) -> &ArmState {
        &self.state
    }

    /// The episode's world as stated: what the controller is told and observes.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The episode's obstacles where they really are: what the ground truth counts
    /// violations against.
    pub fn real_obstacles(&self) -> &[Obstacle] {
        &self.real_obstacles
    }

    /// The episode's world as it really is (the real obstacles; goal and start as stated):
    /// what a picture draws.
    pub fn real_scenario(&self) -> Scenario {
        Scenario { obstacles: self.real_obstacles.clone(), ..self.scenario.clone() }
    }

    /// The task.
    pub fn config(&self) -> &TaskConfig {
        &self.cfg
    }

    /// The simulated arm.
    pub fn arm(&self) -> &Arm {
        &self.arm
    }

    /// The simulated arm's links with the stated capsule radius ([`TaskConfig::geometry`]):
    /// the scenarios' and the fingertip's.
    pub fn geometry(&self) -> &ArmGeometry {
        &self.geo
    }

    /// The real arm's shape for the ground truth's clearance ([`TaskConfig::truth_geometry`]).
    pub fn truth_geometry(&self) -> &ArmGeometry {
        &self.truth_geo
    }
}
