//! The constraint function G(τ) (eq. 2.12) with the boundary layer δ (2.2.3.3, fig. 2.6),
//! made conservative over the whole motion, not only at the predicted samples, and, with
//! plant bounds, over the real arm's motion.
//!
//! # What is checked
//! The thesis sums g over ŝ_{t+1} … ŝ_{t+H−1}; here **every one of the H predicted states**
//! ŝ_{t+1} … ŝ_{t+H} is checked (the last one too: it is as much a prediction as the others),
//! and so is the motion between consecutive states, starting at the measured s_t.
//!
//! # Guarantee about the prediction
//! Let c(q) be the arm's signed clearance ([`ArmGeometry::clearance`], exact for joint angles
//! of any finite size). A trajectory is accepted only if
//! 1. every predicted state is finite and has c(ŝ_{t+i}) ≥ δ_i, and
//! 2. along the motion from ŝ_{t+i−1} to ŝ_{t+i}, the configuration at fraction λ has
//!    c ≥ (1 − λ)·δ_{i−1} + λ·δ_i, and
//! 3. the first motion, out of the measured s_t: an arm **outside** the layer
//!    (c(s_t) ≥ δ_1) is held to δ_1 throughout, so it is never accepted into the layer; an
//!    arm that model mismatch pushed **inside** may only leave: its first motion keeps
//!    c ≥ max(0, c(s_t) − tol) and its first predicted state must be outside (rule 1),
//!
//! where δ_i is the [`BoundaryLayer`]'s δ for horizon step i (one δ for all, by default: then
//! every requirement above is simply δ), each up to f32 rounding, covered by a slack of
//! [`FP_SLACK`] per metre of the scene's extent (at least [`FP_SLACK`]; see
//! [`SafetyFilter::slack`]). Without plant bounds "the motion" is the joint-space straight
//! line between the samples (the thesis' filter). The motion check uses the Lipschitz bound
//! B = L1·(l1+l2) + L2·l2 for joint path lengths L ([`ArmGeometry::sweep_bound`]): on a piece
//! with end clearances c_a, c_b, every configuration has c ≥ (c_a + c_b − B)/2. A piece whose
//! bound is short of the requirement is bisected (new checked configurations) until it is
//! certified, or until B/2 ≤ `tol` (then it is rejected), or the trajectory's budget of extra
//! checks is spent (rejected). So the filter accepts every trajectory whose swept clearance
//! is ≥ δ + tol and rejects every one whose swept clearance is < δ; in between it may do
//! either (with a per-step layer, the margin for acceptance also includes the change
//! |δ_i − δ_{i−1}| across the last bisected interval). Nothing is ever accepted on a NaN.
//!
//! # Guarantee about the arm ([`SafetyFilter::with_plant`])
//! The real arm does not move on the straight line between the samples: within a period it
//! accelerates by up to a few hundred rad/s², which bends its path by up to A·dt²/8 ≈ 0.01 rad
//! (mm at the fingertip) away from the chord. With [`PlantBounds`]:
//! * **Curved motion.** Each motion is checked along the parabola through both samples whose
//!   curvature is the mean acceleration the predicted velocities imply, ā = (q̇_b − q̇_a)/dt.
//!   The real path's error against it vanishes at both ends and its second derivative is
//!   q̈ − ā, at most the acceleration's spread W over the period, so the real path lies in a
//!   tube of half-width W·dt²/8 ([`PlantBounds::tube`]); the tube's clearance cost
//!   B(tube)·4u(1−u) is added to the requirement along the motion. Away from joint 2's limit
//!   W comes from how fast the acceleration can change under a held action (damping,
//!   Coriolis, inertia: a few rad/s², a tube of 0.1–0.5 mm); near the limit, whose reaction
//!   switches on abruptly, W is twice the largest acceleration there (a wide tube: fast
//!   motions into the limit next to an obstacle are refused).
//! * **A stop box after the plan.** The last predicted state must have its [`StopBox`] clear
//!   of the layer: the joint box that holds the path of the brake `a = clip(−gain·q̇)` until
//!   rest, under the bounds ([`stop_box`]; joint 2's soft limit included). So every accepted
//!   plan ends in a state from which the arm can be stopped safely.
//!
//! If the arm moves within the plant bounds and the model predicts the sampled states
//! exactly, an accepted plan keeps the **arm's** clearance ≥ δ along its real path, and the
//! brake after it keeps it ≥ δ until rest. Model error at the samples is what δ is sized for;
//! [`crate::supervisor`] monitors it. [`SafetyFilter::admits`] is the same argument without
//! any model: one period under a given action, then the brake.

use crate::arm::{ArmGeometry, ArmState, Obstacle, Trig, min_nan, reduced_pose};
use crate::error::ConfigError;
use crate::plant::PlantBounds;

/// Slack (m) per metre of scene extent added to every requirement, to cover f32 rounding of
/// the clearance and of the sweep bound (sums of a few products of the scene's magnitudes).
/// Reacher's scene (extent < 1 m) gets exactly this.
pub const FP_SLACK: f32 = 2e-6;

/// Deepest bisection of one interval (2^12 pieces).
pub const MAX_DEPTH: usize = 12;

/// Most horizon steps a [`BoundaryLayer`] can give their own δ.
pub const MAX_LAYER_STEPS: usize = 32;

/// δ: the extra clearance demanded of predicted states, compensating model mismatch.
///
/// Either one δ for every predicted state (the thesis), or a schedule δ_1 … δ_n, one per
/// horizon step (a model's error grows along the horizon, so a calibrated layer can be thin
/// near and thick far); states beyond the schedule keep its last value. Each predicted state
/// ŝ_{t+i} is held to its own δ_i, and the motion between ŝ_{t+i−1} and ŝ_{t+i} to the layer
/// interpolated linearly between δ_{i−1} and δ_i.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct BoundaryLayer {
    delta: [f32; MAX_LAYER_STEPS],
    /// Entries of `delta` in use, 1 ..= MAX_LAYER_STEPS.
    steps: u8,
}

impl BoundaryLayer {
    /// No layer: only actual penetration counts.
    pub const NONE: Self = Self { delta: [0.0; MAX_LAYER_STEPS], steps: 1 };

    /// One δ for the whole horizon. Checked: finite, ≥ 0.
    pub const fn new(delta: f32) -> Result<Self, ConfigError> {
        if delta.is_finite() && delta >= 0.0 {
            let mut d = [0.0; MAX_LAYER_STEPS];
            d[0] = delta;
            Ok(Self { delta: d, steps: 1 })
        } else {
            Err(ConfigError::BoundaryLayer)
        }
    }

    /// δ_i per predicted state ŝ_{t+i}, i = 1 … `deltas.len()`. Checked: 1 to
    /// [`MAX_LAYER_STEPS`] values, each finite ≥ 0.
    pub fn per_step(deltas: &[f32]) -> Result<Self, ConfigError> {
        if deltas.is_empty() || deltas.len() > MAX_LAYER_STEPS {
            return Err(ConfigError::BoundaryLayer);
        }
        let mut d = [0.0; MAX_LAYER_STEPS];
        for (dst, v) in d.iter_mut().zip(deltas) {
            if !(v.is_finite() && *v >= 0.0) {
                return Err(ConfigError::BoundaryLayer);
            }
            *dst = *v;
        }
        Ok(Self { delta: d, steps: deltas.len() as u8 })
    }

    /// δ of predicted state ŝ_{t+1+i} (`i` from 0; past the schedule, its last value).
    #[inline]
    pub fn at(&self, i: usize) -> f32 {
        let last = (self.steps as usize).saturating_sub(1);
        let i = if i < last { i } else { last };
        // Unreachable (the constructors keep `steps` in range); fail closed if it were not.
        self.delta.get(i).copied().unwrap_or(f32::INFINITY)
    }

    /// δ of the first predicted state; the whole layer's δ when it is constant.
    pub fn delta(&self) -> f32 {
        self.at(0)
    }

    /// The schedule δ_1 … δ_n (one value for a constant layer).
    pub fn schedule(&self) -> &[f32] {
        self.delta.get(..self.steps as usize).unwrap_or(&[])
    }

    /// The largest δ over the schedule.
    pub fn max(&self) -> f32 {
        self.schedule().iter().fold(0.0, |m, d| if *d > m { *d } else { m })
    }
}

/// The filter's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SweepConfig {
    /// Resolution of the motion check, m: intervals are not bisected below B/2 ≤ tol.
    pub tolerance: f32,
    /// Extra configurations (bisection midpoints) one trajectory may cost before it is
    /// rejected; bounds the worst case.
    pub max_checks: u32,
}

impl SweepConfig {
    /// 1 mm resolution, at most 256 extra checks per trajectory.
    pub const DEFAULT: Self = Self { tolerance: 1e-3, max_checks: 256 };
    /// The deployed mode's (`Supervisor`): 1 mm, at most 32 extra checks per trajectory, so
    /// that a step's filter work stays within the period however close the candidates run
    /// to the layer: a budget of 64 candidates then costs at most 2 048 checks, about 1.2 M
    /// instructions on the Cortex-M7. (With 256, a policy whose samples all skirt the layer
    /// took 13.5 M instructions in one step, with 64 9.8 M, against the 9.6 M of 50 Hz.) A
    /// trajectory out of checks is refused: the bound costs candidates, never safety.
    pub const DEPLOYED: Self = Self { tolerance: 1e-3, max_checks: 32 };
}

/// Per-trajectory result of the filter.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Verdict {
    /// G(τ) = 0 and every motion certified (and, with plant bounds, the stop box too).
    pub safe: bool,
    /// Minimum clearance over the predicted states checked (all of them when safe; up to
    /// the first failure otherwise). NaN when a non-finite state was met.
    pub min_clearance: f32,
    /// Clearance evaluations spent beyond the predicted states (bisection midpoints, boxes).
    pub sweep_checks: u32,
    /// With plant bounds: the stop box certified around the last predicted state (zero
    /// half-widths without plant bounds, ∞ when it was not certified).
    pub stop: StopBox,
    /// Predicted states whose clearance and motion from the state before were certified
    /// (all of them when safe): the longest prefix a plan cut short could be certified on
    /// (the brake tail, `planner`), checked again as a plan of its own.
    pub passed: u32,
}

/// What the filter needs of the plant to certify the real arm, not only the prediction.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Plant {
    bounds: PlantBounds,
    brake_gain: f32,
}

/// G(τ) over a trajectory with a boundary layer, for a fixed set of obstacles.
#[derive(Clone, Copy, Debug)]
pub struct SafetyFilter<'a> {
    geometry: ArmGeometry,
    obstacles: &'a [Obstacle],
    layer: BoundaryLayer,
    sweep: SweepConfig,
    slack: f32,
    /// Added to every requirement, but not to the test of whether the start is outside the
    /// layer (see [`SafetyFilter::with_margin`]).
    margin: f32,
    plant: Option<Plant>,
}

/// A piece `[ua, ub]` of one motion's reference curve, bisected depth-first.
#[derive(Clone, Copy)]
struct Interval {
    ua: f32,
    ca: f32,
    /// Requirement at `ua` (the layer is interpolated linearly along a motion).
    ra: f32,
    ub: f32,
    cb: f32,
    rb: f32,
    depth: u8,
}

/// What one bisection step decides about an [`Interval`].
enum Piece {
    Certified,
    Rejected,
    /// Its upper and lower halves; `None` when the midpoint's own check fails.
    Split(Option<(Interval, Interval)>),
}

/// One motion of the trajectory: the reference curve from `qa` to `qb`,
/// `q(u) = qa + u·(qb − qa) + u(u − 1)·kappa`, and the tube around it that holds the real
/// path, whose clearance cost is `margin · 4u(1 − u)` (zero at both ends).
#[derive(Clone, Copy)]
struct Motion {
    qa: [f32; 2],
    dq: [f32; 2],
    kappa: [f32; 2],
    margin: f32,
}

impl Motion {
    #[inline]
    fn at(&self, u: f32) -> [f32; 2] {
        let b = u * (u - 1.0);
        [self.qa[0] + u * self.dq[0] + b * self.kappa[0], self.qa[1] + u * self.dq[1] + b * self.kappa[1]]
    }
    /// Joint-space path length of the curve over `[ua, ub]`, per joint: q'(u) = dq + κ(2u − 1)
    /// is linear in u, so |q'| is largest at an end.
    #[inline]
    fn length(&self, ua: f32, ub: f32) -> [f32; 2] {
        let w = ub - ua;
        core::array::from_fn(|j| {
            let (d, k) =
                (self.dq.get(j).copied().unwrap_or(f32::NAN), self.kappa.get(j).copied().unwrap_or(f32::NAN));
            let (sa, sb) = (libm::fabsf(d + k * (2.0 * ua - 1.0)), libm::fabsf(d + k * (2.0 * ub - 1.0)));
            (if sa > sb { sa } else { sb }) * w
        })
    }
    /// Largest tube cost on `[ua, ub]`.
    #[inline]
    fn margin_on(&self, ua: f32, ub: f32) -> f32 {
        let shape = |u: f32| 4.0 * u * (1.0 - u);
        let peak = if ua <= 0.5 && 0.5 <= ub {
            1.0
        } else if ub < 0.5 {
            shape(ub)
        } else {
            shape(ua)
        };
        self.margin * peak
    }
    #[inline]
    fn margin_at(&self, u: f32) -> f32 {
        self.margin * 4.0 * u * (1.0 - u)
    }
}

impl<'a> SafetyFilter<'a> {
    /// Checked: tolerance finite and > 0.
    pub fn new(
        geometry: ArmGeometry,
        obstacles: &'a [Obstacle],
        layer: BoundaryLayer,
        sweep: SweepConfig,
    ) -> Result<Self, ConfigError> {
        if !(sweep.tolerance.is_finite() && sweep.tolerance > 0.0) {
            return Err(ConfigError::SweepTolerance);
        }
        // Rounding of |p − c| − R − r grows with the magnitudes involved: the arm's reach and
        // the farthest obstacle's centre and radius (the constructors bound them).
        let far = obstacles.iter().fold(0.0f32, |m, o| {
            let c = o.centre();
            let e = libm::fabsf(c[0]) + libm::fabsf(c[1]) + o.radius();
            if e > m { e } else { m }
        });
        let extent = geometry.l1() + geometry.l2() + geometry.radius() + far;
        let slack = FP_SLACK * if extent > 1.0 { extent } else { 1.0 };
        Ok(Self { geometry, obstacles, layer, sweep, slack, margin: 0.0, plant: None })
    }

    /// Certifies the real arm under `bounds`, not only the prediction (see the module docs):
    /// each motion is checked along the curve the predicted velocities imply, widened by the
    /// tube that holds the real path, and the last predicted state must have a stop box
    /// (under the brake with `brake_gain`) clear of the layer. Refuses a brake gain the
    /// bounds cannot certify.
    pub fn with_plant(mut self, bounds: PlantBounds, brake_gain: f32) -> Result<Self, ConfigError> {
        bounds.check_brake(brake_gain)?;
        self.plant = Some(Plant { bounds, brake_gain });
        Ok(self)
    }

    /// Asks `margin` metres more of every state, motion and stop box than the layer, while
    /// whether the start is outside the layer is still decided against the layer itself: so
    /// an arm outside the layer stays outside it (the first-motion rule), and a plan certified
    /// with a margin passes a later check without it (the supervisor's re-checks). Checked:
    /// finite, ≥ 0.
    pub fn with_margin(mut self, margin: f32) -> Result<Self, ConfigError> {
        if !(margin.is_finite() && margin >= 0.0) {
            return Err(ConfigError::BoundaryLayer);
        }
        self.margin = margin;
        Ok(self)
    }

    /// The rounding slack added to every requirement: [`FP_SLACK`] × max(1, extent in m).
    pub fn slack(&self) -> f32 {
        self.slack
    }

    /// The motion-check resolution and budget.
    pub fn sweep(&self) -> &SweepConfig {
        &self.sweep
    }

    /// The boundary layer.
    pub fn layer(&self) -> &BoundaryLayer {
        &self.layer
    }

    /// The plant bounds, when the filter certifies the real arm.
    pub fn plant(&self) -> Option<&PlantBounds> {
        self.plant.as_ref().map(|p| &p.bounds)
    }

    /// δ of the first predicted state (the whole layer's when it is constant).
    pub fn delta(&self) -> f32 {
        self.layer.delta()
    }

    /// Clearance of one configuration.
    #[inline]
    pub fn clearance(&self, q: [f32; 2]) -> f32 {
        self.geometry.clearance(q, self.obstacles)
    }

    /// [`clearance`](Self::clearance) of `q` from `sc = trig(q)`: the same bits.
    #[inline]
    pub fn clearance_from(&self, q: [f32; 2], sc: Trig) -> f32 {
        self.geometry.clearance_from(q, sc, self.obstacles)
    }

    /// g(s) = 0 (true) when the single state keeps δ (of the first predicted state).
    pub fn state_is_safe(&self, s: &ArmState) -> bool {
        s.is_finite() && self.clearance(s.q) >= self.layer.delta() + self.slack
    }

    /// G(τ): `start` is the measured s_t, `predicted` yields ŝ_{t+1} … ŝ_{t+H}.
    pub fn check<'s, I>(&self, start: &ArmState, predicted: I) -> Verdict
    where
        I: IntoIterator<Item = &'s ArmState>,
    {
        self.check_scored(start, predicted.into_iter().map(|s| (s, self.clearance(s.q))))
    }

    /// [`check`](Self::check) of states that come with their clearance, which must be this
    /// filter's [`clearance`](Self::clearance) of the state (bit for bit: the planners'
    /// rollouts compute it with [`clearance_from`](Self::clearance_from) from the trig they
    /// hold). Crate-private: a wrong clearance would certify anything.
    pub(crate) fn check_scored<'s, I>(&self, start: &ArmState, predicted: I) -> Verdict
    where
        I: IntoIterator<Item = (&'s ArmState, f32)>,
    {
        self.check_from(start, predicted, 0)
    }

    /// [`check_scored`](Self::check_scored) with at most `limit` extra checks, if that is
    /// fewer than the sweep's `max_checks`: what a step's shared check budget has left.
    /// Fewer checks only refuse more; what is certified is certified by the same bound.
    pub(crate) fn check_scored_within<'s, I>(&self, start: &ArmState, predicted: I, limit: u32) -> Verdict
    where
        I: IntoIterator<Item = (&'s ArmState, f32)>,
    {
        // The count starts where only `limit` checks are left before the sweep's budget.
        let head = self.sweep.max_checks.saturating_sub(limit);
        let mut v = self.check_from(start, predicted, head);
        v.sweep_checks = v.sweep_checks.saturating_sub(head);
        v
    }

    /// The check, its count of extra checks starting at `head`.
    #[inline(always)]
    fn check_from<'s, I>(&self, start: &ArmState, predicted: I, head: u32) -> Verdict
    where
        I: IntoIterator<Item = (&'s ArmState, f32)>,
    {
        let mut v = Verdict {
            safe: false,
            min_clearance: f32::INFINITY,
            sweep_checks: head,
            stop: StopBox { centre: [0.0; 2], half: [f32::INFINITY; 2] },
            passed: 0,
        };
        if !start.is_finite() {
            v.min_clearance = f32::NAN;
            return v;
        }
        let c0 = self.clearance(start.q);
        let tol = self.sweep.tolerance;
        let d0 = self.layer.at(0);
        // An arm outside the layer is held to it from the first instant; one that mismatch
        // pushed inside may only leave: its first motion keeps c ≥ c(s_t) − tol (and ≥ 0),
        // and its first predicted state must be outside (checked below like every state).
        let m = self.margin;
        let first_req = if c0 >= d0 + self.slack {
            d0 + m
        } else {
            let r = c0 - tol;
            if r > 0.0 { r } else { 0.0 }
        };
        let mut prev = *start;
        let mut ca = c0;
        let mut last_delta = d0;
        let mut any = false;
        for (i, (s, cb)) in predicted.into_iter().enumerate() {
            any = true;
            if !s.is_finite() {
                v.min_clearance = f32::NAN;
                return v;
            }
            let delta = self.layer.at(i);
            v.min_clearance = min_nan(v.min_clearance, cb);
            // Negated comparison: NaN fails.
            if !(cb >= delta + m + self.slack) {
                return v;
            }
            // The first motion holds one requirement throughout; later ones run from the
            // layer of the state they leave to that of the state they reach.
            let (ra, rb) =
                if i == 0 { (first_req, first_req) } else { (self.layer.at(i - 1) + m, delta + m) };
            let Some(motion) = self.motion(&prev, s) else { return v };
            if !self.certify(&motion, ca, ra + self.slack, cb, rb + self.slack, &mut v.sweep_checks) {
                return v;
            }
            (prev, ca, last_delta) = (*s, cb, delta);
            v.passed = v.passed.saturating_add(1);
        }
        if !any {
            return v;
        }
        match self.plant {
            None => v.stop = StopBox { centre: prev.q, half: [0.0; 2] },
            Some(p) => {
                let b = stop_box(&p.bounds, p.brake_gain, &prev);
                let cc = self.clearance(b.centre);
                if !self.certify_box(b.centre, cc, b.half, last_delta + m + self.slack, &mut v.sweep_checks) {
                    return v;
                }
                v.stop = b;
            }
        }
        v.safe = true;
        v
    }

    /// The model-free shield: true when applying `a` for one period from `s` provably keeps
    /// the arm clear of the layer δ_1 during the period and leaves it in a state from which
    /// the brake stops it clear of the layer, whatever the arm within the plant bounds does
    /// (no learned model is involved). The joint box that holds the period's path
    /// ([`PlantBounds::one_period`]), widened by the stop length from the end speed bound,
    /// must be clear. False without plant bounds, or when `s` is not finite.
    ///
    /// Applied every step with the brake as the alternative, it keeps an arm that starts
    /// clear and at rest clear forever: the brake from any state the previous check
    /// admitted stays inside the box that check certified.
    pub fn admits(&self, s: &ArmState, a: &crate::arm::Action, checks: &mut u32) -> bool {
        let Some(p) = self.plant else { return false };
        if !(s.is_finite() && a[0].is_finite() && a[1].is_finite()) {
            return false;
        }
        let (span, vend) = p.bounds.one_period(s.q[1], s.qd, *a);
        // Joint 2 ends somewhere in [q2 + span lo, q2 + span hi], at speeds up to vend;
        // the brake from there, as `stop_box` treats it.
        let (back, fwd) =
            limit_aware_stop(&p.bounds, p.brake_gain, s.q[1] + span[1][0], s.q[1] + span[1][1], vend);
        let mut centre = s.q;
        let mut half = [0.0f32; 2];
        for j in 0..2 {
            let (Some(sp), Some(b), Some(f), Some(c), Some(h)) =
                (span.get(j), back.get(j), fwd.get(j), centre.get_mut(j), half.get_mut(j))
            else {
                return false;
            };
            let (lo, hi) = (sp[0] - b, sp[1] + f);
            *c += 0.5 * (lo + hi);
            *h = 0.5 * (hi - lo);
        }
        let cc = self.clearance(centre);
        self.certify_box(centre, cc, half, self.layer.at(0) + self.margin + self.slack, checks)
    }

    /// True when every configuration of the box keeps the layer δ_1 (+ slack): the
    /// brake-phase check of a stop box.
    pub fn box_is_clear(&self, b: &StopBox, checks: &mut u32) -> bool {
        let c = self.clearance(b.centre);
        self.certify_box(b.centre, c, b.half, self.layer.at(0) + self.margin + self.slack, checks)
    }

    /// The reference curve and tube of the motion from `a` to `b`: a straight joint-space
    /// line without plant bounds (the prediction only); with them, the parabola through
    /// both ends whose curvature is the mean acceleration the predicted velocities imply,
    /// and the clearance cost of the tube that holds the real path around it. `None` when
    /// the tube is not finite (speeds outside the bounds): nothing can be certified.
    fn motion(&self, a: &ArmState, b: &ArmState) -> Option<Motion> {
        // The curve starts at the reduced pose: its points `qa + u·Δq` are then computed at
        // the size of a small angle (Δq of two nearby angles is exact in f32, Sterbenz).
        let dq = [b.q[0] - a.q[0], b.q[1] - a.q[1]];
        let qa = reduced_pose(a.q);
        let Some(p) = self.plant else {
            return Some(Motion { qa, dq, kappa: [0.0; 2], margin: 0.0 });
        };
        let dt = p.bounds.dt();
        // r(u) = chord + u(u−1)·ā·dt²/2 with ā = (v_b − v_a)/dt.
        let kappa = [0.5 * dt * (b.qd[0] - a.qd[0]), 0.5 * dt * (b.qd[1] - a.qd[1])];
        let vmax = p.bounds.v_max();
        if !(libm::fabsf(a.qd[0]) <= vmax
            && libm::fabsf(a.qd[1]) <= vmax
            && libm::fabsf(b.qd[0]) <= vmax
            && libm::fabsf(b.qd[1]) <= vmax)
        {
            return None;
        }
        // The largest |q2| the real path may reach: the curve's, plus the tube (first
        // estimated away from the limit; if that reaches the limit, joint 2's tube is the
        // near-limit one).
        let curve_reach = max_f(libm::fabsf(a.q[1]), libm::fabsf(b.q[1])) + 0.25 * libm::fabsf(kappa[1]);
        let far = p.bounds.tube(a.qd, b.qd, f32::NEG_INFINITY);
        let reach = curve_reach + far[1];
        let tube = if reach >= p.bounds.q2_limit() { p.bounds.tube(a.qd, b.qd, reach) } else { far };
        let margin = self.geometry.sweep_bound(tube);
        if !margin.is_finite() {
            return None;
        }
        Some(Motion { qa, dq, kappa, margin })
    }

    /// Certifies that the motion keeps clearance ≥ the requirement, which runs linearly
    /// from `ra` at its start to `rb` at its end (constant when equal), plus the tube's cost:
    /// on a piece, every configuration is within path length L of both ends, so
    /// c ≥ (c_a + c_b − B(L))/2 ≥ max(r_a, r_b) + tube suffices; bisection halves B and
    /// |r_b − r_a|.
    fn certify(&self, m: &Motion, ca: f32, ra: f32, cb: f32, rb: f32, checks: &mut u32) -> bool {
        let root = Interval { ua: 0.0, ca, ra, ub: 1.0, cb, rb, depth: 0 };
        // Most motions are settled whole: the root is decided before the bisection stack is
        // set up (filling its slots cost more than the test, a tenth of a full-K step).
        let Some((upper, lower)) = (match self.piece(m, &root, checks) {
            Piece::Certified => return true,
            Piece::Rejected => return false,
            Piece::Split(halves) => halves,
        }) else {
            return false;
        };
        // Depth-first: at most one pending sibling per level, so MAX_DEPTH + 2 slots do.
        let mut stack = [lower; MAX_DEPTH + 2];
        if let Some(slot) = stack.first_mut() {
            *slot = upper;
        }
        let mut n = 2usize;
        while n > 0 {
            n -= 1;
            let Some(&iv) = stack.get(n) else { return false };
            let (upper, lower) = match self.piece(m, &iv, checks) {
                Piece::Certified => continue,
                Piece::Rejected | Piece::Split(None) => return false,
                Piece::Split(Some(halves)) => halves,
            };
            match stack.get_mut(n) {
                Some(slot) => *slot = upper,
                None => return false,
            }
            match stack.get_mut(n + 1) {
                Some(slot) => *slot = lower,
                None => return false,
            }
            n += 2;
        }
        true
    }

    /// One piece of [`certify`](Self::certify)'s bisection: certified by its bound, rejected,
    /// or split at its midpoint (one clearance check, counted; `Split(None)` when the
    /// midpoint itself fails) into its upper and lower halves.
    #[inline(always)]
    fn piece(&self, m: &Motion, iv: &Interval, checks: &mut u32) -> Piece {
        let b = self.geometry.sweep_bound(m.length(iv.ua, iv.ub));
        let lower = min_nan(min_nan(iv.ca, iv.cb), 0.5 * (iv.ca + iv.cb - b));
        let req = if iv.ra > iv.rb { iv.ra } else { iv.rb };
        if lower >= req + m.margin_on(iv.ua, iv.ub) {
            return Piece::Certified;
        }
        // Each end only to its own requirement (a thin layer near, a thick one far).
        if !(lower.is_finite() && iv.ca >= iv.ra + m.margin_at(iv.ua) && iv.cb >= iv.rb + m.margin_at(iv.ub))
        {
            return Piece::Rejected;
        }
        if 0.5 * b <= self.sweep.tolerance
            || iv.depth as usize >= MAX_DEPTH
            || *checks >= self.sweep.max_checks
        {
            return Piece::Rejected;
        }
        let um = 0.5 * (iv.ua + iv.ub);
        let qm = m.at(um);
        // Exactly the requirement itself when it is constant (0.5 · (r + r) = r).
        let rm = 0.5 * (iv.ra + iv.rb);
        let cm = self.clearance(qm);
        *checks = checks.saturating_add(1);
        if !(cm >= rm + m.margin_at(um)) {
            return Piece::Split(None);
        }
        let d = iv.depth + 1;
        Piece::Split(Some((
            Interval { ua: um, ca: cm, ra: rm, depth: d, ..*iv },
            Interval { ub: um, cb: cm, rb: rm, depth: d, ..*iv },
        )))
    }

    /// Certifies that every configuration of the joint box `centre ± half` keeps clearance ≥
    /// `req`: on a box, c ≥ c(centre) − B(half); a box short of it is split in two across
    /// the joint that moves the arm more, until certified, or B ≤ tol, or out of budget.
    fn certify_box(
        &self,
        centre: [f32; 2],
        c_centre: f32,
        half: [f32; 2],
        req: f32,
        checks: &mut u32,
    ) -> bool {
        #[derive(Clone, Copy)]
        struct Cell {
            q: [f32; 2],
            c: f32,
            half: [f32; 2],
            depth: u8,
        }
        if !(half[0].is_finite() && half[1].is_finite()) {
            return false;
        }
        // The whole box first, as the loop's first pass decides it, before the stack is set
        // up (see `certify`).
        if !(c_centre >= req) {
            return false;
        }
        if c_centre - self.geometry.sweep_bound(half) >= req {
            return true;
        }
        // Cells around the reduced pose: their centres keep their low bits (see `motion`).
        let centre = reduced_pose(centre);
        let mut stack = [Cell { q: centre, c: c_centre, half, depth: 0 }; MAX_BOX_DEPTH + 2];
        let mut n = 1usize;
        let (l1, l2) = (self.geometry.l1(), self.geometry.l2());
        while n > 0 {
            n -= 1;
            let Some(&cell) = stack.get(n) else { return false };
            let b = self.geometry.sweep_bound(cell.half);
            if !(cell.c >= req) {
                return false;
            }
            if cell.c - b >= req {
                continue;
            }
            if b <= self.sweep.tolerance
                || cell.depth as usize >= MAX_BOX_DEPTH
                || checks.saturating_add(2) > self.sweep.max_checks
            {
                return false;
            }
            // Split the joint with the larger share of B: its two halves' centres.
            let j = if cell.half[0] * (l1 + l2) >= cell.half[1] * l2 { 0 } else { 1 };
            let mut h = cell.half;
            let Some(hj) = h.get_mut(j) else { return false };
            *hj *= 0.5;
            let off = *hj;
            let mut qa = cell.q;
            let mut qb = cell.q;
            if let (Some(a), Some(b)) = (qa.get_mut(j), qb.get_mut(j)) {
                *a -= off;
                *b += off;
            }
            let (ca, cb) = (self.clearance(qa), self.clearance(qb));
            *checks = checks.saturating_add(2);
            let d = cell.depth + 1;
            match stack.get_mut(n) {
                Some(slot) => *slot = Cell { q: qa, c: ca, half: h, depth: d },
                None => return false,
            }
            match stack.get_mut(n + 1) {
                Some(slot) => *slot = Cell { q: qb, c: cb, half: h, depth: d },
                None => return false,
            }
            n += 2;
        }
        true
    }
}

/// Deepest split of a stop box (2^20 cells; the check budget ends it long before).
pub const MAX_BOX_DEPTH: usize = 20;

/// The joint box that holds the arm's path under the brake until rest: `centre ± half` per
/// joint (angles in the frame of the state it was computed from).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct StopBox {
    /// Centre of the box.
    pub centre: [f32; 2],
    /// Half-widths per joint (∞: not certifiable).
    pub half: [f32; 2],
}

impl StopBox {
    /// True when `self` lies inside `outer` (angles compared modulo 2π), up to `tol` rad.
    pub fn inside(&self, outer: &StopBox, tol: f32) -> bool {
        (0..2).all(|j| {
            let (Some(c), Some(co), Some(h), Some(ho)) =
                (self.centre.get(j), outer.centre.get(j), self.half.get(j), outer.half.get(j))
            else {
                return false;
            };
            libm::fabsf(angle_diff(*c, *co)) + h <= *ho + tol
        })
    }
}

/// a − b reduced into [−π, π].
#[inline]
pub(crate) fn angle_diff(a: f32, b: f32) -> f32 {
    crate::arm::reduce_angle(a - b)
}

/// The stop box of `s`: how far each joint may travel under the brake, per direction.
///
/// Each joint may travel its stop length L either way (the brake may overshoot through
/// zero). Joint 2's soft limit is treated explicitly: beyond the limit by p, the limit's
/// spring (stiffness K) holds energy that can give the joint a speed of up to √(v² + K·p²),
/// so L is taken from that speed; and a motion that reaches the limit may bounce off it,
/// with the held brake torque (computed before the bounce) pushing the same way for the
/// rest of that period: the speed after it is at most v + T·dt·min(1, g·v), and the joint
/// may then travel that speed's stop length inward from the limit. Every bound shrinks as
/// the brake slows the arm, so the box of a later state lies inside an earlier one's.
pub fn stop_box(bounds: &PlantBounds, brake_gain: f32, s: &ArmState) -> StopBox {
    let q2 = s.q[1];
    let (lo, hi) = limit_aware_stop(bounds, brake_gain, q2, q2, s.qd);
    let l1 = lo[0];
    StopBox { centre: [s.q[0], q2 + 0.5 * (hi[1] - lo[1])], half: [l1, 0.5 * (hi[1] + lo[1])] }
}

/// Travel bounds from a joint-2 position anywhere in `[q2_a, q2_b]` with speeds up to `qd`:
/// `(back, forward)` per joint, where joint 2 may reach `[min(q2) − back[1], max(q2) +
/// forward[1]]` and joint 1 `± back[0]` (= forward[0]).
pub(crate) fn limit_aware_stop(
    bounds: &PlantBounds,
    brake_gain: f32,
    q2_a: f32,
    q2_b: f32,
    qd: [f32; 2],
) -> ([f32; 2], [f32; 2]) {
    let lim = bounds.q2_limit();
    let (lo2, hi2) = if q2_a < q2_b { (q2_a, q2_b) } else { (q2_b, q2_a) };
    let far = if libm::fabsf(lo2) > libm::fabsf(hi2) { libm::fabsf(lo2) } else { libm::fabsf(hi2) };
    let pen = far - lim;
    let v2 = if pen > 0.0 {
        crate::lanes::sqrtf(qd[1] * qd[1] + bounds.limit_stiffness_bound() * pen * pen)
    } else {
        libm::fabsf(qd[1])
    };
    let l = bounds.stop_length([qd[0], v2], brake_gain);
    let (mut back, mut fwd) = (l, l);
    if !(l[0].is_finite() && l[1].is_finite()) {
        return ([f32::INFINITY; 2], [f32::INFINITY; 2]);
    }
    let reaches_hi = hi2 + l[1] >= lim;
    let reaches_lo = lo2 - l[1] <= -lim;
    if reaches_hi || reaches_lo {
        let m = if brake_gain * v2 < 1.0 { brake_gain * v2 } else { 1.0 };
        let vb = v2 + bounds.torque_accel_bound() * bounds.dt() * m;
        let lb = bounds.stop_length([qd[0], vb], brake_gain)[1];
        if !lb.is_finite() {
            return ([f32::INFINITY; 2], [f32::INFINITY; 2]);
        }
        // Bounced off +lim: back down to lim − lb at least; off −lim: up to −lim + lb.
        if reaches_hi {
            let inner = lo2 - (lim - lb);
            if inner > back[1] {
                back[1] = inner;
            }
        }
        if reaches_lo {
            let inner = (-lim + lb) - hi2;
            if inner > fwd[1] {
                fwd[1] = inner;
            }
        }
    }
    (back, fwd)
}

#[inline]
fn max_f(a: f32, b: f32) -> f32 {
    if a > b || b.is_nan() { a } else { b }
}
