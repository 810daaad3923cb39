//! Target `safety_filter`: `SafetyFilter::check` against the f64 brute-force oracle.
//!
//! # Properties (each a panic when violated)
//! * **F1 no panic** for any input, including non-finite and huge values.
//! * **F2 constructors** (`ArmGeometry::new`, `Obstacle::new`, `BoundaryLayer::new` and
//!   `per_step`, `SafetyFilter::new`) accept exactly what their docs say (so nothing
//!   non-finite gets in).
//! * **F3 non-finite never accepted**: a trajectory with a NaN/∞ component anywhere in the
//!   start or the predicted states is rejected; a non-finite start gives a NaN min clearance.
//! * **F4 self-consistency of an accepted verdict**: non-empty, `min_clearance` is the minimum of
//!   the filter's own clearance over the predicted states, and each state's clearance is
//!   ≥ its δ_i + FP_SLACK; `sweep_checks ≤ max_checks`.
//! * **F5 soundness (differential)**: if accepted, then for every configuration q the oracle
//!   evaluates on the joint-space straight line between consecutive states,
//!   `c_oracle(q) ≥ req(q) − FP_SLACK − ORACLE_EPS`, where `req` runs linearly from δ_{i−1} to
//!   δ_i along motion i > 1 (δ itself for a constant layer) and is
//!   `max(0, min(δ_1, c_oracle(s_t) − tol))` throughout the first (the guarantee in
//!   `hcmpc_core::safety`'s module doc). A `schedule` in the input makes the layer per-step. Checked inside the sane box (below), where the
//!   premise of `FP_SLACK` ("magnitudes ≤ 1 m") holds; `HCMPC_FUZZ_WIDE=1` checks it everywhere.
//! * **F6 monotone in δ**: accepted with δ + e (e ≥ 0, added to every step's δ) ⇒ accepted
//!   with δ.
//! * **F7 monotone in the budget**: accepted with `max_checks = m` ⇒ accepted with any m' ≥ m.
//!
//! # The sane box
//! Link lengths in [0.02, 0.5] m, capsule radius ≤ 0.05 m, obstacle centres within 2 m of the
//! base and radii ≤ 0.5 m, δ ≤ 0.1 m, every joint angle within ±4π. Inputs are generated inside
//! it (angles start within ±2π) unless the fuzzer picks a `WildParam` or an `Injection`.

use std::sync::OnceLock;

use arbitrary::Arbitrary;
use hcmpc_core::arm::{ArmGeometry, ArmState, Obstacle};
use hcmpc_core::safety::{BoundaryLayer, FP_SLACK, SafetyFilter, SweepConfig};

use crate::oracle::{self, Arm, Circle, ORACLE_EPS};
use crate::values::{NonFinite, Wild, log_unit, unit};

/// Obstacles per input (more are ignored).
pub const MAX_OBSTACLES: usize = 4;
/// Predicted states per input (more are ignored).
pub const MAX_STATES: usize = 16;
const TAU: f32 = core::f32::consts::TAU;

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
    pub obstacles: Vec<ObstacleIn>,
    pub steps: Vec<StepIn>,
    pub nonfinite: Vec<Injection>,
    pub wild: Vec<WildParam>,
    /// Resize obstacles so that the oracle's minimum clearance over the whole motion is δ + g.
    pub tighten: Vec<Tighten>,
    /// A per-step layer: δ_i = δ + s_i, s_i in [-δ, 0.02] (empty: the constant δ).
    pub schedule: Vec<u16>,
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
    /// Δq in [-0.05, 0.05]² rad.
    Small([u16; 2]),
    /// Δq in [-1.5, 1.5]² rad (tunnelling, bisection).
    Large([u16; 2]),
    /// q in [-2π, 2π]², zero velocity.
    Absolute([u16; 2]),
    /// The previous state again.
    Repeat,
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
    pub start: ArmState,
    pub states: Vec<ArmState>,
    /// δ_1 … δ_n of a per-step layer; empty: the constant `delta`.
    pub schedule: Vec<f32>,
}

impl FilterInput {
    pub fn decode(&self) -> Instance {
        let mut geometry = [unit(self.l1, 0.02, 0.5), unit(self.l2, 0.02, 0.5), unit(self.radius, 0.0, 0.05)];
        let mut delta = unit(self.delta, 0.0, 0.05);
        let mut delta_extra = unit(self.delta_extra, 0.0, 0.05);
        let mut tolerance = log_unit(self.tolerance, 1e-6, 0.1);
        for w in &self.wild {
            match *w {
                WildParam::L1(v) => geometry[0] = v.value(),
                WildParam::L2(v) => geometry[1] = v.value(),
                WildParam::Radius(v) => geometry[2] = v.value(),
                WildParam::Delta(v) => delta = v.value(),
                WildParam::DeltaExtra(v) => delta_extra = v.value(),
                WildParam::Tolerance(v) => tolerance = v.value(),
                _ => {}
            }
        }
        // States: a walk from the start.
        let mut q = [unit(self.start[0], -TAU, TAU), unit(self.start[1], -TAU, TAU)];
        let start = ArmState { q, qd: [0.0; 2] };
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
                    q = [unit(a[0], -TAU, TAU), unit(a[1], -TAU, TAU)];
                    ArmState { q, qd: [0.0; 2] }
                }
                StepIn::Repeat => prev,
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
            start,
            states,
            schedule: self
                .schedule
                .iter()
                .take(MAX_STATES)
                .map(|u| (delta + unit(*u, -delta.clamp(0.0, 1.0), 0.02)).max(0.0))
                .collect(),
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

    /// Inside the box where FP_SLACK's premise holds (see the module doc).
    pub fn in_sane_box(&self) -> bool {
        let [l1, l2, r] = self.geometry;
        let geometry = (0.02..=0.5).contains(&l1) && (0.02..=0.5).contains(&l2) && (0.0..=0.05).contains(&r);
        let obstacles =
            self.obstacles.iter().all(|(c, r)| c[0].hypot(c[1]) <= 2.0 && (0.0..=0.5).contains(r));
        let angles = core::iter::once(&self.start)
            .chain(&self.states)
            .all(|s| s.q.iter().all(|q| q.abs() <= 2.0 * TAU));
        geometry && obstacles && angles && (0.0..=0.1).contains(&self.delta)
    }
}

/// Runs every property on one input.
pub fn run(input: &FilterInput) {
    let inst = input.decode();
    check_instance(&inst);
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
    let sweep = SweepConfig { tolerance: inst.tolerance, max_checks: inst.max_checks };
    let filter = SafetyFilter::new(geometry, &obstacles, layer, sweep);
    assert_eq!(
        filter.is_ok(),
        inst.tolerance.is_finite() && inst.tolerance > 0.0,
        "SafetyFilter::new(tolerance {:e}) = {:?}",
        inst.tolerance,
        filter.as_ref().err()
    );
    let Ok(filter) = filter else { return };

    let v = filter.check(&inst.start, &inst.states);
    let all_finite = inst.start.is_finite() && inst.states.iter().all(ArmState::is_finite);

    // F3.
    if !inst.start.is_finite() {
        assert!(!v.safe && v.min_clearance.is_nan(), "non-finite start: {v:?}");
    }
    if v.safe {
        assert!(all_finite, "F3: a trajectory with a non-finite state was accepted: {v:?}\n{inst:#?}");
        // F4.
        assert!(!inst.states.is_empty(), "F4: an empty trajectory was accepted");
        let own_min = inst.states.iter().map(|s| filter.clearance(s.q)).fold(f32::INFINITY, f32::min);
        assert_eq!(v.min_clearance.to_bits(), own_min.to_bits(), "F4: min_clearance {v:?} vs {own_min:e}");
        for (i, s) in inst.states.iter().enumerate() {
            let c = filter.clearance(s.q);
            assert!(
                c >= layer.at(i) + FP_SLACK,
                "F4: accepted with state {i}'s clearance {c:e} < δ_i + FP_SLACK = {:e}",
                layer.at(i) + FP_SLACK
            );
        }
    }
    assert!(v.sweep_checks <= inst.max_checks, "F4: {} checks > budget {}", v.sweep_checks, inst.max_checks);

    // F6: monotone in δ.
    if let Ok(larger) = inst.larger_layer(inst.delta_extra)
        && inst.delta_extra >= 0.0
        && (0..MAX_STATES).all(|i| larger.at(i) >= layer.at(i))
        && let Ok(f2) = SafetyFilter::new(geometry, &obstacles, larger, sweep)
    {
        let v2 = f2.check(&inst.start, &inst.states);
        assert!(
            v.safe || !v2.safe,
            "F6: rejected with δ = {:?} but accepted with δ = {:?}: {v:?} / {v2:?}",
            layer.schedule(),
            larger.schedule()
        );
    }
    // F7: monotone in the budget.
    if v.safe {
        let more = SweepConfig { tolerance: inst.tolerance, max_checks: inst.max_checks + inst.more_checks };
        if let Ok(f3) = SafetyFilter::new(geometry, &obstacles, layer, more) {
            let v3 = f3.check(&inst.start, &inst.states);
            assert!(
                v3.safe,
                "F7: accepted with budget {} but rejected with {}: {v3:?}",
                inst.max_checks, more.max_checks
            );
        }
    }

    // F5: differential soundness.
    if v.safe && (wide_mode() || inst.in_sane_box()) {
        oracle_check(&geometry, &obstacles, &layer, inst.tolerance, &inst.start, &inst.states)
            .unwrap_or_else(|e| panic!("F5: {e}\nverdict {v:?}\n{inst:#?}"));
    }
}

/// The soundness check of an accepted trajectory (also used by the planner target).
pub fn oracle_check(
    geometry: &ArmGeometry,
    obstacles: &[Obstacle],
    layer: &BoundaryLayer,
    tolerance: f32,
    start: &ArmState,
    states: &[ArmState],
) -> Result<(), String> {
    let m = oracle_margin(geometry, obstacles, layer, tolerance, start, states);
    let slack = f64::from(FP_SLACK) + ORACLE_EPS;
    if m.margin < -slack {
        return Err(format!(
            "accepted, but on motion {} ({:?} -> {:?}) at λ = {:.9} (q = {:?}) the oracle clearance is \
             {:.9e} < required {:.9e} − tolerance {:.1e} (short by {:.3e} m; c(s_t) = {:.9e})",
            m.motion, m.from, m.to, m.at.lambda, m.at.q, m.at.clearance, m.required, slack, -m.margin, m.c0
        ));
    }
    Ok(())
}

/// The tightest motion of a trajectory according to the oracle.
#[derive(Clone, Copy, Debug)]
pub struct Margin {
    /// min over motions of (oracle clearance − requirement) [m]; +inf without obstacles.
    pub margin: f64,
    pub motion: usize,
    pub from: [f32; 2],
    pub to: [f32; 2],
    pub at: oracle::SweepMin,
    pub required: f64,
    pub c0: f64,
}

pub fn oracle_margin(
    geometry: &ArmGeometry,
    obstacles: &[Obstacle],
    layer: &BoundaryLayer,
    tolerance: f32,
    start: &ArmState,
    states: &[ArmState],
) -> Margin {
    let arm = Arm {
        l1: f64::from(geometry.l1()),
        l2: f64::from(geometry.l2()),
        radius: f64::from(geometry.radius()),
    };
    let circles: Vec<Circle> = obstacles
        .iter()
        .map(|o| Circle {
            centre: [f64::from(o.centre()[0]), f64::from(o.centre()[1])],
            radius: f64::from(o.radius()),
        })
        .collect();
    let c0 = arm.clearance([f64::from(start.q[0]), f64::from(start.q[1])], &circles);
    let delta = |i: usize| f64::from(layer.at(i));
    let mut worst = Margin {
        margin: f64::INFINITY,
        motion: 0,
        from: start.q,
        to: start.q,
        at: oracle::SweepMin { lambda: 0.0, q: [0.0; 2], clearance: f64::INFINITY },
        required: delta(0),
        c0,
    };
    let mut qa = start.q;
    for (i, s) in states.iter().enumerate() {
        let (ra, rb) = if i == 0 {
            let r = delta(0).min(c0 - f64::from(tolerance)).max(0.0);
            (r, r)
        } else {
            (delta(i - 1), delta(i))
        };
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
            worst = Margin { margin, motion: i, from: qa, to: s.q, at: m, required: req, c0 };
        }
        qa = s.q;
    }
    worst
}
