//! Target `safety_filter`: `SafetyFilter::check` against the f64 brute-force oracle.
//!
//! # Properties (each a panic when violated)
//! * **F1 no panic** for any input, including non-finite and huge values.
//! * **F2 constructors** (`ArmGeometry::new`, `Obstacle::new`, `BoundaryLayer::new` and
//!   `per_step`, `SafetyFilter::new`, `PlantBounds::new`, `SafetyFilter::with_plant`) accept
//!   exactly what their docs say (so nothing non-finite gets in).
//! * **F3 non-finite never accepted**: a trajectory with a NaN/∞ component anywhere in the
//!   start or the predicted states is rejected; a non-finite start gives a NaN min clearance.
//! * **F4 self-consistency of an accepted verdict**: non-empty, `min_clearance` is the minimum of
//!   the filter's own clearance over the predicted states, and each state's clearance is
//!   ≥ its δ_i + `slack()`; `sweep_checks ≤ max_checks`; the verdict's stop box has zero
//!   half-widths (at the last state) without plant bounds; with them every speed is within
//!   `v_max` and the stop box is `safety::stop_box` of the last state, finite.
//! * **F5 soundness (differential)**: if accepted, then for every configuration q the oracle
//!   evaluates on the joint-space straight line between consecutive states,
//!   `c_oracle(q) ≥ req(q) − slack() − ORACLE_EPS`, where `req` runs linearly from δ_{i−1} to
//!   δ_i along motion i > 1 (δ itself for a constant layer) and is, throughout the first
//!   motion, δ_1 for an arm outside the layer (c(s_t) ≥ δ_1 + slack) and
//!   max(0, c(s_t) − tol) for one inside (`oracle::first_requirement`, which also covers the
//!   filter's rounding of c(s_t) at the boundary of the two cases); and every predicted state
//!   has `c_oracle ≥ δ_i − slack() − ORACLE_EPS` (the first one too, inside or not).
//! * **F6 monotone in δ**: accepted with δ + e (e ≥ 0, added to every step's δ) ⇒ accepted
//!   with δ (with and without plant bounds), where the first motion's requirement with δ + e
//!   is not below that with δ (the first-motion rule is not monotone in δ: a start just
//!   inside the thicker layer is held only to c(s_t) − tol).
//! * **F7 monotone in the budget**: accepted with `max_checks = m` ⇒ accepted with any m' ≥ m
//!   (with and without plant bounds).
//! * **F8 plant bounds (differential)**: if accepted with plant bounds, then along each motion
//!   every configuration of the tube around the reference parabola
//!   `q(u) = qa + u·Δq + u(u−1)·κ`, κ = dt·(v_b − v_a)/2, perturbed per joint by up to
//!   `tube_j·4u(1−u)` (`PlantBounds::tube`, the near-limit one when the curve plus the tube
//!   reaches joint 2's limit), keeps `c_oracle ≥ req(u) − slack() − ORACLE_EPS` (req as in
//!   F5, linear in u), and every configuration of the stop box (`safety::stop_box` of the
//!   last predicted state) keeps δ_n (same tolerance). Sampled densely (corners and edge midpoints
//!   included) and refined inside the region: a reported violation is real.
//! * **F9 completeness**: the module doc's "the filter accepts every trajectory whose swept
//!   clearance is ≥ δ + tol", with the slack and the depth limit it implies. For a trajectory
//!   (≤ 6 states, |q| ≤ 4π, in the box, with obstacles) the oracle *proves* a lower bound L
//!   of the clearance along every motion (Lipschitz bisection in f64, `line_lower_bound`);
//!   with the constant layer δ* = L − tol − slack − ε (ε: the filter's f32 rounding) ≥ 0, a
//!   start clearly outside δ* and motions short enough for the deepest bisection
//!   (B ≤ 0.9·tol·2^(MAX_DEPTH+1)), the filter with δ* and an unlimited budget accepts it.
//!
//! # The sane box
//! Link lengths in [0.02, 0.5] m, capsule radius ≤ 0.05 m, obstacle centres within 2 m of the
//! base and radii ≤ 0.5 m, δ ≤ 0.1 m, every joint angle within ±[`ANGLE_BOX`] (the core
//! documents angles of any size; the oracle reduces them exactly). Inputs are generated
//! inside it (angles within ±2π, plus an optional offset up to 1e6 rad per joint) unless the
//! fuzzer picks a `WildParam` or an `Injection`. F5 and F8 are checked inside the box
//! (`HCMPC_FUZZ_WIDE=1`: everywhere); F9 only with |q| ≤ 4π.
//!
//! # Large-angle bisection midpoints (fuzz/FINDINGS.md, finding 2; tolerated unless strict)
//! For |q| beyond 4π the filter's bisection midpoints (and stop-box cells), computed in f32 at
//! the magnitude of q, snapped to the f32 grid of q (0.0625 rad at 1e6), so the configurations
//! it checked were not those its Lipschitz certificate assumes, and it accepted motions
//! through obstacles (reproducer
//! `regressions/safety_filter/finding-2-large-angle-bisection-midpoints`). hcmpc-core now
//! bisects around the reduced pose; the tolerance stays: unless
//! `HCMPC_FUZZ_STRICT=1`, F5/F8 violations up to that snapping's effect
//! ([`angle_rounding`]) on inputs with |q| > 4π are tolerated (counted in [`TOLERATED`]).

use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};

use arbitrary::Arbitrary;
use hcmpc_core::arm::{ArmGeometry, ArmState, Obstacle};
use hcmpc_core::plant::PlantBounds;
use hcmpc_core::safety::{BoundaryLayer, MAX_DEPTH, SafetyFilter, StopBox, SweepConfig, Verdict, stop_box};

use crate::oracle::{self, Arm, Circle, Curve, ORACLE_EPS};
use crate::values::{NonFinite, Wild, log_unit, unit};

/// Obstacles per input (more are ignored).
pub const MAX_OBSTACLES: usize = 4;
/// Predicted states per input (more are ignored).
pub const MAX_STATES: usize = 16;
/// Joint angles of the sane box, rad.
pub const ANGLE_BOX: f32 = 1.05e6;
const TAU: f32 = core::f32::consts::TAU;
const SMALL_ANGLES: f32 = 2.0 * TAU;

/// Violations tolerated as large-angle midpoint snapping (F5, F8), and F9 checks made (for
/// the stats example).
pub static TOLERATED: AtomicU64 = AtomicU64::new(0);
pub static COMPLETENESS_CHECKS: AtomicU64 = AtomicU64::new(0);
pub static PLANT_ACCEPTED: AtomicU64 = AtomicU64::new(0);
/// Why F9 did not apply to an input in the box: no obstacles / not finite / empty / more than
/// 6 states, δ* < 0 (or > 0.1 m), the start not clearly outside δ*, a motion too long for
/// the deepest bisection, the oracle met a point below its target, its proof ran out of
/// budget.
pub static F9_SKIP: [AtomicU64; 6] = [const { AtomicU64::new(0) }; 6];

#[derive(Arbitrary, Clone, Debug)]
pub struct FilterInput {
    pub l1: u16,
    pub l2: u16,
    pub radius: u16,
    pub delta: u16,
    pub delta_extra: u16,
    pub tolerance: u16,
    pub max_checks: u16,
    pub more_checks: u16,
    pub start: [u16; 2],
    /// Start speeds in [-60, 60] rad/s (none: at rest).
    pub start_v: Option<[u16; 2]>,
    /// A large offset per joint, added to the start and to every absolute state.
    pub offset: [Option<OffsetIn>; 2],
    /// Certify under plant bounds as well (F8).
    pub plant: Option<PlantIn>,
    pub obstacles: Vec<ObstacleIn>,
    pub steps: Vec<StepIn>,
    pub nonfinite: Vec<Injection>,
    pub wild: Vec<WildParam>,
    /// Resize obstacles so that the oracle's minimum clearance over the whole motion is δ + g.
    pub tighten: Vec<Tighten>,
    /// A per-step layer: δ_i = δ + s_i, s_i in [-δ, 0.02] (empty: the constant δ).
    pub schedule: Vec<u16>,
}

/// An angle offset of magnitude in [1, 1e6] rad (log-uniform), optionally a whole number of
/// turns (the same pose as without it).
#[derive(Arbitrary, Clone, Copy, Debug)]
pub struct OffsetIn {
    pub magnitude: u16,
    pub negative: bool,
    pub whole_turns: bool,
}

impl OffsetIn {
    pub fn value(self) -> f64 {
        let m = f64::from(log_unit(self.magnitude, 1.0, 1e6));
        let m =
            if self.whole_turns { (m / core::f64::consts::TAU).round() * core::f64::consts::TAU } else { m };
        if self.negative { -m } else { m }
    }
}

/// Plant bounds for the filter (`SafetyFilter::with_plant`) and the brake gain.
#[derive(Arbitrary, Clone, Debug)]
pub enum PlantIn {
    /// `PlantBounds::REACHER`, gain in [0, 1].
    Reacher { gain: u16 },
    /// A damped double integrator: dt = 0.02, torque/inertia in [1, 400], damping in [0, 5],
    /// no Coriolis or coupling, uncertainty in [0, 0.5], v_max in [1, 150], a joint-2 limit
    /// in [0.3, 3.2] (or none), gain in [0, 2].
    Toy { torque: u16, damping: u16, uncertainty: u16, v_max: u16, limit: Option<u16>, gain: u16 },
    /// Every parameter in a sane range (see `decode`).
    General { params: [u16; 12], gain: u16 },
}

/// Sets the radius of obstacle `obstacle` so that, by the oracle, the minimum clearance to it
/// over the start, every predicted state and every motion in between is δ + g, with
/// g = 1e-4 · s³, s in [-1, 1] (dense near 0): the sharpest test of F5, since the filter's
/// certificate and its rounding are exercised right at the requirement.
#[derive(Arbitrary, Clone, Debug)]
pub struct Tighten {
    pub obstacle: u8,
    pub gap: u16,
}

#[derive(Arbitrary, Clone, Debug)]
pub enum ObstacleIn {
    /// Centre in [-1, 1]², radius in [0, 0.3].
    Free { centre: [u16; 2], radius: u16 },
    /// Next to the arm at the configuration of state `state` (0 = start): beside the point at
    /// fraction `along` of link 1 or 2, on one side, surface gap δ + [-4, 6] mm; radius ≤ 0.1.
    Touch { state: u8, link2: bool, along: u16, left: bool, gap: u16, radius: u16 },
}

#[derive(Arbitrary, Clone, Debug)]
pub enum StepIn {
    /// Δq in [-0.05, 0.05]² rad, q̇ = Δq / 0.02.
    Small([u16; 2]),
    /// Δq in [-1.5, 1.5]² rad (tunnelling, bisection), q̇ = Δq / 0.02.
    Large([u16; 2]),
    /// q in [-2π, 2π]² (plus the offset), zero velocity.
    Absolute([u16; 2]),
    /// The previous state again.
    Repeat,
    /// Δq in [-0.3, 0.3]², q̇ in [-60, 60]² independently (curved reference motions).
    Curved([u16; 4]),
}

/// Replace component `component % 4` of state `state` (0 = start) with a non-finite value.
#[derive(Arbitrary, Clone, Debug)]
pub struct Injection {
    pub state: u8,
    pub component: u8,
    pub value: NonFinite,
}

/// A parameter outside the sane box (may or may not be accepted by the constructors).
#[derive(Arbitrary, Clone, Debug)]
pub enum WildParam {
    L1(Wild),
    L2(Wild),
    Radius(Wild),
    Delta(Wild),
    DeltaExtra(Wild),
    Tolerance(Wild),
    ObstacleX(u8, Wild),
    ObstacleY(u8, Wild),
    ObstacleRadius(u8, Wild),
    /// Component `1 % 4` of a state.
    State(u8, u8, Wild),
    /// Plant parameter `i % 13` (12: the brake gain).
    Plant(u8, Wild),
}

fn wide_mode() -> bool {
    static WIDE: OnceLock<bool> = OnceLock::new();
    *WIDE.get_or_init(|| std::env::var_os("HCMPC_FUZZ_WIDE").is_some_and(|v| v == "1"))
}

fn geometry_ok(l1: f32, l2: f32, r: f32) -> bool {
    let sane = |v: f32| v.is_finite() && (0.0..100.0).contains(&v);
    sane(l1) && sane(l2) && sane(r) && l1 > 0.0 && l2 > 0.0
}

fn obstacle_ok(c: [f32; 2], r: f32) -> bool {
    c.iter().all(|v| v.is_finite() && v.abs() < 1e3) && r.is_finite() && (0.0..1e3).contains(&r)
}

/// `PlantBounds::new`'s rule: "every value finite; dt, torque_accel, v_max > 0; the others
/// ≥ 0; uncertainty in [0, 1); q2_limit = ∞ means no joint limit", plus the caps the code
/// applies and its doc does not state (every value but the uncertainty and an infinite
/// q2_limit below 1e6, dt < 10, coupling < 1: fuzz/FINDINGS.md, observation 3).
fn plant_ok(p: &[f32; 12]) -> bool {
    let pos = |v: f32| v.is_finite() && v > 0.0 && v < 1e6;
    let nonneg = |v: f32| v.is_finite() && (0.0..1e6).contains(&v);
    let [dt, t0, t1, d0, d1, cor, coup, unc, vmax, lim, ld, ls] = *p;
    pos(dt)
        && dt < 10.0
        && pos(t0)
        && pos(t1)
        && nonneg(d0)
        && nonneg(d1)
        && nonneg(cor)
        && nonneg(coup)
        && coup < 1.0
        && unc.is_finite()
        && (0.0..1.0).contains(&unc)
        && pos(vmax)
        && (lim == f32::INFINITY || pos(lim))
        && nonneg(ld)
        && nonneg(ls)
}

/// `PlantIn::General`'s parameters: every one in a sane range (q2_limit = ∞ at u16::MAX).
pub fn general_plant(u: [u16; 12]) -> [f32; 12] {
    [
        unit(u[0], 0.005, 0.05),
        unit(u[1], 1.0, 400.0),
        unit(u[2], 1.0, 400.0),
        unit(u[3], 0.0, 5.0),
        unit(u[4], 0.0, 5.0),
        unit(u[5], 0.0, 1e-3),
        unit(u[6], 0.0, 1e-2),
        unit(u[7], 0.0, 0.5),
        unit(u[8], 1.0, 150.0),
        if u[9] == u16::MAX { f32::INFINITY } else { unit(u[9], 0.3, 3.2) },
        unit(u[10], 0.0, 200.0),
        unit(u[11], 0.0, 5000.0),
    ]
}

pub fn make_plant(p: &[f32; 12]) -> Result<PlantBounds, hcmpc_core::error::ConfigError> {
    let [dt, t0, t1, d0, d1, cor, coup, unc, vmax, lim, ld, ls] = *p;
    PlantBounds::new(dt, [t0, t1], [d0, d1], cor, coup, unc, vmax, lim, ld, ls)
}

/// Reacher's parameters in `make_plant`'s order.
pub const REACHER_PARAMS: [f32; 12] =
    [0.02, 200.0, 200.0, 1.0, 1.0, 2.25e-4, 4.1e-4, 0.25, 100.0, 3.0, 105.3, 2770.0];

/// The decoded instance.
#[derive(Clone, Debug)]
pub struct Instance {
    pub geometry: [f32; 3],
    pub obstacles: Vec<([f32; 2], f32)>,
    pub delta: f32,
    pub delta_extra: f32,
    pub tolerance: f32,
    pub max_checks: u32,
    pub more_checks: u32,
    /// `SweepConfig::second_order` (the tolerance draw's lowest bit).
    pub second_order: bool,
    pub start: ArmState,
    pub states: Vec<ArmState>,
    /// δ_1 … δ_n of a per-step layer; empty: the constant `delta`.
    pub schedule: Vec<f32>,
    /// Plant parameters (`make_plant`'s order) and the brake gain.
    pub plant: Option<([f32; 12], f32)>,
}

impl FilterInput {
    pub fn decode(&self) -> Instance {
        let mut geometry = [unit(self.l1, 0.02, 0.5), unit(self.l2, 0.02, 0.5), unit(self.radius, 0.0, 0.05)];
        let mut delta = unit(self.delta, 0.0, 0.05);
        let mut delta_extra = unit(self.delta_extra, 0.0, 0.05);
        let mut tolerance = log_unit(self.tolerance, 1e-6, 0.1);
        let mut plant = self.plant.as_ref().map(|p| match *p {
            PlantIn::Reacher { gain } => (REACHER_PARAMS, unit(gain, 0.0, 1.0)),
            PlantIn::Toy { torque, damping, uncertainty, v_max, limit, gain } => {
                let t = unit(torque, 1.0, 400.0);
                let d = unit(damping, 0.0, 5.0);
                let lim = limit.map_or(f32::INFINITY, |l| unit(l, 0.3, 3.2));
                let params = [
                    0.02,
                    t,
                    t,
                    d,
                    d,
                    0.0,
                    0.0,
                    unit(uncertainty, 0.0, 0.5),
                    unit(v_max, 1.0, 150.0),
                    lim,
                    105.3,
                    2770.0,
                ];
                (params, unit(gain, 0.0, 2.0))
            }
            PlantIn::General { params: u, gain } => (general_plant(u), unit(gain, 0.0, 2.0)),
        });
        for w in &self.wild {
            match *w {
                WildParam::L1(v) => geometry[0] = v.value(),
                WildParam::L2(v) => geometry[1] = v.value(),
                WildParam::Radius(v) => geometry[2] = v.value(),
                WildParam::Delta(v) => delta = v.value(),
                WildParam::DeltaExtra(v) => delta_extra = v.value(),
                WildParam::Tolerance(v) => tolerance = v.value(),
                WildParam::Plant(i, v) => {
                    if let Some((p, g)) = plant.as_mut() {
                        match i as usize % 13 {
                            12 => *g = v.value(),
                            k => p[k] = v.value(),
                        }
                    }
                }
                _ => {}
            }
        }
        let off = self.offset.map(|o| o.map_or(0.0, OffsetIn::value));
        let angle = |u: u16, j: usize| (f64::from(unit(u, -TAU, TAU)) + off[j]) as f32;
        // States: a walk from the start.
        let mut q = [angle(self.start[0], 0), angle(self.start[1], 1)];
        let qd = self.start_v.map_or([0.0; 2], |v| [unit(v[0], -60.0, 60.0), unit(v[1], -60.0, 60.0)]);
        let start = ArmState { q, qd };
        let mut states = Vec::new();
        let mut prev = start;
        for s in self.steps.iter().take(MAX_STATES) {
            let next = match *s {
                StepIn::Small(d) | StepIn::Large(d) => {
                    let r = if matches!(s, StepIn::Small(_)) { 0.05 } else { 1.5 };
                    let dq = [unit(d[0], -r, r), unit(d[1], -r, r)];
                    q = [q[0] + dq[0], q[1] + dq[1]];
                    ArmState { q, qd: [dq[0] / 0.02, dq[1] / 0.02] }
                }
                StepIn::Absolute(a) => {
                    q = [angle(a[0], 0), angle(a[1], 1)];
                    ArmState { q, qd: [0.0; 2] }
                }
                StepIn::Repeat => prev,
                StepIn::Curved(d) => {
                    q = [q[0] + unit(d[0], -0.3, 0.3), q[1] + unit(d[1], -0.3, 0.3)];
                    ArmState { q, qd: [unit(d[2], -60.0, 60.0), unit(d[3], -60.0, 60.0)] }
                }
            };
            states.push(next);
            prev = next;
        }
        let mut inst = Instance {
            geometry,
            obstacles: Vec::new(),
            delta,
            delta_extra,
            tolerance,
            max_checks: u32::from(self.max_checks % 1025),
            more_checks: u32::from(self.more_checks % 1025),
            second_order: self.tolerance & 1 == 1,
            start,
            states,
            schedule: self
                .schedule
                .iter()
                .take(MAX_STATES)
                .map(|u| (delta + unit(*u, -delta.clamp(0.0, 1.0), 0.02)).max(0.0))
                .collect(),
            plant,
        };
        // Obstacles (Touch ones from the clean states, before injections).
        let arm =
            Arm { l1: f64::from(geometry[0]), l2: f64::from(geometry[1]), radius: f64::from(geometry[2]) };
        for o in self.obstacles.iter().take(MAX_OBSTACLES) {
            let ob = match *o {
                ObstacleIn::Free { centre, radius } => {
                    ([unit(centre[0], -1.0, 1.0), unit(centre[1], -1.0, 1.0)], unit(radius, 0.0, 0.3))
                }
                ObstacleIn::Touch { state, link2, along, left, gap, radius } => {
                    let n = inst.states.len() + 1;
                    let s = if (state as usize).is_multiple_of(n) {
                        inst.start
                    } else {
                        inst.states[state as usize % n - 1]
                    };
                    let (elbow, tip) = arm.kinematics([f64::from(s.q[0]), f64::from(s.q[1])]);
                    let (a, b) = if link2 { (elbow, tip) } else { ([0.0, 0.0], elbow) };
                    let t = f64::from(along) / 65535.0;
                    let p = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
                    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
                    let len = (dx * dx + dy * dy).sqrt().max(1e-12);
                    let nrm = if left { [-dy / len, dx / len] } else { [dy / len, -dx / len] };
                    let r = f64::from(unit(radius, 0.0, 0.1));
                    let g = f64::from(delta.clamp(0.0, 1.0)) + f64::from(unit(gap, -0.004, 0.006));
                    let d = r + arm.radius + g;
                    ([(p[0] + nrm[0] * d) as f32, (p[1] + nrm[1] * d) as f32], r as f32)
                }
            };
            inst.obstacles.push(ob);
        }
        for t in self.tighten.iter().take(2) {
            let n = inst.obstacles.len();
            if n == 0 {
                break;
            }
            let k = t.obstacle as usize % n;
            let (c, r) = inst.obstacles[k];
            let circle = [Circle { centre: [f64::from(c[0]), f64::from(c[1])], radius: f64::from(r) }];
            let mut m = arm.clearance([f64::from(inst.start.q[0]), f64::from(inst.start.q[1])], &circle);
            let mut qa = inst.start.q;
            for st in &inst.states {
                m = m.min(oracle::sweep_min(&arm, &circle, qa, st.q, f64::NAN).clearance);
                qa = st.q;
            }
            let s = f64::from(t.gap) / 32767.5 - 1.0;
            let target = f64::from(delta) + 1e-4 * s * s * s;
            let r2 = f64::from(r) + m - target;
            if r2.is_finite() && r2 >= 0.0 {
                inst.obstacles[k].1 = r2 as f32;
            }
        }
        for w in &self.wild {
            let n = inst.obstacles.len();
            match *w {
                WildParam::ObstacleX(i, v) if n > 0 => inst.obstacles[i as usize % n].0[0] = v.value(),
                WildParam::ObstacleY(i, v) if n > 0 => inst.obstacles[i as usize % n].0[1] = v.value(),
                WildParam::ObstacleRadius(i, v) if n > 0 => inst.obstacles[i as usize % n].1 = v.value(),
                WildParam::State(i, c, v) => inst.set_component(i, c, v.value()),
                _ => {}
            }
        }
        for inj in &self.nonfinite {
            inst.set_component(inj.state, inj.component, inj.value.value());
        }
        inst
    }
}

impl Instance {
    /// The boundary layer of the instance: per-step when it has a schedule.
    pub fn layer(&self) -> Result<BoundaryLayer, hcmpc_core::error::ConfigError> {
        if self.schedule.is_empty() {
            BoundaryLayer::new(self.delta)
        } else {
            BoundaryLayer::per_step(&self.schedule)
        }
    }

    /// The same layer with `extra` added to every δ.
    fn larger_layer(&self, extra: f32) -> Result<BoundaryLayer, hcmpc_core::error::ConfigError> {
        if self.schedule.is_empty() {
            BoundaryLayer::new(self.delta + extra)
        } else {
            BoundaryLayer::per_step(&self.schedule.iter().map(|d| d + extra).collect::<Vec<_>>())
        }
    }

    fn set_component(&mut self, state: u8, component: u8, v: f32) {
        let n = self.states.len() + 1;
        let s = if (state as usize).is_multiple_of(n) {
            &mut self.start
        } else {
            &mut self.states[state as usize % n - 1]
        };
        let mut a = s.to_array();
        a[component as usize % 4] = v;
        *s = ArmState::from_array(a);
    }

    fn max_angle(&self) -> f32 {
        core::iter::once(&self.start).chain(&self.states).flat_map(|s| s.q).fold(0.0, |m, q| m.max(q.abs()))
    }

    /// Inside the box where FP_SLACK's premise holds (see the module doc).
    pub fn in_sane_box(&self) -> bool {
        let [l1, l2, r] = self.geometry;
        let geometry = (0.02..=0.5).contains(&l1) && (0.02..=0.5).contains(&l2) && (0.0..=0.05).contains(&r);
        let obstacles =
            self.obstacles.iter().all(|(c, r)| c[0].hypot(c[1]) <= 2.0 && (0.0..=0.5).contains(r));
        let angles = core::iter::once(&self.start)
            .chain(&self.states)
            .all(|s| s.q.iter().all(|q| q.abs() <= ANGLE_BOX));
        geometry && obstacles && angles && (0.0..=0.1).contains(&self.delta)
    }
}

/// Runs every property on one input.
pub fn run(input: &FilterInput) {
    let inst = input.decode();
    check_instance(&inst);
}

/// F3 and F4 on one verdict (with or without plant bounds).
fn check_verdict(what: &str, filter: &SafetyFilter<'_>, inst: &Instance, v: &Verdict) {
    let layer = filter.layer();
    let all_finite = inst.start.is_finite() && inst.states.iter().all(ArmState::is_finite);
    if !inst.start.is_finite() {
        assert!(!v.safe && v.min_clearance.is_nan(), "F3 ({what}): non-finite start: {v:?}");
    }
    assert!(
        v.sweep_checks <= inst.max_checks,
        "F4 ({what}): {} checks > budget {}",
        v.sweep_checks,
        inst.max_checks
    );
    if !v.safe {
        return;
    }
    assert!(all_finite, "F3 ({what}): a trajectory with a non-finite state was accepted: {v:?}\n{inst:#?}");
    assert!(!inst.states.is_empty(), "F4 ({what}): an empty trajectory was accepted");
    let own_min = inst.states.iter().map(|s| filter.clearance(s.q)).fold(f32::INFINITY, f32::min);
    assert_eq!(
        v.min_clearance.to_bits(),
        own_min.to_bits(),
        "F4 ({what}): min_clearance {v:?} vs {own_min:e}"
    );
    for (i, s) in inst.states.iter().enumerate() {
        let c = filter.clearance(s.q);
        assert!(
            c >= layer.at(i) + filter.slack(),
            "F4 ({what}): accepted with state {i}'s clearance {c:e} < δ_i + slack = {:e}",
            layer.at(i) + filter.slack()
        );
    }
    let last = inst.states.last().expect("non-empty");
    match (filter.plant(), inst.plant) {
        (None, _) => assert_eq!(
            v.stop,
            StopBox { centre: last.q, half: [0.0; 2] },
            "F4 ({what}): a stop box without plant bounds: {v:?}"
        ),
        (Some(p), Some((_, gain))) => {
            let vmax = p.v_max();
            for s in core::iter::once(&inst.start).chain(&inst.states) {
                assert!(
                    s.qd.iter().all(|v| v.abs() <= vmax),
                    "F4 ({what}): accepted with a speed beyond v_max = {vmax}: {s:?}"
                );
            }
            let b = stop_box(p, gain, last);
            assert_eq!(
                (v.stop.centre.map(f32::to_bits), v.stop.half.map(f32::to_bits)),
                (b.centre.map(f32::to_bits), b.half.map(f32::to_bits)),
                "F4 ({what}): the verdict's stop box {:?} is not `stop_box` of the last state {b:?}\n{inst:#?}",
                v.stop
            );
            assert!(
                b.half.iter().all(|h| h.is_finite() && *h >= 0.0) && b.centre.iter().all(|c| c.is_finite()),
                "F4 ({what}): stop box {b:?}"
            );
        }
        (Some(_), None) => unreachable!(),
    }
}

/// The first motion's requirement as the filter states it, in its own f32 arithmetic:
/// δ_1 for an arm outside the layer (c(s_t) ≥ δ_1 + slack), else max(0, c(s_t) − tol).
/// Not monotone in δ: a start just inside a thicker layer is held to c(s_t) − tol, which may
/// be below a thinner layer's δ_1 (fuzz/FINDINGS.md, observation 4), so F6 compares
/// layers only where the thicker one's first requirement is the larger.
fn first_requirement_f32(f: &SafetyFilter<'_>, inst: &Instance) -> f32 {
    let c0 = f.clearance(inst.start.q);
    let d0 = f.layer().at(0);
    if c0 >= d0 + f.slack() {
        d0
    } else {
        let r = c0 - inst.tolerance;
        if r > 0.0 { r } else { 0.0 }
    }
}

pub fn check_instance(inst: &Instance) {
    let [l1, l2, r] = inst.geometry;
    // F2: constructors.
    let geometry = ArmGeometry::new(l1, l2, r);
    assert_eq!(
        geometry.is_ok(),
        geometry_ok(l1, l2, r),
        "ArmGeometry::new({l1:e}, {l2:e}, {r:e}) = {geometry:?}"
    );
    let Ok(geometry) = geometry else { return };
    let mut obstacles = Vec::new();
    for &(c, r) in &inst.obstacles {
        let o = Obstacle::new(c, r);
        assert_eq!(o.is_ok(), obstacle_ok(c, r), "Obstacle::new({c:?}, {r:e}) = {o:?}");
        if let Ok(o) = o {
            obstacles.push(o);
        }
    }
    let layer = inst.layer();
    let layer_ok = if inst.schedule.is_empty() {
        inst.delta.is_finite() && inst.delta >= 0.0
    } else {
        inst.schedule.len() <= hcmpc_core::safety::MAX_LAYER_STEPS
            && inst.schedule.iter().all(|d| d.is_finite() && *d >= 0.0)
    };
    assert_eq!(layer.is_ok(), layer_ok, "layer δ {:e}, schedule {:?}: {layer:?}", inst.delta, inst.schedule);
    let Ok(layer) = layer else { return };
    let sweep = SweepConfig {
        tolerance: inst.tolerance,
        max_checks: inst.max_checks,
        second_order: inst.second_order,
    };
    let filter = SafetyFilter::new(geometry, &obstacles, layer, sweep);
    assert_eq!(
        filter.is_ok(),
        inst.tolerance.is_finite() && inst.tolerance > 0.0,
        "SafetyFilter::new(tolerance {:e}) = {:?}",
        inst.tolerance,
        filter.as_ref().err()
    );
    let Ok(filter) = filter else { return };
    // F2: plant bounds and the brake gain.
    let plant = match inst.plant {
        None => None,
        Some((params, gain)) => {
            let b = make_plant(&params);
            assert_eq!(b.is_ok(), plant_ok(&params), "F2: PlantBounds::new({params:?}) = {b:?}");
            match b {
                Ok(b) => {
                    let f = filter.with_plant(b, gain);
                    assert_eq!(
                        f.is_ok(),
                        b.check_brake(gain).is_ok(),
                        "F2: with_plant(gain {gain:e}) = {:?} but check_brake says {:?}",
                        f.as_ref().err(),
                        b.check_brake(gain)
                    );
                    if let Err(e) = f {
                        assert_eq!(e, hcmpc_core::error::ConfigError::BrakeGain);
                    }
                    f.ok().map(|f| (f, b, gain))
                }
                Err(e) => {
                    assert_eq!(e, hcmpc_core::error::ConfigError::PlantBounds);
                    None
                }
            }
        }
    };

    let v = filter.check(&inst.start, &inst.states);
    check_verdict("line", &filter, inst, &v);
    let checked = wide_mode() || inst.in_sane_box();

    // F6: monotone in δ.
    let larger = inst
        .larger_layer(inst.delta_extra)
        .ok()
        .filter(|larger| inst.delta_extra >= 0.0 && (0..MAX_STATES).all(|i| larger.at(i) >= layer.at(i)));
    let more = SweepConfig { max_checks: inst.max_checks + inst.more_checks, ..sweep };
    let monotone = |v: &Verdict, plant: Option<(PlantBounds, f32)>| {
        fn with_plant<'a>(f: SafetyFilter<'a>, plant: Option<(PlantBounds, f32)>) -> SafetyFilter<'a> {
            match plant {
                Some((b, g)) => f.with_plant(b, g).expect("gain accepted once"),
                None => f,
            }
        }
        let with = |f| with_plant(f, plant);
        if let Some(larger) = larger
            && let Ok(f2) = SafetyFilter::new(geometry, &obstacles, larger, sweep)
            && first_requirement_f32(&f2, inst) >= first_requirement_f32(&filter, inst)
        {
            let v2 = with(f2).check(&inst.start, &inst.states);
            assert!(
                v.safe || !v2.safe,
                "F6: rejected with δ = {:?} but accepted with δ = {:?} (plant {plant:?}): {v:?} / {v2:?}",
                layer.schedule(),
                larger.schedule()
            );
        }
        // F7: monotone in the budget.
        if v.safe
            && let Ok(f3) = SafetyFilter::new(geometry, &obstacles, layer, more)
        {
            let v3 = with(f3).check(&inst.start, &inst.states);
            assert!(
                v3.safe,
                "F7: accepted with budget {} but rejected with {} (plant {plant:?}): {v3:?}",
                inst.max_checks, more.max_checks
            );
        }
    };
    monotone(&v, None);

    // F5: differential soundness.
    if v.safe && checked {
        oracle_check(
            &geometry,
            &obstacles,
            &layer,
            inst.tolerance,
            filter.slack(),
            &inst.start,
            &inst.states,
        )
        .unwrap_or_else(|e| panic!("F5: {e}\nverdict {v:?}\n{inst:#?}"));
    }
    // F9: completeness.
    if inst.in_sane_box() && inst.max_angle() <= 2.0 * SMALL_ANGLES {
        completeness(&geometry, &obstacles, inst, &filter);
    }

    // F8: plant bounds.
    if let Some((pf, bounds, gain)) = plant {
        let vp = pf.check(&inst.start, &inst.states);
        check_verdict("plant", &pf, inst, &vp);
        monotone(&vp, Some((bounds, gain)));
        if vp.safe {
            PLANT_ACCEPTED.fetch_add(1, Ordering::Relaxed);
        }
        if vp.safe && checked {
            plant_check(
                &geometry,
                &obstacles,
                &layer,
                inst.tolerance,
                pf.slack(),
                &bounds,
                gain,
                &inst.start,
                &inst.states,
            )
            .unwrap_or_else(|e| panic!("F8: {e}\nverdict {vp:?}\n{inst:#?}"));
        }
    }
}

/// A violation beyond `slack + ORACLE_EPS` is an error, unless it is the large-angle midpoint
/// snapping's (|q| > 4π and within `allowance`) and the run is not strict (then it is
/// counted in [`TOLERATED`]).
pub fn judge(m: &Margin, slack: f32, allowance: f64) -> Result<(), String> {
    let tol = f64::from(slack) + ORACLE_EPS;
    if m.margin >= -tol {
        return Ok(());
    }
    if !crate::blob::strict() && m.margin >= -(tol + allowance) {
        TOLERATED.fetch_add(1, Ordering::Relaxed);
        return Ok(());
    }
    Err(format!(
        "accepted, but on {} ({:?} -> {:?}) at u = {:.9} (q = {:?}) the oracle clearance is \
         {:.9e} < required {:.9e} − tolerance {:.1e} (short by {:.3e} m; c(s_t) = {:.9e}; large-angle \
         allowance {:.1e})",
        m.what, m.from, m.to, m.u, m.q, m.clearance, m.required, tol, -m.margin, m.c0, allowance
    ))
}

/// The effect of the large-angle midpoint snapping (midpoints and box cells snapped to the
/// f32 grid of the angles)
/// over `states`: `k · ((l1 + l2)·ulp(max |q1|) + l2·ulp(max |q2|))` when some |q| > 4π,
/// else 0.
pub fn angle_rounding<'s>(geometry: &ArmGeometry, states: impl Iterator<Item = &'s ArmState>, k: f64) -> f64 {
    let (m1, m2) = states.fold((0.0f32, 0.0f32), |(a, b), s| (a.max(s.q[0].abs()), b.max(s.q[1].abs())));
    if m1.max(m2) <= 2.0 * SMALL_ANGLES {
        return 0.0;
    }
    let ulp = |x: f32| f64::from(f32::from_bits(x.to_bits() + 1) - x);
    let (l1, l2) = (f64::from(geometry.l1()), f64::from(geometry.l2()));
    k * ((l1 + l2) * ulp(m1) + l2 * ulp(m2))
}

/// The large-angle allowance factors: lines and tubes (2×), and boxes, whose cells are split
/// up to MAX_BOX_DEPTH times, each rounding once (24×).
pub const LINE_ROUNDING: f64 = 2.0;
pub const BOX_ROUNDING: f64 = 24.0;

/// The F5 check of an accepted trajectory (also used by the planner target).
pub fn oracle_check(
    geometry: &ArmGeometry,
    obstacles: &[Obstacle],
    layer: &BoundaryLayer,
    tolerance: f32,
    slack: f32,
    start: &ArmState,
    states: &[ArmState],
) -> Result<(), String> {
    let m = oracle_margin(geometry, obstacles, layer, tolerance, slack, start, states);
    judge(&m, slack, angle_rounding(geometry, core::iter::once(start).chain(states), LINE_ROUNDING))
}

/// The F8 check of a trajectory accepted under plant bounds (also used by the planner target).
#[allow(clippy::too_many_arguments)]
pub fn plant_check(
    geometry: &ArmGeometry,
    obstacles: &[Obstacle],
    layer: &BoundaryLayer,
    tolerance: f32,
    slack: f32,
    bounds: &PlantBounds,
    gain: f32,
    start: &ArmState,
    states: &[ArmState],
) -> Result<(), String> {
    let m = plant_margin(geometry, obstacles, layer, tolerance, slack, bounds, gain, start, states);
    judge(&m, slack, angle_rounding(geometry, core::iter::once(start).chain(states), BOX_ROUNDING))
}

/// The tightest place of a trajectory according to the oracle.
#[derive(Clone, Copy, Debug)]
pub struct Margin {
    /// min over the checked places of (oracle clearance − requirement) [m]; +inf without
    /// obstacles.
    pub margin: f64,
    /// Which place: "motion i", "state i", "stop box".
    pub what: Place,
    pub from: [f32; 2],
    pub to: [f32; 2],
    /// Motion parameter (λ or u).
    pub u: f64,
    pub q: [f64; 2],
    pub clearance: f64,
    pub required: f64,
    pub c0: f64,
}

#[derive(Clone, Copy, Debug)]
pub enum Place {
    Motion(usize),
    State(usize),
    StopBox,
}

impl core::fmt::Display for Place {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Place::Motion(i) => write!(f, "motion {i}"),
            Place::State(i) => write!(f, "state {i}"),
            Place::StopBox => write!(f, "the stop box"),
        }
    }
}

fn oracle_arm(geometry: &ArmGeometry) -> Arm {
    Arm { l1: f64::from(geometry.l1()), l2: f64::from(geometry.l2()), radius: f64::from(geometry.radius()) }
}

fn circles(obstacles: &[Obstacle]) -> Vec<Circle> {
    obstacles
        .iter()
        .map(|o| Circle {
            centre: [f64::from(o.centre()[0]), f64::from(o.centre()[1])],
            radius: f64::from(o.radius()),
        })
        .collect()
}

fn q64(q: [f32; 2]) -> [f64; 2] {
    [f64::from(q[0]), f64::from(q[1])]
}

/// Per motion i, the requirement at its two ends: the first motion's from
/// [`oracle::first_requirement`], later ones δ_{i−1} → δ_i.
fn requirements(layer: &BoundaryLayer, tolerance: f32, slack: f32, c0: f64, i: usize) -> (f64, f64) {
    let delta = |i: usize| f64::from(layer.at(i));
    if i == 0 {
        let r = oracle::first_requirement(c0, delta(0), f64::from(tolerance), f64::from(slack));
        (r, r)
    } else {
        (delta(i - 1), delta(i))
    }
}

/// Every predicted state against its δ_i.
fn state_margins(
    arm: &Arm,
    circles: &[Circle],
    layer: &BoundaryLayer,
    states: &[ArmState],
    c0: f64,
    worst: &mut Margin,
) {
    for (i, s) in states.iter().enumerate() {
        let c = arm.clearance(q64(s.q), circles);
        let req = f64::from(layer.at(i));
        if c - req < worst.margin {
            *worst = Margin {
                margin: c - req,
                what: Place::State(i),
                from: s.q,
                to: s.q,
                u: 1.0,
                q: q64(s.q),
                clearance: c,
                required: req,
                c0,
            };
        }
    }
}

impl Margin {
    /// Nothing checked yet: an infinite margin at the start.
    fn none(start: &ArmState, layer: &BoundaryLayer, c0: f64) -> Self {
        Self {
            margin: f64::INFINITY,
            what: Place::Motion(0),
            from: start.q,
            to: start.q,
            u: 0.0,
            q: [0.0; 2],
            clearance: f64::INFINITY,
            required: f64::from(layer.at(0)),
            c0,
        }
    }
}

pub fn oracle_margin(
    geometry: &ArmGeometry,
    obstacles: &[Obstacle],
    layer: &BoundaryLayer,
    tolerance: f32,
    slack: f32,
    start: &ArmState,
    states: &[ArmState],
) -> Margin {
    let arm = oracle_arm(geometry);
    let circles = circles(obstacles);
    let c0 = arm.clearance(q64(start.q), &circles);
    let mut worst = Margin::none(start, layer, c0);
    let mut qa = start.q;
    for (i, s) in states.iter().enumerate() {
        let (ra, rb) = requirements(layer, tolerance, slack, c0, i);
        let (m, margin, req) = if ra == rb {
            let m = oracle::sweep_min(&arm, &circles, qa, s.q, ra);
            (m, m.clearance - ra, ra)
        } else {
            // A per-step layer: the requirement runs from δ_{i−1} to δ_i along the motion.
            let mut m = oracle::sweep_margin(&arm, &circles, qa, s.q, ra, rb);
            let req = ra + m.lambda * (rb - ra);
            let margin = m.clearance;
            m.clearance += req;
            (m, margin, req)
        };
        if margin < worst.margin {
            worst = Margin {
                margin,
                what: Place::Motion(i),
                from: qa,
                to: s.q,
                u: m.lambda,
                q: m.q,
                clearance: m.clearance,
                required: req,
                c0,
            };
        }
        qa = s.q;
    }
    state_margins(&arm, &circles, layer, states, c0, &mut worst);
    worst
}

/// The oracle's view of a trajectory accepted under plant bounds (F8): every motion's tube,
/// every state, and the stop box of the last state.
#[allow(clippy::too_many_arguments)]
pub fn plant_margin(
    geometry: &ArmGeometry,
    obstacles: &[Obstacle],
    layer: &BoundaryLayer,
    tolerance: f32,
    slack: f32,
    bounds: &PlantBounds,
    gain: f32,
    start: &ArmState,
    states: &[ArmState],
) -> Margin {
    let arm = oracle_arm(geometry);
    let circles = circles(obstacles);
    let c0 = arm.clearance(q64(start.q), &circles);
    let mut worst = Margin::none(start, layer, c0);
    let dt = f64::from(bounds.dt());
    let mut a = *start;
    for (i, b) in states.iter().enumerate() {
        let (ra, rb) = requirements(layer, tolerance, slack, c0, i);
        let mut curve = Curve {
            qa: q64(a.q),
            dq: [f64::from(b.q[0]) - f64::from(a.q[0]), f64::from(b.q[1]) - f64::from(a.q[1])],
            kappa: [
                0.5 * dt * (f64::from(b.qd[0]) - f64::from(a.qd[0])),
                0.5 * dt * (f64::from(b.qd[1]) - f64::from(a.qd[1])),
            ],
            tube: [0.0; 2],
        };
        // The tube: PlantBounds::tube away from the limit; the near-limit one when the curve
        // (its exact largest |q2|, slightly lowered against rounding) plus that tube reaches it.
        let far = bounds.tube(a.qd, b.qd, f32::NEG_INFINITY);
        let reach = (curve.max_abs_q2() + f64::from(far[1])) * (1.0 - 1e-6);
        let tube =
            if reach >= f64::from(bounds.q2_limit()) { bounds.tube(a.qd, b.qd, reach as f32) } else { far };
        curve.tube = [f64::from(tube[0]), f64::from(tube[1])];
        let extent = arm.motion_extent([
            curve.dq[0].abs() + curve.kappa[0].abs() + curve.tube[0],
            curve.dq[1].abs() + curve.kappa[1].abs() + curve.tube[1],
        ]);
        let m = oracle::tube_min(&arm, &circles, &curve, extent, |u| ra + u * (rb - ra));
        if m.margin < worst.margin {
            worst = Margin {
                margin: m.margin,
                what: Place::Motion(i),
                from: a.q,
                to: b.q,
                u: m.u,
                q: m.q,
                clearance: m.clearance,
                required: m.clearance - m.margin,
                c0,
            };
        }
        a = *b;
    }
    state_margins(&arm, &circles, layer, states, c0, &mut worst);
    if let Some(last) = states.last() {
        let b = stop_box(bounds, gain, last);
        let req = f64::from(layer.at(states.len() - 1));
        let m = oracle::box_min(&arm, &circles, q64(b.centre), q64(b.half), req);
        if m.clearance - req < worst.margin {
            worst = Margin {
                margin: m.clearance - req,
                what: Place::StopBox,
                from: b.centre,
                to: b.half,
                u: 0.0,
                q: m.q,
                clearance: m.clearance,
                required: req,
                c0,
            };
        }
    }
    worst
}

/// F9 (see the module doc): at the thickest constant layer δ* the oracle can prove the
/// trajectory keeps with room for the tolerance, the slack and the filter's rounding, the
/// filter with an unlimited budget must accept it.
#[allow(clippy::neg_cmp_op_on_partial_ord)] // NaN must fail each test
fn completeness(geometry: &ArmGeometry, obstacles: &[Obstacle], inst: &Instance, filter: &SafetyFilter<'_>) {
    if obstacles.is_empty()
        || inst.states.is_empty()
        || inst.states.len() > 6
        || !inst.start.is_finite()
        || !inst.states.iter().all(ArmState::is_finite)
    {
        F9_SKIP[0].fetch_add(1, Ordering::Relaxed);
        return;
    }
    let arm = oracle_arm(geometry);
    let circles = circles(obstacles);
    let (tol, slack) = (f64::from(inst.tolerance), f64::from(filter.slack()));
    // The filter's own rounding: of the clearance (a few ulps of the scene's extent, within
    // the slack), and of each bisection midpoint (≤ 1 ulp of |q| ≤ 4π per joint).
    let eps = slack + 2e-6 * (arm.l1 + 2.0 * arm.l2) + 1e-7;
    // A lower bound L of the clearance along every motion, proved: each motion's sampled
    // minimum, lowered by a pad its Lipschitz bisection can prove within budget.
    let mut proved = f64::INFINITY;
    let mut qa = inst.start.q;
    for s in &inst.states {
        let dq = [f64::from(s.q[0]) - f64::from(qa[0]), f64::from(s.q[1]) - f64::from(qa[1])];
        let extent = arm.motion_extent(dq);
        // The deepest interval must be able to certify: B / 2^(MAX_DEPTH + 1) ≤ tol, with room.
        if extent > 0.9 * tol * f64::from(1u32 << (MAX_DEPTH + 1)) {
            F9_SKIP[3].fetch_add(1, Ordering::Relaxed);
            return;
        }
        let m = oracle::sweep_min(&arm, &circles, qa, s.q, f64::NAN).clearance;
        let target = m - (extent / 64.0).max(1e-5);
        match oracle::line_lower_bound(&arm, &circles, qa, s.q, target, 256) {
            Some(true) => proved = proved.min(target),
            Some(false) => {
                F9_SKIP[4].fetch_add(1, Ordering::Relaxed);
                return;
            }
            None => {
                F9_SKIP[5].fetch_add(1, Ordering::Relaxed);
                return;
            }
        }
        qa = s.q;
    }
    let delta = proved - slack - tol - eps;
    let c0 = arm.clearance(q64(inst.start.q), &circles);
    if !(delta >= 0.0 && delta <= 0.1) {
        F9_SKIP[1].fetch_add(1, Ordering::Relaxed);
        return;
    }
    // The start clearly outside δ* (held to δ*, not to c(s_t) − tol).
    let delta = delta as f32;
    if !(c0 - ORACLE_EPS >= f64::from(delta) + 2.0 * slack + eps) {
        F9_SKIP[2].fetch_add(1, Ordering::Relaxed);
        return;
    }
    COMPLETENESS_CHECKS.fetch_add(1, Ordering::Relaxed);
    let layer = BoundaryLayer::new(delta).expect("finite, ≥ 0");
    let unlimited =
        SweepConfig { tolerance: inst.tolerance, max_checks: u32::MAX, second_order: inst.second_order };
    let f = SafetyFilter::new(*geometry, obstacles, layer, unlimited).expect("accepted before");
    let v = f.check(&inst.start, &inst.states);
    assert!(
        v.safe,
        "F9: the oracle proves every motion keeps {proved:.9e} m, i.e. δ* + tol + slack + {eps:.1e} with \
         δ* = {delta:e}, tol {tol:e}, yet the filter with δ* and an unlimited budget rejects it: {v:?}\n{inst:#?}"
    );
}
