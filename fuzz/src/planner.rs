//! Target `planner_step`: sequences of `SafeSampler::step` (and `RandomShooting::step`) calls,
//! and deployed closed loops through `Supervisor::step`.
//!
//! # Properties (each a panic when violated)
//! * **P1 no panic**, whatever the weights (NaN, ∞, 1e38 included), states (angles up to 1e6
//!   rad, huge speeds), goals, obstacles.
//! * **P2 errors exactly as documented**: `Err(Config(Candidates | Horizon))` when k or h exceeds
//!   the workspace, else `Err(NonFiniteState)` for a non-finite measured state, else
//!   `Err(StateOutOfRange)` for a joint angle beyond `arm::MAX_ANGLE`, else `Err(NonFiniteGoal)`, else `Err(GoalOutOfRange)` for a goal coordinate of 1 km or more,
//!   else `Err(Config(Weights))` when the controller's own model or an
//!   ensemble member has a non-finite weight (`Model::is_valid`); otherwise `Ok`. ρ outside
//!   [0, 1] and, with plant bounds, a brake gain they cannot certify (`check_brake`) are
//!   refused by `SafeSampler::new`.
//! * **P3 every action is finite and inside the actuator range** (SafeSampler, RandomShooting,
//!   the deployed mode; fallbacks included).
//! * **P4 "safe" is never a lie**: for `Status::Safe(chosen)`, the chosen candidate's stored
//!   trajectory (`ws.trajectory(slot, h)`) passes a fresh `SafetyFilter` built from the
//!   controller's geometry, the task's obstacles, δ, the sweep settings and the plant bounds
//!   (when set), checked from the measured state with its angles reduced (`ArmState::wrapped`,
//!   where the planner rolls out from); the stored stop box is the fresh verdict's; the
//!   trajectory is exactly what the learned model predicts for the stored action sequence
//!   (re-rolled with the scalar `LearnedDynamics::predict`, bit for bit); the returned action
//!   is that sequence's first action; `chosen.min_clearance` is the fresh verdict's and
//!   ≥ δ + slack; and, inside the sane box, the f64 oracle confirms it (F5 along the lines,
//!   or F8 for the tube and the stop box under plant bounds).
//! * **P4e an ensemble's "safe" holds under every member**: after `Op::Ensemble`, steps go
//!   through `SafeSampler::step_ensemble` with 0-2 members (the controller's model with joint 1
//!   drifting); a chosen trajectory's action sequence, replayed through each member with the
//!   scalar `predict`, passes a fresh filter too, and `chosen.min_clearance` is the minimum of
//!   the verdicts.
//! * **P5 the fallback is the documented brake**: `NoSafeTrajectory` ⇒ action =
//!   `brake(state, gain, bounds)` after `N_r + 1` rounds of k candidates, all rejected.
//! * **P6 RandomShooting**: a chosen candidate has a finite cost and finite states, the action is
//!   its clipped first action; none ⇒ brake.
//! * **P7 the deployed mode** (`Op::Supervise`, a `Supervisor<10>` run for 10-20 periods, the
//!   plant being the controller's own model: the next measured state is
//!   `dynamics.predict(measured, action)`): `Supervisor::new` refuses exactly a brake gain the
//!   plant bounds cannot certify, a horizon above H, and no plant bounds; each step errs
//!   exactly as P2 says (a refused step changes nothing); every action is finite and in range
//!   and `telemetry.candidates ≤ budget`; with a step-wide check budget (a budget byte of
//!   192 or more) the step's checks stay within it plus two trajectories' `max_checks` (the
//!   re-check and a stop box, outside it); a `NewPlan` passes a fresh filter with the plant
//!   bounds and the layer widened by the sensing error, is the model's prediction, and the
//!   oracle confirms it (F8); and **recursive feasibility** (the theorem of
//!   `hcmpc_core::supervisor`): after a `NewPlan` or certified `Backup`, with the plant having
//!   moved by the model, the next step is a `NewPlan` or certified `Backup`, not degraded, and
//!   the state reached keeps δ. Injections (a wild or non-finite state or goal at one period)
//!   must give typed errors or valid actions, never a panic; an injected finite state is a
//!   teleport (with the index's high bit also a `Supervisor::reset`), after which the property
//!   re-arms at the next certified step planned with gain 1 (with adaptation on, a teleport
//!   the estimator takes as evidence leaves the supervisor's model off the plant's for as long
//!   as it remembers it). Not asserted:
//!   transitions whose states have |q| > 4π (the plant's own f32 `q + Δq` rounds differently
//!   from the controller's reduced prediction there), and, out of the brake phase, transitions
//!   whose plant bounds do not describe the model (anything but the toy model with its own
//!   parameters and the actuator range [-1, 1]): the theorem's brake phase needs the model to
//!   brake within the bounds (fuzz/FINDINGS.md, finding 3; `HCMPC_FUZZ_STRICT=1` asserts it
//!   for every model).
//! * **P7s a certificate is the scene's**: after an obstacle is moved onto the arm, onto its
//!   path under the brake, or onto the arm at rest (`SupInject::Scene`), no step is labelled
//!   certified (`NewPlan`, certified `Backup`) whose measured state, or the model's next
//!   state under its action, is inside a current obstacle; recursive feasibility re-arms at
//!   the next certified step.

use std::sync::atomic::{AtomicU64, Ordering};

use arbitrary::Arbitrary;
use hcmpc_core::adapt::Adapted;
use hcmpc_core::arm::{ArmGeometry, ArmState, Obstacle};
use hcmpc_core::controller::Controller;
use hcmpc_core::dynamics::Model;
use hcmpc_core::error::{ConfigError, DeployError, StepError};
use hcmpc_core::mlp::{Activation, Mlp};
use hcmpc_core::norm::Normalizer;
use hcmpc_core::planner::{
    Evaluation, LAZY_CHUNK, RandomShooting, RandomShootingConfig, ReacherCost, Rollouts, SafeSampler,
    SafeSamplerConfig, Status, brake,
};
use hcmpc_core::plant::PlantBounds;
use hcmpc_core::policy::{ActionBounds, GaussianPolicy, ObservationKind, PolicyStd, Task};
use hcmpc_core::rng::{ControlRng, Rng, SeedableRng};
use hcmpc_core::safety::{BoundaryLayer, SafetyFilter, SweepConfig};
use hcmpc_core::supervisor::{
    DeployConfig, Mode, MonitorConfig, OutOfBounds, Q2_PRESS, RECHECK_MARGIN, Response, SensingError,
    Supervisor,
};

use crate::filter::{Injection, OffsetIn, oracle_check, plant_check};
use crate::values::{NonFinite, Wild, log_unit, unit};

/// The controller under test (the integration tests' size).
pub type Ctl = Controller<13, 8, 8, 16, 16>;
/// Main workspace and a small one (K below LANES, short horizon).
pub type BigWs = Rollouts<32, 10>;
pub type SmallWs = Rollouts<5, 3>;
/// SafeSampler steps per input (bounds the time of one execution).
pub const MAX_STEPS: usize = 6;
const PI: f32 = core::f32::consts::PI;

/// Outcome counters (for `examples/planner_stats.rs`): SafeSampler Ok, Safe, NoSafeTrajectory,
/// Err, RandomShooting steps, chosen trajectories confirmed by the oracle (F5/F8), then the
/// deployed loops' steps: NewPlan, certified Backup, uncertified Backup, Brake, Err, and the
/// transitions P7 asserted, and the new plans (Safe or NewPlan) the brake tail cut short,
/// and the deployed steps P7s checked after a scene change.
pub static STATS: [AtomicU64; 14] = [const { AtomicU64::new(0) }; 14];
pub const STAT_NAMES: [&str; 14] = [
    "SafeSampler Ok",
    "Safe",
    "NoSafeTrajectory",
    "SafeSampler Err",
    "RandomShooting steps",
    "oracle-confirmed plans",
    "deployed NewPlan",
    "deployed Backup (certified)",
    "deployed Backup (uncertified)",
    "deployed Brake",
    "deployed Err",
    "P7 transitions asserted",
    "plans cut short (brake tail)",
    "P7s steps after a scene change",
];

fn count(i: usize) {
    STATS[i].fetch_add(1, Ordering::Relaxed);
}

/// Heap-allocated zeroed value (the core's one helper, feature `alloc`).
pub use hcmpc_core::zeroable::boxed;

#[derive(Arbitrary, Clone, Debug)]
pub enum ModelIn {
    /// The damped double integrator of `hcmpc-core/tests/common` as an identity-activation
    /// network: Δq = dt·q̇ + ½dt²·G·a, Δq̇ = dt·(G·a − c·q̇).
    Toy { gain: u16, dt: u16, damping: u16 },
    /// Random weights in ±scale (scale log-uniform in [1e-3, 1e2]), random normalizers.
    Random { seed: u64, scale: u16, hidden: u8, output: u8, stats: bool },
    /// Random weights times any value (NaN, ∞, 1e38 …): the planner must fail closed.
    Hostile { seed: u64, scale: Wild, hidden: u8, output: u8 },
}

#[derive(Arbitrary, Clone, Debug)]
pub enum BoundsIn {
    Unit,
    /// low in [-3, 0], width in (0, 4].
    Range([u16; 2], [u16; 2]),
    Wild([Wild; 2], [Wild; 2]),
}

#[derive(Arbitrary, Clone, Debug)]
pub enum ObstacleIn {
    /// Centre in [-0.3, 0.3]², radius in [0, 0.06].
    Free([u16; 2], u16),
    /// Beside the start configuration's fingertip (gap δ + [-5, 20] mm in direction `angle`).
    NearTip { angle: u16, gap: u16, radius: u16 },
}

#[derive(Arbitrary, Clone, Debug)]
pub enum Op {
    Step,
    /// A RandomShooting step (control weight in [0, 0.1]).
    Shoot(u16),
    /// Closed loop: the state moves by the learned model under the last action.
    Apply,
    /// Closed loop with model mismatch: plus a perturbation of up to 0.02 rad, 0.5 rad/s.
    ApplyPerturbed([u16; 4]),
    SetState([u16; 4]),
    Inject(Injection),
    SetGoal([u16; 2]),
    WildGoal(u8, Wild),
    MoveObstacle(u8, [u16; 2]),
    SetRho(u16),
    WildRho(Wild),
    /// k = 1 + n mod (capacity + 2): may exceed the workspace.
    SetK(u8),
    SetH(u8),
    ToggleLazy,
    SetDelta(u16),
    Reseed(u64),
    /// `n % 3` ensemble members: member m is f_θ with its first output bias moved by
    /// (m + 1)·d, d in [-0.05, 0.05] (a second fit that disagrees on joint 1).
    Ensemble {
        n: u8,
        drift: u16,
    },
    /// A state with large angles: `SetState`'s, plus an offset of up to 1e6 rad per joint.
    SetStateLarge([u16; 4], [Option<OffsetIn>; 2]),
    /// Plant bounds for the SafeSampler's filter (None: the thesis' filter).
    SetPlant(Option<PlantSel>),
    /// A deployed closed loop through `Supervisor::step` (P7); at most one per input.
    Supervise(SuperviseIn),
}

/// Plant bounds.
#[derive(Arbitrary, Clone, Debug)]
pub enum PlantSel {
    /// `PlantBounds::REACHER`.
    Reacher,
    /// The toy model's own (dt, gain, damping) with uncertainty in [0.05, 0.5] and v_max in
    /// [5, 150] (other models: dt = 0.02, torque 40, damping 1).
    Model { uncertainty: u16, v_max: u16 },
    /// Sane parameters as the `safety_filter` target's `PlantIn::General`.
    General([u16; 12]),
}

/// A deployed closed loop: 10 + `steps % 11` periods, the plant being the controller's own
/// model (`dynamics.predict` of the measured state and the applied action).
#[derive(Arbitrary, Clone, Debug)]
pub struct SuperviseIn {
    pub steps: u8,
    /// Candidate budget: 32 · (1 + `budget % 3`).
    pub budget: u8,
    pub plant: PlantSel,
    /// Monitor tolerances (angle in [1e-4, 0.05] rad, speed in [1e-3, 1] rad/s) and response.
    pub monitor: [u16; 2],
    pub response: u8,
    pub widen: u16,
    /// Sensing error: angles in [0, 0.01] rad, obstacles in [0, 5] mm.
    pub sensing: Option<[u16; 3]>,
    /// One disturbance: at period `at % steps`, replace what the step sees.
    pub inject: Option<(u8, SupInject)>,
}

#[derive(Arbitrary, Clone, Debug)]
pub enum SupInject {
    /// State component `i % 4` becomes a wild value (huge, denormal, NaN …); a finite one
    /// teleports the arm there.
    State(u8, Wild),
    /// State component `i % 4` becomes non-finite for this step only.
    NonFinite(u8, NonFinite),
    /// Goal coordinate `i % 2` becomes a wild value for this step only.
    Goal(u8, Wild),
    /// The scene changes for good (P7s): obstacle `i % n` is moved onto the arm as it is
    /// (`at % 4`: its fingertip, its elbow, the middle of link 2) or onto its path (4 … 7:
    /// the fingertip 1-4 periods ahead under the brake), its radius kept.
    Scene(u8, u8),
}

#[derive(Arbitrary, Clone, Debug)]
pub struct PlannerInput {
    pub model: ModelIn,
    pub policy_seed: u64,
    pub policy_scale: u16,
    pub policy_acts: u8,
    pub primary_seed: Option<u64>,
    pub geometry: [u16; 3],
    pub bounds: BoundsIn,
    pub std: [u16; 2],
    pub k: u8,
    pub h: u8,
    pub rounds: u8,
    pub delta: u16,
    pub tolerance: u16,
    pub max_checks: u16,
    pub rho: u16,
    pub brake_gain: u16,
    pub lazy: bool,
    pub small_ws: bool,
    pub obstacles: Vec<ObstacleIn>,
    pub goal: [u16; 2],
    pub start: [u16; 4],
    pub seed: u64,
    pub ops: Vec<Op>,
}

fn activation(code: u8) -> Activation {
    match code % 3 {
        0 => Activation::Identity,
        1 => Activation::Relu,
        _ => Activation::Tanh,
    }
}

fn fill(rng: &mut ControlRng, xs: &mut [f32], scale: f32) {
    for x in xs {
        *x = ((rng.next_u32() >> 8) as f32 / 16_777_216.0 * 2.0 - 1.0) * scale;
    }
}

fn random_mlp<const I: usize, const A: usize, const B: usize, const O: usize>(
    rng: &mut ControlRng,
    m: &mut Mlp<I, A, B, O>,
    scale: f32,
) {
    fill(rng, m.l1.weight.as_flattened_mut(), scale);
    fill(rng, &mut m.l1.bias, scale);
    fill(rng, m.l2.weight.as_flattened_mut(), scale);
    fill(rng, &mut m.l2.bias, scale);
    fill(rng, m.l3.weight.as_flattened_mut(), scale);
    fill(rng, &mut m.l3.bias, scale);
}

fn random_normalizer<const N: usize>(rng: &mut ControlRng) -> Normalizer<N> {
    let mut mean = [0.0; N];
    let mut std = [0.0; N];
    fill(rng, &mut mean, 1.0);
    fill(rng, &mut std, 2.0);
    std.iter_mut().for_each(|s| *s = s.abs());
    std[0] = 0.0; // a constant feature
    Normalizer::new(mean, std, 1e-6).expect("valid statistics")
}

fn state_from(u: [u16; 4]) -> ArmState {
    ArmState::from_array([
        unit(u[0], -PI, PI),
        unit(u[1], -PI, PI),
        unit(u[2], -10.0, 10.0),
        unit(u[3], -10.0, 10.0),
    ])
}

/// Builds the controller; `None` when the (wild) actuator range is refused, which must be
/// exactly when `ActionBounds::new`'s documented rule refuses it.
pub fn build_controller(input: &PlannerInput) -> Option<Box<Ctl>> {
    let mut c = boxed::<Ctl>();
    *c = Ctl::ZERO;
    match input.model {
        ModelIn::Toy { gain, dt, damping } => {
            let (g, dt, damp) = (unit(gain, 0.0, 80.0), unit(dt, 0.001, 0.05), unit(damping, 0.0, 2.0));
            let d = &mut c.dynamics;
            d.net = Mlp::ZERO;
            for i in 0..8 {
                d.net.l1.weight[i][i] = 1.0;
                d.net.l2.weight[i][i] = 1.0;
            }
            let w = &mut d.net.l3.weight;
            w[0][4] = dt;
            w[0][6] = 0.5 * dt * dt * g;
            w[1][5] = dt;
            w[1][7] = 0.5 * dt * dt * g;
            w[2][6] = dt * g;
            w[2][4] = -dt * damp;
            w[3][7] = dt * g;
            w[3][5] = -dt * damp;
            d.input = Normalizer::new([0.0; 8], [1.0; 8], 1e-8).expect("identity");
            d.delta = Normalizer::new([0.0; 4], [1.0; 4], 1e-8).expect("identity");
        }
        ModelIn::Random { seed, scale, hidden, output, stats } => {
            let mut rng = ControlRng::seed_from_u64(seed);
            random_mlp(&mut rng, &mut c.dynamics.net, log_unit(scale, 1e-3, 1e2));
            c.dynamics.net.hidden = activation(hidden);
            c.dynamics.net.output = activation(output);
            if stats {
                c.dynamics.input = random_normalizer(&mut rng);
                c.dynamics.delta = random_normalizer(&mut rng);
            } else {
                c.dynamics.input = Normalizer::new([0.0; 8], [1.0; 8], 1e-8).expect("identity");
                c.dynamics.delta = Normalizer::new([0.0; 4], [0.05; 4], 1e-8).expect("valid");
            }
        }
        ModelIn::Hostile { seed, scale, hidden, output } => {
            let mut rng = ControlRng::seed_from_u64(seed);
            random_mlp(&mut rng, &mut c.dynamics.net, 1.0);
            let s = scale.value();
            let m = &mut c.dynamics.net;
            for x in m.l1.weight.as_flattened_mut().iter_mut().chain(m.l3.bias.iter_mut()) {
                *x *= s;
            }
            m.hidden = activation(hidden);
            m.output = activation(output);
        }
    }
    let mut rng = ControlRng::seed_from_u64(input.policy_seed);
    let ps = log_unit(input.policy_scale, 1e-2, 3.0);
    random_mlp(&mut rng, &mut c.policy.mean, ps);
    c.policy.mean.hidden = activation(input.policy_acts);
    c.policy.mean.output = activation(input.policy_acts / 3);
    c.policy.obs = ObservationKind::Reacher13;
    c.policy.obs_norm = Normalizer::new([0.0; 13], [1.0; 13], 1e-8).expect("identity");
    let g = input.geometry;
    c.geometry =
        ArmGeometry::new(unit(g[0], 0.02, 0.3), unit(g[1], 0.02, 0.3), unit(g[2], 0.0, 0.03)).expect("box");
    let (low, high) = match &input.bounds {
        BoundsIn::Unit => ([-1.0; 2], [1.0; 2]),
        BoundsIn::Range(l, w) => {
            let low = [unit(l[0], -3.0, 0.0), unit(l[1], -3.0, 0.0)];
            (low, [low[0] + unit(w[0], 1e-3, 4.0), low[1] + unit(w[1], 1e-3, 4.0)])
        }
        BoundsIn::Wild(l, h) => ([l[0].value(), l[1].value()], [h[0].value(), h[1].value()]),
    };
    let bounds = ActionBounds::new(low, high);
    let documented = low.iter().zip(&high).all(|(l, h)| l.is_finite() && h.is_finite() && l < h);
    assert_eq!(bounds.is_ok(), documented, "ActionBounds::new({low:?}, {high:?}) = {bounds:?}");
    c.bounds = bounds.ok()?;
    c.policy_std = [unit(input.std[0], 0.05, 3.0), unit(input.std[1], 0.05, 3.0)];
    c.dt = 0.02;
    Some(c)
}

fn primary_policy(seed: u64) -> Box<GaussianPolicy<13, 16, 16>> {
    let mut p = boxed::<GaussianPolicy<13, 16, 16>>();
    *p = GaussianPolicy::ZERO;
    let mut rng = ControlRng::seed_from_u64(seed);
    random_mlp(&mut rng, &mut p.mean, 0.5);
    p.mean.hidden = Activation::Tanh;
    p.mean.output = Activation::Tanh;
    p.obs = ObservationKind::Reacher13;
    p.obs_norm = Normalizer::new([0.0; 13], [1.0; 13], 1e-8).expect("identity");
    p
}

/// A finite goal is refused beyond 1 km (`arm::check_goal`, its own statement here: every
/// coordinate strictly inside ±1e3 m).
/// Joint angles the planners accept: |q| ≤ `arm::MAX_ANGLE` (4096 rad) each.
fn angles_in_range(s: &ArmState) -> bool {
    s.q.iter().all(|q| q.abs() <= hcmpc_core::arm::MAX_ANGLE)
}

fn goal_in_range(g: [f32; 2]) -> bool {
    g.iter().all(|c| c.abs() < 1e3)
}

fn in_range(a: &[f32; 2], b: &ActionBounds) -> bool {
    a.iter().zip(b.low().iter().zip(b.high())).all(|(x, (l, h))| x.is_finite() && *l <= *x && *x <= h)
}

/// One input's planner, its settings and the state its operations act on.
struct StepSequence<'a> {
    c: &'a Ctl,
    primary: Option<&'a GaussianPolicy<13, 16, 16>>,
    k: usize,
    h: usize,
    rounds: u32,
    delta: f32,
    sweep: SweepConfig,
    rho: f32,
    brake_gain: f32,
    lazy: bool,
    obstacles: Vec<Obstacle>,
    goal: [f32; 2],
    state: ArmState,
    last_action: [f32; 2],
    rng: ControlRng,
    members: Vec<Box<hcmpc_core::dynamics::LearnedDynamics<8, 8>>>,
    plant: Option<PlantBounds>,
    /// The toy model's (dt, gain, damping), when it is the toy model.
    toy: Option<[f32; 3]>,
    /// The actuator range is [-1, 1] (what plant bounds assume of the brake).
    unit_bounds: bool,
    supervised: bool,
    /// The sampler's brake tail (half the inputs: the seed's lowest bit, so that the input
    /// format and the corpus stay as they were).
    brake_tail: bool,
}

pub fn run(input: &PlannerInput) {
    let Some(c) = build_controller(input) else { return };
    let primary = input.primary_seed.map(primary_policy);
    let (cap_k, cap_h) = if input.small_ws { (5, 3) } else { (32, 10) };
    let delta = unit(input.delta, 0.0, 0.02);
    let state = state_from(input.start);
    let mut obstacles = Vec::new();
    for o in input.obstacles.iter().take(3) {
        let (centre, r) = match *o {
            ObstacleIn::Free(p, r) => ([unit(p[0], -0.3, 0.3), unit(p[1], -0.3, 0.3)], unit(r, 0.0, 0.06)),
            ObstacleIn::NearTip { angle, gap, radius } => {
                let tip = c.geometry.fingertip(state.q);
                let r = unit(radius, 0.0, 0.06);
                let d = r + c.geometry.radius() + delta + unit(gap, -0.005, 0.02);
                let a = unit(angle, -PI, PI);
                ([tip[0] + d * a.cos(), tip[1] + d * a.sin()], r)
            }
        };
        obstacles.push(Obstacle::new(centre, r).expect("box"));
    }
    let mut s = StepSequence {
        c: &c,
        primary: primary.as_deref(),
        k: 1 + input.k as usize % cap_k,
        h: 1 + input.h as usize % cap_h,
        rounds: u32::from(input.rounds % 3),
        delta,
        sweep: SweepConfig {
            tolerance: log_unit(input.tolerance, 1e-5, 0.02),
            max_checks: u32::from(input.max_checks % 513),
            // The tolerance draw's lowest bit.
            second_order: input.tolerance & 1 == 1,
        },
        rho: unit(input.rho, 0.0, 1.0),
        brake_gain: unit(input.brake_gain, 0.0, 2.0),
        lazy: input.lazy,
        obstacles,
        goal: [unit(input.goal[0], -0.25, 0.25), unit(input.goal[1], -0.25, 0.25)],
        state,
        last_action: [0.0; 2],
        rng: ControlRng::seed_from_u64(input.seed),
        brake_tail: input.seed & 1 == 1,
        members: Vec::new(),
        plant: None,
        toy: match input.model {
            ModelIn::Toy { gain, dt, damping } => {
                Some([unit(dt, 0.001, 0.05), unit(gain, 0.0, 80.0), unit(damping, 0.0, 2.0)])
            }
            _ => None,
        },
        unit_bounds: matches!(input.bounds, BoundsIn::Unit),
        supervised: false,
    };
    let mut big = if input.small_ws { None } else { Some(boxed::<BigWs>()) };
    let mut small = if input.small_ws { Some(boxed::<SmallWs>()) } else { None };
    let mut steps = 0;
    let default_ops = [Op::Step];
    let ops: &[Op] = if input.ops.is_empty() { &default_ops } else { &input.ops };
    for op in ops.iter().take(4 * MAX_STEPS) {
        match op {
            Op::Step | Op::Shoot(_) => {
                if steps == MAX_STEPS {
                    break;
                }
                steps += 1;
                let shoot = if let Op::Shoot(w) = op { Some(unit(*w, 0.0, 0.1)) } else { None };
                match (&mut big, &mut small) {
                    (Some(ws), _) => s.step(&mut **ws, shoot),
                    (_, Some(ws)) => s.step(&mut **ws, shoot),
                    _ => unreachable!(),
                }
            }
            Op::Apply => s.state = s.c.dynamics.predict(&s.state, &s.last_action),
            Op::ApplyPerturbed(p) => {
                let n = s.c.dynamics.predict(&s.state, &s.last_action).to_array();
                let d = [
                    unit(p[0], -0.02, 0.02),
                    unit(p[1], -0.02, 0.02),
                    unit(p[2], -0.5, 0.5),
                    unit(p[3], -0.5, 0.5),
                ];
                s.state = ArmState::from_array(core::array::from_fn(|i| n[i] + d[i]));
            }
            Op::SetState(u) => s.state = state_from(*u),
            Op::SetStateLarge(u, off) => {
                let base = state_from(*u);
                let q = core::array::from_fn(|j| {
                    (f64::from(base.q[j]) + off[j].map_or(0.0, OffsetIn::value)) as f32
                });
                s.state = ArmState { q, qd: base.qd };
            }
            Op::SetPlant(p) => s.plant = p.as_ref().and_then(|p| s.plant_bounds(p)),
            Op::Supervise(x) => {
                if s.supervised || steps == MAX_STEPS {
                    continue;
                }
                s.supervised = true;
                steps += 1;
                s.supervise(x);
            }
            Op::Inject(inj) => {
                let mut a = s.state.to_array();
                a[inj.component as usize % 4] = inj.value.value();
                s.state = ArmState::from_array(a);
            }
            Op::SetGoal(g) => s.goal = [unit(g[0], -0.25, 0.25), unit(g[1], -0.25, 0.25)],
            Op::WildGoal(i, v) => s.goal[*i as usize % 2] = v.value(),
            Op::MoveObstacle(i, p) => {
                if !s.obstacles.is_empty() {
                    let n = s.obstacles.len();
                    let o = s.obstacles[*i as usize % n];
                    s.obstacles[*i as usize % n] =
                        Obstacle::new([unit(p[0], -0.3, 0.3), unit(p[1], -0.3, 0.3)], o.radius())
                            .expect("box");
                }
            }
            Op::SetRho(r) => s.rho = unit(*r, 0.0, 1.0),
            Op::WildRho(v) => s.rho = v.value(),
            Op::SetK(n) => s.k = 1 + *n as usize % (cap_k + 2),
            Op::SetH(n) => s.h = 1 + *n as usize % (cap_h + 2),
            Op::ToggleLazy => s.lazy = !s.lazy,
            Op::SetDelta(d) => s.delta = unit(*d, 0.0, 0.02),
            Op::Reseed(x) => s.rng = ControlRng::seed_from_u64(*x),
            Op::Ensemble { n, drift } => {
                let d = unit(*drift, -0.05, 0.05);
                s.members = (0..*n as usize % 3)
                    .map(|m| {
                        let mut x = boxed::<hcmpc_core::dynamics::LearnedDynamics<8, 8>>();
                        (*x).clone_from(&s.c.dynamics);
                        x.net.l3.bias[0] += (m + 1) as f32 * d;
                        x
                    })
                    .collect();
            }
        }
    }
}

impl StepSequence<'_> {
    fn config(&self) -> SafeSamplerConfig {
        SafeSamplerConfig {
            candidates: self.k,
            horizon: self.h,
            resample_rounds: self.rounds,
            layer: BoundaryLayer::new(self.delta).expect("δ in range"),
            sweep: self.sweep,
            std: PolicyStd::new(self.c.policy_std).expect("σ in range"),
            rho: if (0.0..=1.0).contains(&self.rho) { self.rho } else { 0.0 },
            brake_gain: self.brake_gain,
            evaluation: if self.lazy { Evaluation::Lazy } else { Evaluation::Full },
            plant: self.plant,
            brake_tail: self.brake_tail,
        }
    }

    fn step<const K: usize, const H: usize>(&mut self, ws: &mut Rollouts<K, H>, shoot: Option<f32>) {
        if let Some(w) = shoot {
            return self.shoot(ws, w);
        }
        let mut cfg = self.config();
        // ρ outside [0, 1] (a wild value) must be refused by the constructor and by set_rho.
        let rho_ok = (0.0..=1.0).contains(&self.rho);
        cfg.rho = self.rho;
        let sampler = SafeSampler::new(cfg);
        // With plant bounds, a brake gain they cannot certify is refused (after ρ).
        let brake_ok = self.plant.is_none_or(|p| p.check_brake(self.brake_gain).is_ok());
        let expected = if !rho_ok {
            Some(ConfigError::ExplorationProbability)
        } else if !brake_ok {
            Some(ConfigError::BrakeGain)
        } else {
            None
        };
        assert_eq!(
            sampler.err(),
            expected,
            "P2: SafeSampler::new(ρ = {:e}, gain {:e}, plant {:?})",
            self.rho,
            self.brake_gain,
            self.plant
        );
        if !brake_ok {
            return;
        }
        if !rho_ok {
            cfg.rho = 0.0;
        }
        let mut sampler = SafeSampler::new(cfg).expect("valid config");
        assert_eq!(sampler.set_rho(self.rho).is_ok(), rho_ok);
        let task = Task { goal: self.goal, obstacles: &self.obstacles };
        let members: Vec<&hcmpc_core::dynamics::LearnedDynamics<8, 8>> =
            self.members.iter().map(|m| &**m).collect();
        let r = sampler.step_ensemble(self.c, &members, self.primary, &self.state, &task, &mut self.rng, ws);
        sampler.set_rho(cfg.rho).expect("valid ρ");

        // P2.
        let expected_err = if self.k > K {
            Some(StepError::Config(ConfigError::Candidates))
        } else if self.h > H {
            Some(StepError::Config(ConfigError::Horizon))
        } else if !self.state.is_finite() {
            Some(StepError::NonFiniteState)
        } else if !angles_in_range(&self.state) {
            Some(StepError::StateOutOfRange)
        } else if !(self.goal[0].is_finite() && self.goal[1].is_finite()) {
            Some(StepError::NonFiniteGoal)
        } else if !goal_in_range(self.goal) {
            Some(StepError::GoalOutOfRange)
        } else if !self.c.dynamics.is_finite() || members.iter().any(|m| !m.is_finite()) {
            // The controller's own model is checked as the members are (`Model::is_valid`).
            Some(StepError::Config(ConfigError::Weights))
        } else {
            None
        };
        assert_eq!(r.as_ref().err().copied(), expected_err, "P2: step result {r:?}");
        let Ok(d) = r else {
            count(3);
            return;
        };
        count(0);
        let bounds = self.c.bounds;
        // P3.
        assert!(in_range(&d.action, &bounds), "P3: action {:?} outside {:?}", d.action, bounds);
        self.last_action = d.action;
        let (k, h) = (self.k, self.h);
        match d.status {
            Status::Safe(ch) => {
                count(1);
                let chunk = if self.lazy { LAZY_CHUNK.min(k) } else { k };
                let index = ch.index as usize;
                assert!(index < k && ch.round <= self.rounds && ch.safe_candidates >= 1, "P4: chosen {ch:?}");
                let slot = index % chunk;
                // The planner rolls out from the state with its angles reduced.
                let start = self.state.wrapped();
                let filter = self.fresh_filter(cfg.layer, cfg.sweep);
                // The whole horizon, or with the brake tail a plan cut short (P4t): then no
                // whole plan was certified in its round, and the prefix is what is certified.
                let hp = ch.plan_len as usize;
                assert!(
                    hp == h
                        || (cfg.brake_tail
                            && cfg.plant.is_some()
                            && members.is_empty()
                            && (1..h).contains(&hp)),
                    "P4t: plan length {hp} of H = {h}: {ch:?}"
                );
                if hp < h {
                    count(12);
                }
                let h = hp;
                let traj: Vec<ArmState> = ws.trajectory(slot, h).copied().collect();
                assert_eq!(traj.len(), h);
                let v = filter.check(&start, &traj);
                assert!(
                    v.safe,
                    "P4: Safe returned but a fresh filter rejects the chosen trajectory: {v:?}\nchosen {ch:?}\n\
                     state {:?}\ntrajectory {traj:?}\nobstacles {:?}\nplant {:?}",
                    self.state, self.obstacles, self.plant
                );
                assert_eq!(ws.stop[slot], v.stop, "P4: stored stop box vs a fresh verdict's");
                // P4e: safe under every member as well; the score is the minimum.
                let mut min_clearance = v.min_clearance;
                for (e, m) in members.iter().enumerate() {
                    let mut x = start;
                    let path: Vec<ArmState> = (0..h)
                        .map(|t| {
                            x = m.predict(&x, &ws.actions[t][slot]);
                            x
                        })
                        .collect();
                    let vm = filter.check(&start, &path);
                    assert!(vm.safe, "P4e: Safe returned but member {e} rejects the chosen actions: {vm:?}");
                    min_clearance = min_clearance.min(vm.min_clearance);
                }
                assert_eq!(
                    ch.min_clearance.to_bits(),
                    min_clearance.to_bits(),
                    "P4: min clearance {ch:?} vs {v:?} (and the members')"
                );
                assert!(ch.min_clearance >= self.delta + filter.slack(), "P4: {ch:?}");
                self.check_plan(&self.c.dynamics, ws, slot, h, &start, &traj, "P4");
                assert_eq!(
                    d.action,
                    bounds.clip(ws.actions[0][slot]),
                    "P4: applied action is not the chosen first action"
                );
                self.oracle(&filter, cfg.layer, &start, &traj, &format!("P4 (chosen {ch:?})"));
            }
            Status::NoSafeTrajectory => {
                count(2);
                // P5.
                assert_eq!(
                    d.action,
                    brake(&self.state, self.brake_gain, &bounds),
                    "P5: fallback is not brake"
                );
                let t = d.telemetry;
                assert_eq!(t.rounds, self.rounds + 1, "P5: {t:?}");
                assert_eq!(t.candidates as usize, k * (self.rounds as usize + 1), "P5: {t:?}");
                assert_eq!(t.rejected, t.candidates, "P5: {t:?}");
            }
        }
    }

    /// The `safety_filter` target's box for the angles (the geometry and obstacles are in
    /// it by construction); the large-angle allowance applies beyond 4π.
    fn in_sane_box(start: &ArmState, traj: &[ArmState]) -> bool {
        core::iter::once(start).chain(traj).all(|s| s.q.iter().all(|q| q.abs() <= crate::filter::ANGLE_BOX))
    }

    /// A fresh filter as the planner builds it: the controller's geometry, the task's
    /// obstacles, the layer and sweep settings, and the plant bounds when set.
    fn fresh_filter(&self, layer: BoundaryLayer, sweep: SweepConfig) -> SafetyFilter<'_> {
        let f = SafetyFilter::new(self.c.geometry, &self.obstacles, layer, sweep).expect("valid");
        match self.plant {
            Some(p) => f.with_plant(p, self.brake_gain).expect("gain checked"),
            None => f,
        }
    }

    /// The stored plan of `slot` is `model`'s prediction for the stored actions, bit for bit
    /// (block versus scalar kernels), and every action is in the range.
    #[allow(clippy::too_many_arguments)]
    fn check_plan<const K: usize, const H: usize, M: Model + ?Sized>(
        &self,
        model: &M,
        ws: &Rollouts<K, H>,
        slot: usize,
        h: usize,
        start: &ArmState,
        traj: &[ArmState],
        what: &str,
    ) {
        let bounds = self.c.bounds;
        let mut x = *start;
        for t in 0..h {
            let a = ws.actions[t][slot];
            assert!(in_range(&a, &bounds), "{what}: stored action {a:?} at t = {t} outside {bounds:?}");
            x = model.predict(&x, &a);
            assert_eq!(
                x.to_array().map(f32::to_bits),
                traj[t].to_array().map(f32::to_bits),
                "{what}: stored state at t = {t} is not the model's prediction (block vs scalar)"
            );
        }
    }

    /// In the sane box, the f64 oracle confirms a certified trajectory: F5 along the lines,
    /// or with plant bounds F8 (tube and stop box).
    fn oracle(
        &self,
        filter: &SafetyFilter<'_>,
        layer: BoundaryLayer,
        start: &ArmState,
        traj: &[ArmState],
        what: &str,
    ) {
        if !Self::in_sane_box(start, traj) {
            return;
        }
        let r = match self.plant {
            None => oracle_check(
                &self.c.geometry,
                &self.obstacles,
                &layer,
                self.sweep.tolerance,
                filter.slack(),
                start,
                traj,
            ),
            Some(p) => plant_check(
                &self.c.geometry,
                &self.obstacles,
                &layer,
                self.sweep.tolerance,
                filter.slack(),
                &p,
                self.brake_gain,
                start,
                traj,
            ),
        };
        r.unwrap_or_else(|e| {
            panic!(
                "{what}: F5/F8: {e}\nstart {start:?}\ntrajectory {traj:?}\nobstacles {:?}\nplant {:?}",
                self.obstacles, self.plant
            )
        });
        count(5);
    }

    /// P7: a deployed closed loop, the plant being the model (see the module doc).
    fn supervise(&mut self, x: &SuperviseIn) {
        let Some(plant) = self.plant_bounds(&x.plant) else { return };
        // Plant bounds that describe the model itself, also under the brake: the toy model's
        // own parameters, with the actuator range the bounds assume. The theorem's brake phase
        // relies on them (fuzz/FINDINGS.md, finding 3); strict runs check it as stated, for any
        // model.
        let consistent = crate::blob::strict()
            || (matches!(x.plant, PlantSel::Model { .. }) && self.toy.is_some() && self.unit_bounds);
        let budget = 32 * (1 + u32::from(x.budget % 3));
        let response = match x.response % 3 {
            0 => Response::KeepBackup,
            1 => Response::WidenLayer(unit(x.widen, 0.0, 0.01)),
            _ => Response::Stop,
        };
        let sensing = x.sensing.map_or(SensingError::NONE, |u| SensingError {
            q: [unit(u[0], 0.0, 0.01), unit(u[1], 0.0, 0.01)],
            obstacle: unit(u[2], 0.0, 0.005),
            tip: None,
        });
        let sampler = SafeSamplerConfig { plant: Some(plant), ..self.config() };
        let monitor = MonitorConfig {
            max_error_q: log_unit(x.monitor[0], 1e-4, 0.05),
            max_error_qd: log_unit(x.monitor[1], 1e-3, 1.0),
            response,
            // The widen draw's bit 2 also chooses the stop out of the bounds.
            out_of_bounds: if x.widen & 4 == 4 { OutOfBounds::REACHER } else { OutOfBounds::OFF },
        };
        // The widen draw's low bits (below its resolution) choose adaptation and the rescue.
        let (adapt, rescue) = (x.widen & 1 == 1, x.widen & 2 == 2);
        let rescue = if rescue { Some(sampler.std) } else { None };
        // A budget byte of 192 or more also shares a check budget of 0 to 496 among the step's
        // candidates (fewer checks only refuse more: the properties hold for any).
        let check_budget = if x.budget >= 192 { u32::from(x.budget % 32) * 16 } else { u32::MAX };
        // The plant-set shield stays off: these properties are the model's certificate's (the
        // shield's theorem is tested on simulated corner arms, tests/tests/plant_set.rs).
        let cfg =
            DeployConfig { sampler, budget, monitor, sensing, adapt, rescue, check_budget, shield: false };
        let geometry = self.c.geometry;
        // Without plant bounds the deployed mode is refused.
        let bare = DeployConfig { sampler: SafeSamplerConfig { plant: None, ..sampler }, ..cfg };
        assert_eq!(
            Supervisor::<10>::with_geometry(bare, geometry).err(),
            Some(ConfigError::Deployment(DeployError::NoPlantBounds)),
            "P7: no plant bounds"
        );
        let sup = Supervisor::<10>::with_geometry(cfg, geometry);
        let expected = if plant.check_brake(self.brake_gain).is_err() {
            Some(ConfigError::BrakeGain)
        } else if self.h > 10 {
            Some(ConfigError::Deployment(DeployError::Horizon))
        } else if rescue.is_some() && budget < 64 {
            // The rescue needs a lazy chunk of the budget beside the plan's.
            Some(ConfigError::Deployment(DeployError::Budget))
        } else {
            None
        };
        assert_eq!(sup.as_ref().err().copied(), expected, "P7: Supervisor::new({cfg:?})");
        let Ok(mut sup) = sup else { return };
        // The layer the supervisor checks with: δ widened by what the sensing error can hide.
        let extra = geometry.sweep_bound(sensing.q) + sensing.obstacle;
        let delta_w = if extra == 0.0 { self.delta } else { self.delta + extra };
        let mut ws = boxed::<BigWs>();
        let n = 10 + usize::from(x.steps % 11);
        let (k, h) = (self.k, self.h);
        let bounds = self.c.bounds;
        let mut s = self.state;
        // The last Ok step was certified and the plant has moved by the model since.
        let mut armed = false;
        // The scene changed during the loop (P7s).
        let mut changed = false;
        for t in 0..n {
            let (mut seen, mut goal) = (s, self.goal);
            if let Some((at, inj)) = &x.inject
                && t == usize::from(*at) % n
            {
                match *inj {
                    SupInject::State(i, w) => {
                        let mut a = seen.to_array();
                        a[i as usize % 4] = w.value();
                        seen = ArmState::from_array(a);
                        if seen.is_finite() {
                            // The arm was moved by hand: no transition of the model. With the
                            // index's high bit the operator also resets the supervisor (a new
                            // episode: the gain back to 1, so the property can re-arm).
                            s = seen;
                            armed = false;
                            if i & 0x80 != 0 {
                                sup.reset();
                            }
                        }
                    }
                    SupInject::NonFinite(i, v) => {
                        let mut a = seen.to_array();
                        a[i as usize % 4] = v.value();
                        seen = ArmState::from_array(a);
                    }
                    SupInject::Goal(i, w) => goal[i as usize % 2] = w.value(),
                    SupInject::Scene(i, at) if !self.obstacles.is_empty() && seen.is_finite() => {
                        let n = self.obstacles.len();
                        let (e, tip) = geometry.forward_kinematics(seen.q);
                        let centre = match at % 8 {
                            0 => tip,
                            1 => e,
                            2 => [0.5 * (e[0] + tip[0]), 0.5 * (e[1] + tip[1])],
                            3 => [0.5 * e[0], 0.5 * e[1]],
                            ahead => {
                                let mut p = seen;
                                for _ in 0..ahead - 3 {
                                    p = self.c.dynamics.predict(&p, &brake(&p, self.brake_gain, &bounds));
                                }
                                geometry.fingertip(p.q)
                            }
                        };
                        let r = self.obstacles[i as usize % n].radius();
                        if let Ok(o) = Obstacle::new(centre, r) {
                            self.obstacles[i as usize % n] = o;
                            changed = true;
                            armed = false;
                        }
                    }
                    SupInject::Scene(..) => {}
                }
            }
            let task = Task { goal, obstacles: &self.obstacles };
            let r = sup.step_rng(self.c, &seen, &task, &mut self.rng, &mut *ws);
            // P2 for the deployed step.
            let expected_err = if k > 32 {
                Some(StepError::Config(ConfigError::Candidates))
            } else if !seen.is_finite() {
                Some(StepError::NonFiniteState)
            } else if !angles_in_range(&seen) {
                Some(StepError::StateOutOfRange)
            } else if !(goal[0].is_finite() && goal[1].is_finite()) {
                Some(StepError::NonFiniteGoal)
            } else if !goal_in_range(goal) {
                Some(StepError::GoalOutOfRange)
            } else if !self.c.dynamics.is_finite() {
                Some(StepError::Config(ConfigError::Weights))
            } else {
                None
            };
            assert_eq!(r.as_ref().err().copied(), expected_err, "P7: deployed step {t}: {r:?}");
            let d = match r {
                Ok(d) => d,
                Err(StepError::Config(_)) => {
                    count(10);
                    return;
                }
                // A refused step changes nothing: the plant stays, the supervisor too, so the
                // next step continues the same transition.
                Err(_) => {
                    count(10);
                    continue;
                }
            };
            count(match d.mode {
                Mode::NewPlan(_) => 6,
                Mode::Backup { certified: true, .. } => 7,
                Mode::Backup { certified: false, .. } => 8,
                Mode::Brake | Mode::Stop { .. } => 9,
            });
            assert!(
                in_range(&d.action, &bounds),
                "P7/P3: deployed action {:?} outside {bounds:?}: {d:?}",
                d.action
            );
            assert!(
                d.telemetry.candidates <= budget,
                "P7: {} candidates > budget {budget}: {d:?}",
                d.telemetry.candidates
            );
            // The step-wide check budget: the candidates' checks within it, then at most the
            // held plan's re-check and a stop box outside it.
            let outside = self.sweep.max_checks.saturating_mul(2);
            assert!(
                d.telemetry.sweep_checks <= check_budget.saturating_add(outside),
                "P7: {} checks > check budget {check_budget} + {outside}: {d:?}",
                d.telemetry.sweep_checks
            );
            let certified = matches!(d.mode, Mode::NewPlan(_) | Mode::Backup { certified: true, .. });
            if changed {
                // P7s: what is labelled certified is clear of the obstacles as they are now.
                count(13);
                // The next state is the one the step certified: the (adapted) model's, except
                // in the brake phase, whose certificate is the plant bounds' stop box (the
                // model's own brake counts only where the bounds describe it).
                let now = geometry.clearance(seen.q, &self.obstacles);
                let braking = matches!(d.mode, Mode::Backup { braking: true, .. });
                let model = Adapted::new(&self.c.dynamics, sup.gain(), plant.dt());
                let then = if consistent || !braking {
                    geometry.clearance(model.predict(&seen.wrapped(), &d.action).q, &self.obstacles)
                } else {
                    0.0
                };
                assert!(
                    !certified || (now >= 0.0 && then >= 0.0),
                    "P7s: step {t} after the scene changed is {:?} with clearance {now:e} -> {then:e}\n\
                     state {seen:?}\nobstacles {:?}",
                    d.mode,
                    self.obstacles
                );
            }
            if armed {
                count(11);
                assert!(
                    certified && !d.degraded,
                    "P7: step {t} after a certified step under plant = model is {:?} (degraded {}, errors {:e} rad, \
                     {:e} rad/s)\nstate {seen:?}\nobstacles {:?}\nplant {plant:?}\nconsistent {consistent}",
                    d.mode,
                    d.degraded,
                    d.error_q,
                    d.error_qd,
                    self.obstacles
                );
            }
            if let Mode::NewPlan(ch) = d.mode
                && !d.degraded
            {
                // The new plan: certified by a fresh filter with the plant bounds and the
                // supervisor's layer, (H + 1)·RECHECK_MARGIN deeper (so that its re-checks
                // pass under rounding), the model's prediction, confirmed by the oracle (F8).
                let slot = ch.index as usize % LAZY_CHUNK.min(k);
                let start = seen.wrapped();
                // The whole horizon, or a plan the brake tail cut short; the margin is the
                // horizon's either way (the supervisor's).
                let hp = ch.plan_len as usize;
                assert!((1..=h).contains(&hp), "P7: plan length {hp} of H = {h}: {ch:?}");
                if hp < h {
                    count(12);
                }
                let traj: Vec<ArmState> = ws.trajectory(slot, hp).copied().collect();
                let deeper = BoundaryLayer::new(delta_w + RECHECK_MARGIN * (h as f32 + 1.0)).expect("finite");
                let f = SafetyFilter::new(geometry, &self.obstacles, deeper, self.sweep)
                    .and_then(|f| f.with_plant(plant, self.brake_gain))
                    .expect("valid");
                let v = f.check(&start, &traj);
                assert!(
                    v.safe,
                    "P7: NewPlan {ch:?} but a fresh filter rejects it: {v:?}\nstart {start:?}\n{traj:?}"
                );
                assert!(ch.min_clearance >= deeper.delta() + f.slack(), "P7: {ch:?}");
                assert_eq!(ws.stop[slot], v.stop, "P7: stored stop box vs a fresh verdict's");
                // The plan is the prediction of the model the step planned on (with adaptation,
                // corrected by the gain it estimated).
                let model = Adapted::new(&self.c.dynamics, sup.gain(), plant.dt());
                self.check_plan(&model, &*ws, slot, hp, &start, &traj, "P7");
                assert_eq!(
                    d.action,
                    bounds.clip(ws.actions[0][slot]),
                    "P7: the action is not the plan's first"
                );
                if Self::in_sane_box(&start, &traj) {
                    plant_check(&geometry, &self.obstacles, &deeper, self.sweep.tolerance, f.slack(), &plant, self.brake_gain, &start, &traj)
                        .unwrap_or_else(|e| panic!("P7/F8: {e}\nchosen {ch:?}\nstart {start:?}\n{traj:?}\nobstacles {:?}\nplant {plant:?}", self.obstacles));
                    count(5);
                }
            }
            // The plant: the model, from the measured state, under the applied action.
            let next = self.c.dynamics.predict(&seen, &d.action);
            let braking = matches!(d.mode, Mode::Backup { braking: true, .. });
            // Beyond 4π the plant's own f32 q + Δq rounds differently from the controller's
            // reduced prediction: plant = model holds only up to that rounding.
            let small =
                core::iter::once(&seen).chain([&next]).all(|x| x.q.iter().all(|q| q.abs() <= 4.0 * PI));
            // The brake phase relies on the plant bounds describing the model's braking.
            // With adaptation, the step planned on the model corrected by the estimated gain:
            // the plant is that model only while the gain is 1 (a teleport within what the
            // estimator takes as evidence moves it, and it forgets only gradually).
            let unadapted = sup.gain() == [1.0; 2];
            // The theorem's model moves within the plant bounds: a state it reaches beyond
            // them (a speed above v_max, joint 2 past its limit by more than Q2_PRESS) is the
            // brake, degraded, by design.
            let within = next.qd.iter().all(|v| v.abs() <= plant.v_max())
                && next.q[1].abs() < plant.q2_limit() + Q2_PRESS;
            armed = certified && small && unadapted && within && next.is_finite() && (consistent || !braking);
            if armed {
                let c = geometry.clearance(next.q, &self.obstacles);
                assert!(
                    c >= delta_w,
                    "P7: a certified step led to clearance {c:e} < δ {delta_w:e}: {d:?}\n{next:?}"
                );
            }
            s = next;
            if !s.is_finite() {
                return;
            }
        }
    }

    fn plant_bounds(&self, p: &PlantSel) -> Option<PlantBounds> {
        match *p {
            PlantSel::Reacher => Some(PlantBounds::REACHER),
            PlantSel::Model { uncertainty, v_max } => {
                let [dt, g, c] = self.toy.unwrap_or([0.02, 40.0, 1.0]);
                PlantBounds::new(
                    dt,
                    [g; 2],
                    [c; 2],
                    0.0,
                    0.0,
                    unit(uncertainty, 0.05, 0.5),
                    unit(v_max, 5.0, 150.0),
                    f32::INFINITY,
                    0.0,
                    0.0,
                )
                .ok()
            }
            PlantSel::General(u) => crate::filter::make_plant(&crate::filter::general_plant(u)).ok(),
        }
    }

    fn shoot<const K: usize, const H: usize>(&mut self, ws: &mut Rollouts<K, H>, control_weight: f32) {
        let rs = RandomShooting::new(RandomShootingConfig {
            candidates: self.k,
            horizon: self.h,
            brake_gain: self.brake_gain,
        })
        .expect("valid");
        let cost = ReacherCost::new(self.c.geometry, self.goal, control_weight);
        let goal_ok = self.goal[0].is_finite() && self.goal[1].is_finite() && goal_in_range(self.goal);
        assert_eq!(cost.is_ok(), goal_ok, "ReacherCost::new({:?}) = {cost:?}", self.goal);
        let Ok(cost) = cost else { return };
        count(4);
        let r = rs.step(&self.c.dynamics, &self.c.bounds, &cost, &self.state, &mut self.rng, ws);
        let expected_err = if self.k > K {
            Some(StepError::Config(ConfigError::Candidates))
        } else if self.h > H {
            Some(StepError::Config(ConfigError::Horizon))
        } else if !self.state.is_finite() {
            Some(StepError::NonFiniteState)
        } else {
            None
        };
        assert_eq!(r.as_ref().err().copied(), expected_err, "P2: shooting result {r:?}");
        let Ok(d) = r else { return };
        let bounds = self.c.bounds;
        assert!(in_range(&d.action, &bounds), "P3: shooting action {:?} outside {:?}", d.action, bounds);
        self.last_action = d.action;
        match d.best {
            Some(j) => {
                let j = j as usize;
                assert!(j < self.k && d.cost.is_finite(), "P6: {d:?}");
                assert!(
                    ws.trajectory(j, self.h).all(ArmState::is_finite),
                    "P6: chosen trajectory not finite"
                );
                assert_eq!(d.action, bounds.clip(ws.actions[0][j]), "P6: action");
            }
            None => assert_eq!(d.action, brake(&self.state, self.brake_gain, &bounds), "P6: fallback"),
        }
    }
}
