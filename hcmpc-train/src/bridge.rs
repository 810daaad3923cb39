//! The one bridge between the simulator (f64) and the core (f32): state conversion, the
//! task's arm and world as the core sees them, the simulator's exact one-step map as a core
//! [`Model`] (a perfect model, for tests and for measuring what the learned one misses), and
//! the plant bounds of a simulated arm ([`plant_bounds`]) and of the nominal arm the
//! controller is told of ([`nominal_plant_bounds`]).

use hcmpc_core::arm::{ArmGeometry, ArmState as CoreState, Obstacle};
use hcmpc_core::dynamics::{Action, Model};
use hcmpc_core::error::ConfigError;
use hcmpc_core::plant::PlantBounds;

use crate::sim::{Arm, ArmParams, ArmState};
use crate::task::{ReachEnv, TaskConfig};

/// The core's view of a task's arm shape (link lengths, capsule radius).
pub fn core_geometry(t: &TaskConfig) -> ArmGeometry {
    ArmGeometry::new(t.arm.l1 as f32, t.arm.l2 as f32, t.capsule_radius as f32)
        .expect("the task's arm is valid")
}

/// What the controller is told of the arm's shape: the nominal Reacher-v5 links with the
/// task's capsule radius, whatever arm the task simulates (`[plant]`, `--plant`).
pub fn controller_geometry(t: &TaskConfig) -> ArmGeometry {
    core_geometry(&TaskConfig { arm: ArmParams::reacher_v5(), ..t.clone() })
}

/// The env's current state in the core.
pub fn core_state(env: &ReachEnv) -> CoreState {
    to_core(env.state())
}

/// The goal and obstacles of the env's current scenario in f32.
pub fn core_world(env: &ReachEnv) -> Result<([f32; 2], Vec<Obstacle>), String> {
    let sc = env.scenario();
    let obstacles = sc
        .obstacles
        .iter()
        .map(|o| Obstacle::new([o.x as f32, o.y as f32], o.radius as f32).map_err(|e| format!("{e:?}")))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(([sc.goal[0] as f32, sc.goal[1] as f32], obstacles))
}

/// The simulator's state as the core sees it (rounded to f32).
pub fn to_core(s: &ArmState) -> CoreState {
    CoreState::from_array(s.to_array().map(|v| v as f32))
}

/// A core state in the simulator (exact: f32 → f64).
pub fn from_core(s: &CoreState) -> ArmState {
    let a = s.to_array().map(|v| v as f64);
    ArmState::new(a[0], a[1], a[2], a[3])
}

/// The simulator's one-step map as a core [`Model`]: ŝ_{t+1} is the simulated next state
/// from s_t under a_t, rounded to f32. The step is simulated from the reduced angles
/// (`ArmState::wrapped`) and its change added to the given ones, so a pose and its 2π twins
/// predict the same motion and a rollout continues without jumps. Used as the plant
/// too, it makes "plant = model" hold exactly (the plant then steps from the f32 state the
/// controller measured).
#[derive(Clone, Debug)]
pub struct SimModel {
    arm: Arm,
}

impl SimModel {
    /// The model of `arm`.
    pub fn new(arm: Arm) -> Self {
        Self { arm }
    }
    /// The arm it simulates.
    pub fn arm(&self) -> &Arm {
        &self.arm
    }
}

impl Model for SimModel {
    fn predict(&self, s: &CoreState, a: &Action) -> CoreState {
        // Step the reduced pose, then add the step's change to the given angles: the model
        // is 2π-invariant and its predictions continue from the given state.
        let x0 = from_core(&s.wrapped());
        let mut x = x0;
        self.arm.step(&mut x, [a[0] as f64, a[1] as f64]);
        let q = [s.q[0] as f64 + (x.q[0] - x0.q[0]), s.q[1] as f64 + (x.q[1] - x0.q[1])];
        to_core(&ArmState { q, qd: x.qd })
    }
}

/// The core's plant bounds for a simulated arm with parameters `p`, trusting them to within
/// the factor `1 ± uncertainty` (on the torque-to-inertia ratio, on damping and on the
/// Coriolis coefficient), at speeds up to `v_max`.
///
/// How: with M(q) = [[I1 + a + 2b cos q2, d + b cos q2], [d + b cos q2, I2 + d]] (armature
/// I1, I2 on the diagonal), the smallest diagonal inertia is armature + a − 2b (joint 1) or
/// armature + d (joint 2); the peak acceleration of a full action is gear·ctrl_limit over it;
/// damping over inertia likewise; the Coriolis coefficient is b over the smallest inertia;
/// the coupling is the off-diagonal d + b over the diagonal. The joint-2 limit is MuJoCo's
/// soft constraint: reference acceleration −(2/(dmax·tc))·q̇ − (1/(dmax·tc)²)·r.
pub fn plant_bounds(p: &ArmParams, uncertainty: f32, v_max: f32) -> Result<PlantBounds, ConfigError> {
    let arm = Arm::try_new(p.clone()).map_err(|_| ConfigError::PlantBounds)?;
    let (a, b, d) = arm.inertia_constants();
    let m1 = p.armature[0] + a - 2.0 * b;
    let m2 = p.armature[1] + d;
    let torque = p.joint_gears().map(|g| g * p.ctrl_limit);
    let tc = p.solref[0].max(2.0 * p.timestep);
    let dmax = p.solimp[1];
    let (limit_b, limit_k) =
        (2.0 / (dmax * tc * p.solref[1].max(1e-9)), 1.0 / (dmax * tc * p.solref[1]).powi(2));
    PlantBounds::new(
        (p.timestep * p.frame_skip as f64) as f32,
        [(torque[0] / m1) as f32, (torque[1] / m2) as f32],
        [(p.damping[0] / m1) as f32, (p.damping[1] / m2) as f32],
        (b / m1.min(m2)) as f32,
        ((d + b) / m1.min(m2)) as f32,
        uncertainty,
        v_max,
        p.q2_limit as f32,
        limit_b as f32,
        limit_k as f32,
    )
}

/// The plant bounds the controller is given: Reacher-v5's nominal arm (never the `[plant]`
/// scaling, which the controller does not know), trusted to within `uncertainty` at speeds up
/// to `v_max` (the configuration's `safety.uncertainty`, `safety.v_max`, which the error
/// names).
pub fn nominal_plant_bounds(uncertainty: f64, v_max: f64) -> anyhow::Result<PlantBounds> {
    plant_bounds(&ArmParams::reacher_v5(), uncertainty as f32, v_max as f32)
        .map_err(|e| anyhow::anyhow!("plant bounds (keys `safety.uncertainty`, `safety.v_max`): {e:?}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reacher_bounds_agree_with_the_core_constant() {
        let b = plant_bounds(&ArmParams::reacher_v5(), 0.25, 100.0).unwrap();
        let c = PlantBounds::REACHER;
        assert!((b.dt() - c.dt()).abs() < 1e-9);
        // Within 0.1 % of the rounded constant the firmware carries, each way.
        let (x, y) = (b.accel_max(10.0), c.accel_max(10.0));
        assert!((x[0] / y[0] - 1.0).abs() < 1e-3 && (x[1] / y[1] - 1.0).abs() < 1e-3, "{x:?} {y:?}");
        let (x, y) = (b.stop_length([5.0, 5.0], 0.25), c.stop_length([5.0, 5.0], 0.25));
        assert!((x[0] / y[0] - 1.0).abs() < 2e-3, "{x:?} {y:?}");
    }

    #[test]
    fn sim_model_predicts_the_simulated_step() {
        let arm = Arm::new(ArmParams::reacher_v5());
        let m = SimModel::new(arm.clone());
        let s = ArmState::new(0.3, -1.0, 2.0, -3.0);
        let mut x = from_core(&to_core(&s));
        arm.step(&mut x, [0.5, -0.2]);
        assert_eq!(m.predict(&to_core(&s), &[0.5, -0.2]), to_core(&x));
    }
}
