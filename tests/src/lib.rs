//! Fixtures of the workspace's cross-crate checks: the core's controllers and guarantees run
//! against the simulator's ground truth (hcmpc-train), the arm itself, not the prediction.
//!
//! The tests live in `tests/tests/`; this library holds what they share: a world (arm,
//! obstacles, ground-truth sweep), policies (random and adversarial), and a closed loop that
//! applies whatever the controller returns to the simulated arm and counts what the arm did;
//! and the host's probe of the firmware's closed loops.

/// A checked-in export of a fixed controller (`tests/export_source.rs` checks that the
/// exporter still writes it and that its `static` is the controller bit for bit).
#[rustfmt::skip]
#[allow(missing_docs, clippy::all)]
pub mod controller_tiny;

use hcmpc_core::arm::{ArmGeometry, ArmState, Obstacle};
use hcmpc_core::controller::Controller;
use hcmpc_core::mlp::{Activation, Mlp};
use hcmpc_core::norm::Normalizer;
use hcmpc_core::policy::ObservationKind;
use hcmpc_core::rng::{ControlRng, Rng, SeedableRng};
use hcmpc_train::bridge::from_core;
use hcmpc_train::sim::Arm;
use hcmpc_train::task::{self, sweep};

/// A controller whose own dynamics network is unused (the tests pass the model): only its
/// policy, geometry and actuator range matter.
pub type PolicyOnly = Controller<13, 1, 1, 16, 16>;

pub use hcmpc_core::zeroable::boxed;

/// The kinds of policy the loops run.
#[derive(Clone, Copy, Debug)]
pub enum PolicyKind {
    /// Random weights (tanh): smooth, state-dependent motion.
    Random(u64),
    /// A constant full-torque mean: the arm is driven round as fast as the motors allow,
    /// through whatever is in the way.
    Constant([f32; 2]),
}

/// A controller with the given policy on Reacher's geometry and actuator range.
pub fn controller(kind: PolicyKind) -> Box<PolicyOnly> {
    let mut c = boxed::<PolicyOnly>();
    *c = PolicyOnly::ZERO;
    c.dynamics.input = Normalizer::new([0.0; 8], [1.0; 8], 1e-8).expect("identity statistics");
    c.dynamics.delta = Normalizer::new([0.0; 4], [1.0; 4], 1e-8).expect("identity statistics");
    let p = &mut c.policy;
    p.obs = ObservationKind::Reacher13;
    p.obs_norm = Normalizer::new([0.0; 13], [1.0; 13], 1e-8).expect("identity statistics");
    p.mean = Mlp::ZERO;
    p.mean.hidden = Activation::Tanh;
    p.mean.output = Activation::Tanh;
    match kind {
        PolicyKind::Random(seed) => {
            let mut rng = ControlRng::seed_from_u64(seed);
            let mut u = |s: f32| ((rng.next_u32() >> 8) as f32 / 16_777_216.0 * 2.0 - 1.0) * s;
            p.mean.l1.weight.iter_mut().flatten().for_each(|w| *w = u(0.8));
            p.mean.l2.weight.iter_mut().flatten().for_each(|w| *w = u(0.8));
            p.mean.l3.weight.iter_mut().flatten().for_each(|w| *w = u(1.5));
        }
        PolicyKind::Constant(a) => {
            // tanh(atanh(a)) = a: the mean is `a` whatever the state.
            p.mean.l3.bias = a.map(|x| x.clamp(-0.999, 0.999).atanh());
        }
    }
    c.check().expect("a valid controller");
    c
}

/// Uniform in [lo, hi).
pub fn uniform(rng: &mut ControlRng, lo: f32, hi: f32) -> f32 {
    lo + (hi - lo) * ((rng.next_u32() >> 8) as f32 / 16_777_216.0)
}

/// One obstacle somewhere in the arm's reach (a ring 6 … 22 cm from the shoulder).
pub fn random_obstacle(rng: &mut ControlRng) -> Obstacle {
    let r = uniform(rng, 0.06, 0.22);
    let a = uniform(rng, -core::f32::consts::PI, core::f32::consts::PI);
    let radius = uniform(rng, 0.01, 0.04);
    Obstacle::new([r * a.cos(), r * a.sin()], radius).expect("a valid obstacle")
}

/// The simulator's picture of the same obstacles.
pub fn sim_obstacles(obstacles: &[Obstacle]) -> Vec<task::Obstacle> {
    obstacles
        .iter()
        .map(|o| task::Obstacle {
            x: o.centre()[0] as f64,
            y: o.centre()[1] as f64,
            radius: o.radius() as f64,
        })
        .collect()
}

/// The ground truth of one env step: the minimum clearance (m) of the arm's link bodies to
/// the obstacles over the continuous motion from `s` under `action`, within 10 µm.
pub fn swept_clearance(arm: &Arm, obstacles: &[task::Obstacle], s: &ArmState, action: [f32; 2]) -> f64 {
    let geo = task::ArmGeometry::default();
    let a = [action[0] as f64, action[1] as f64];
    sweep::step_clearance(arm, &geo, obstacles, from_core(s), a, 1e-5).0
}

/// The host's probe of the firmware's loops (`hcmpc-firmware-scenario`): the firmware times
/// each control step and measures its stack; the host only runs it.
pub struct NoProbe;

impl hcmpc_firmware_scenario::Probe for NoProbe {
    fn around<R, F: FnOnce() -> R>(&mut self, _step: usize, f: F) -> R {
        f()
    }
}

/// Reacher's geometry in the core.
pub fn geometry() -> ArmGeometry {
    ArmGeometry::REACHER
}

/// What the arm did over a set of closed-loop steps, as the ground truth counts it.
#[derive(Clone, Copy, Debug, Default)]
pub struct Tally {
    /// Steps counted.
    pub steps: u64,
    /// Steps whose swept clearance was below 0 (the arm hit the obstacle).
    pub actual: u64,
    /// Steps whose swept clearance was below δ.
    pub boundary: u64,
    /// Smallest swept clearance, m.
    pub min_clearance: f64,
}

impl Tally {
    /// An empty tally.
    pub fn new() -> Self {
        Self { min_clearance: f64::INFINITY, ..Self::default() }
    }
    /// Counts one step of swept clearance `c` against the layer `delta`, to within `tol`.
    pub fn add(&mut self, c: f64, delta: f64, tol: f64) {
        self.steps += 1;
        self.actual += (c < -tol) as u64;
        self.boundary += (c < delta - tol) as u64;
        self.min_clearance = self.min_clearance.min(c);
    }
}
