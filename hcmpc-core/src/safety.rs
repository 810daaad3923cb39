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
//! checks is spent (rejected). So the filter rejects every trajectory whose swept clearance
//! is < δ and, given the checks it needs, accepts every one whose swept clearance is
//! ≥ δ + tol (a spent budget refuses: fewer plans, never a weaker certificate); in between it may do
//! either (with a per-step layer, the margin for acceptance also includes the change
//! |δ_i − δ_{i−1}| across the last bisected interval). Nothing is ever accepted on a NaN.
//!
//! With [`SweepConfig::second_order`] a piece (or stop-box cell) the Lipschitz bound leaves
//! open is tried with a bound of second order before it is split: each link–obstacle distance
//! is convex in the obstacle's position in the link's frame, so one evaluation of every such
//! distance and its joint-space gradient at the piece's ends bounds the clearance below by two
//! parabolas whose error shrinks with the square of the piece (the derivation is with
//! `Jet`, below). Every such evaluation counts as a check; the piece is then split where that
//! bound is smallest (within its middle half), so a motion that dips below the requirement
//! meets a failing sample early. The same guarantees hold; a piece is still rejected only when
//! both bounds fail at the resolution, at the depth limit, or out of checks.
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

use crate::arm::{ArmGeometry, ArmState, Obstacle, Point, Trig, min_nan, reduced_pose, segment_closest};
use crate::error::ConfigError;
use crate::plant::{Law, PlantBounds};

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
    /// Also try the bound of second order (see [`SweepConfig::ROUND`]) on a motion piece or
    /// a stop-box cell the Lipschitz bound leaves open, for scenes of at most
    /// [`MAX_JET_OBSTACLES`] obstacles: near the layer it certifies with a few checks what
    /// bisection needs dozens for (with a budget of only a few checks it may certify less:
    /// a motion's first try costs two), so decisions differ from the first-order filter's.
    /// Off in [`DEFAULT`](Self::DEFAULT) and [`DEPLOYED`](Self::DEPLOYED).
    pub second_order: bool,
}

impl SweepConfig {
    /// 1 mm resolution, at most 256 extra checks per trajectory.
    pub const DEFAULT: Self = Self { tolerance: 1e-3, max_checks: 256, second_order: false };
    /// The deployed mode's (`Supervisor`): 1 mm, at most 32 extra checks per trajectory, so
    /// that a step's filter work stays within the period however close the candidates run
    /// to the layer: a budget of 64 candidates then costs at most 2 048 checks, about 1.2 M
    /// instructions on the Cortex-M7. (With 256, a policy whose samples all skirt the layer
    /// took 13.5 M instructions in one step, with 64 9.8 M, against the 9.6 M of 50 Hz.) A
    /// trajectory out of checks is refused: the bound costs candidates, never safety.
    pub const DEPLOYED: Self = Self { tolerance: 1e-3, max_checks: 32, second_order: false };
    /// [`DEPLOYED`](Self::DEPLOYED) with the bound of second order: for a whole round of
    /// many candidates under a step-wide check budget, where each check must settle more.
    /// Each configuration it evaluates (a distance and its gradient per link and obstacle)
    /// counts as one check.
    pub const ROUND: Self = Self { second_order: true, ..Self::DEPLOYED };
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
    /// A candidate plan is also held to [`admits_brake_tube`](Self::admits_brake_tube) of
    /// its first action ([`with_shield`](Self::with_shield)).
    shield: bool,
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
#[derive(Clone, Copy, Debug)]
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
    /// q'(u) = dq + κ(2u − 1), per joint.
    #[inline]
    fn rate(&self, u: f32) -> [f32; 2] {
        let t = 2.0 * u - 1.0;
        [self.dq[0] + t * self.kappa[0], self.dq[1] + t * self.kappa[1]]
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
        Ok(Self { geometry, obstacles, layer, sweep, slack, margin: 0.0, plant: None, shield: false })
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

    /// Holds the planners' candidates also to the plant-set shield: a plan is certified only
    /// when [`admits_brake_tube`](Self::admits_brake_tube) admits its first action from the
    /// start state (the deployed mode's `DeployConfig::shield`). Needs plant bounds.
    pub fn with_shield(mut self, on: bool) -> Self {
        self.shield = on && self.plant.is_some();
        self
    }

    /// Whether candidates are held to the plant-set shield ([`with_shield`](Self::with_shield)).
    pub fn shielded(&self) -> bool {
        self.shield
    }

    /// The rounding slack added to every requirement: [`FP_SLACK`] × max(1, extent in m).
    pub fn slack(&self) -> f32 {
        self.slack
    }

    /// The motion-check resolution and budget.
    pub fn sweep(&self) -> &SweepConfig {
        &self.sweep
    }

    /// The obstacles it keeps clear of.
    pub fn obstacles(&self) -> &'a [Obstacle] {
        self.obstacles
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

    /// [`check`](Self::check) with at most `limit` extra checks (see
    /// [`check_scored_within`](Self::check_scored_within)).
    pub(crate) fn check_within<'s, I>(&self, start: &ArmState, predicted: I, limit: u32) -> Verdict
    where
        I: IntoIterator<Item = &'s ArmState>,
    {
        self.check_scored_within(start, predicted.into_iter().map(|s| (s, self.clearance(s.q))), limit)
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
        self.admitted(s, a, checks).is_some()
    }

    /// [`admits`](Self::admits) with the certified box: the joint box that holds the arm's
    /// whole path over the period and under the brake after it, for every arm within the
    /// plant bounds (angles in `s`'s frame). The stop box of any state the period can end
    /// in lies inside it (the stop length is monotone in the speeds; see
    /// [`PlantBounds::stop_length`]), which is what lets the brake that follows be certified
    /// by containment. `None` when the box is not certified clear of the layer δ_1.
    pub fn admitted(&self, s: &ArmState, a: &crate::arm::Action, checks: &mut u32) -> Option<StopBox> {
        let p = self.plant?;
        if !(s.is_finite() && a[0].is_finite() && a[1].is_finite()) {
            return None;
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
                return None;
            };
            let (lo, hi) = (sp[0] - b, sp[1] + f);
            *c += 0.5 * (lo + hi);
            *h = 0.5 * (hi - lo);
        }
        let cc = self.clearance(centre);
        self.certify_box(centre, cc, half, self.layer.at(0) + self.margin + self.slack, checks)
            .then_some(StopBox { centre, half })
    }

    /// The plant-set shield: true when `law` for one period from `s` (an action held, or
    /// the brake), followed by the brake `clip(−gain·q̇)` every period until rest, provably
    /// keeps the arm clear of the layer δ_1, whatever the arm within the plant bounds does
    /// (no learned model is involved).
    ///
    /// The reach of the arm is followed period by period as a box of joint angles and one
    /// of speeds ([`PlantBounds::period`]), the boxes that hold each period's path certified
    /// clear like a stop box, until every speed is below [`crate::plant::REST_SPEED`] (the
    /// rest closed by the brake's contraction, as in [`PlantBounds::stop_length`]). A brake
    /// path is a thin strip along the motion, where [`admits`](Self::admits)' one box is as
    /// wide as the stop length in every joint and direction. Where a box reaches joint 2's
    /// soft limit the rest is bounded as [`stop_box`] bounds it (for the held first period,
    /// as `admits` does). The certificate is about what the arm does after `s` under the
    /// brake, so it stays true while the brake is applied: a step that applies the brake
    /// after an admitted action is certified by that action's check.
    pub fn admits_brake_tube(&self, s: &ArmState, law: Law, checks: &mut u32) -> bool {
        let Some(p) = self.plant else { return false };
        if !s.is_finite() {
            return false;
        }
        if let Law::Held(a) = law
            && !(a[0].is_finite() && a[1].is_finite())
        {
            return false;
        }
        let (b, gain) = (&p.bounds, p.brake_gain);
        let req = self.layer.at(0) + self.margin + self.slack;
        let clear = |lo: [f32; 2], hi: [f32; 2], checks: &mut u32| {
            let centre = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
            let half = [0.5 * (hi[0] - lo[0]), 0.5 * (hi[1] - lo[1])];
            let cc = self.clearance(centre);
            self.certify_box(centre, cc, half, req, checks)
        };
        let rho = b.brake_contraction(gain);
        if !(rho < 1.0) {
            return false;
        }
        let lim = b.q2_limit();
        let (mut qlo, mut qhi) = (s.q, s.q);
        let mut v = [[s.qd[0]; 2], [s.qd[1]; 2]];
        let mut law = law;
        for _ in 0..=crate::plant::MAX_BRAKE_STEPS {
            let u = [max_abs(v[0]), max_abs(v[1])];
            if !(u[0] <= b.v_max() && u[1] <= b.v_max()) {
                return false;
            }
            if matches!(law, Law::Brake(_))
                && u[0] <= crate::plant::REST_SPEED
                && u[1] <= crate::plant::REST_SPEED
            {
                let tail = b.dt() / (1.0 - rho);
                let lo = [qlo[0] - u[0] * tail, qlo[1] - u[1] * tail];
                let hi = [qhi[0] + u[0] * tail, qhi[1] + u[1] * tail];
                if !(libm::fabsf(lo[1]) < lim && libm::fabsf(hi[1]) < lim) {
                    break;
                }
                return clear(lo, hi, checks);
            }
            let per = b.period(v, law);
            let lo = [qlo[0] + per.span[0][0], qlo[1] + per.span[1][0]];
            let hi = [qhi[0] + per.span[0][1], qhi[1] + per.span[1][1]];
            if !(libm::fabsf(lo[1]) < lim && libm::fabsf(hi[1]) < lim) {
                // The limit's reaction is not in `period`: bounded as the stop box does.
                let Law::Brake(_) = law else {
                    return match law {
                        Law::Held(a) => self.admits(s, &a, checks),
                        Law::Brake(_) => false,
                    };
                };
                let (back, fwd) = limit_aware_stop(b, gain, qlo[1], qhi[1], u);
                return clear(
                    [qlo[0] - back[0], qlo[1] - back[1]],
                    [qhi[0] + fwd[0], qhi[1] + fwd[1]],
                    checks,
                );
            }
            if !clear(lo, hi, checks) {
                return false;
            }
            qlo = [qlo[0] + per.end[0][0], qlo[1] + per.end[1][0]];
            qhi = [qhi[0] + per.end[0][1], qhi[1] + per.end[1][1]];
            v = per.v;
            law = Law::Brake(gain);
        }
        // At the limit in the rest tail, or no rest within MAX_BRAKE_STEPS periods: the
        // stop box of the interval, when the brake is what moves the arm.
        let u = [max_abs(v[0]), max_abs(v[1])];
        let (back, fwd) = limit_aware_stop(b, gain, qlo[1], qhi[1], u);
        clear([qlo[0] - back[0], qlo[1] - back[1]], [qhi[0] + fwd[0], qhi[1] + fwd[1]], checks)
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
        if self.jets() {
            return self.certify_jets(m, root, checks);
        }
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
        // A box of negative (or NaN) half-widths is malformed: refused, not mirrored (the
        // bound of second order reads the half-widths with their sign).
        if !(half[0].is_finite() && half[1].is_finite() && half[0] >= 0.0 && half[1] >= 0.0) {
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
        if self.jets() {
            return self.certify_box_jets(centre, c_centre, half, req, checks);
        }
        // Cells around the reduced pose: their centres keep their low bits (see `motion`).
        let centre = reduced_pose(centre);
        let mut stack = [Cell { q: centre, c: c_centre, half, depth: 0 }; MAX_BOX_DEPTH + 2];
        let mut n = 1usize;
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
                || self.sweep.max_checks.saturating_sub(*checks) < 2
            {
                return false;
            }
            let Some((qa, qb, h)) = self.split_cell(cell.q, cell.half) else { return false };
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

// ---------------------------------------------------------------------------------------------
// The bound of second order (`SweepConfig::second_order`).
//
// In the frame of one link, an obstacle's centre p moves along a curve y as the joints move,
// and its distance to the link's segment, fixed in that frame, is a convex function D of y
// with |∇D| = 1. Convexity gives D(y) ≥ D(y₀) + ∇D(y₀)·(y − y₀), and y − y₀ is its first-order
// change plus a remainder of at most Y/2 times the squared step, Y bounding |y''| along it. So
// from one evaluation of every link–obstacle distance and its joint-space gradient (a `Jet`):
// * on a joint box c ± h: d ≥ d(c) − |∂d/∂q₁|·h₁ − |∂d/∂q₂|·h₂ − Y/2 (the Lipschitz bound
//   charges every point the arm's largest speed instead of the rate towards the obstacle);
// * on a motion piece [u_a, u_b], from both ends: d ≥ d_a + d'_a·(u − u_a) − Y/2·(u − u_a)²
//   and d ≥ d_b − d'_b·(u_b − u) − Y/2·(u_b − u)²; the larger of the two parabolas is smallest
//   at an end or where they cross (their difference is linear in u).
// The error of either bound shrinks with the square of the piece, the Lipschitz bound's with
// its width: near the layer it settles with a few evaluations what bisection needs dozens for.
// Y per pair, with joint rates |q'| ≤ r, accelerations |q''| ≤ a along the curve (r = h and
// a = 0 across a box, along the line through it), φ = q₁ + q₂ and the elbow e at l₁:
// link 1, y = R(−q₁)p: |y''| ≤ (a₁ + r₁²)|p|;
// link 2, y = R(−φ)(p − e) = R(−φ)p − l₁R(−q₂)x̂: |y''| ≤ (a_φ + r_φ²)|p| + l₁(a₂ + r₂²).
// Rounding: the distances' is the filter's slack; a gradient's relative error is about
// ε·extent/d (the direction p − x is a difference of coordinates of the scene's size), so
// the allowance charges ε·extent/d_min of the piece's Lipschitz bound, plus 1e-5 of it and
// of the curvature term for the products and sums.

/// Most obstacles [`SweepConfig::second_order`] serves (two link–obstacle pairs each); with
/// more, the filter keeps the Lipschitz bound alone.
pub const MAX_JET_OBSTACLES: usize = 2;
const JET_PAIRS: usize = 2 * MAX_JET_OBSTACLES;

/// Every link–obstacle distance at one configuration and its joint-space gradient: pair 2k
/// is link 1 and obstacle k, 2k + 1 link 2.
#[derive(Clone, Copy)]
struct Jet {
    d: [f32; JET_PAIRS],
    g: [[f32; 2]; JET_PAIRS],
}

impl Jet {
    const NONE: Self = Self { d: [f32::NAN; JET_PAIRS], g: [[f32::NAN; 2]; JET_PAIRS] };
}

/// A motion piece and, once the Lipschitz bound has left it (or its parent) open, the jets of
/// its ends.
#[derive(Clone, Copy)]
struct JetInterval {
    iv: Interval,
    ends: Option<(Jet, Jet)>,
}

/// A stop-box cell and its centre's jet.
#[derive(Clone, Copy)]
struct JetCell {
    q: [f32; 2],
    c: f32,
    half: [f32; 2],
    depth: u8,
    jet: Option<Jet>,
}

impl<'a> SafetyFilter<'a> {
    #[inline]
    fn jets(&self) -> bool {
        self.sweep.second_order && self.obstacles.len() <= MAX_JET_OBSTACLES
    }

    /// The clearance of `q` ([`clearance`](Self::clearance): the same bits) and its jet.
    fn jet(&self, q: [f32; 2]) -> (f32, Jet) {
        let (elbow, tip) = self.geometry.kinematics_from(crate::arm::trig(q));
        let mut jet = Jet::NONE;
        let mut best = f32::INFINITY;
        // −∇d·(∂x/∂q): turning q₁ moves a point x of the arm by J·x, q₂ a point of link 2 by
        // J·(x − e) (J a quarter turn), and d = |p − x| falls by their part along p − x.
        let rate = |v: Point, x: Point, d: f32| -(v[1] * x[0] - v[0] * x[1]) / d;
        for (k, o) in self.obstacles.iter().enumerate() {
            let p = o.centre();
            let (d1, t1, v1) = segment_closest([0.0, 0.0], elbow, p);
            let (d2, t2, v2) = segment_closest(elbow, tip, p);
            best = min_nan(best, min_nan(d1, d2) - o.radius() - self.geometry.radius());
            let x1 = [t1 * elbow[0], t1 * elbow[1]];
            let r2 = [t2 * (tip[0] - elbow[0]), t2 * (tip[1] - elbow[1])];
            let x2 = [elbow[0] + r2[0], elbow[1] + r2[1]];
            let pairs = [(d1, [rate(v1, x1, d1), 0.0]), (d2, [rate(v2, x2, d2), rate(v2, r2, d2)])];
            for (i, (d, g)) in pairs.into_iter().enumerate() {
                if let (Some(jd), Some(jg)) = (jet.d.get_mut(2 * k + i), jet.g.get_mut(2 * k + i)) {
                    (*jd, *jg) = (d, g);
                }
            }
        }
        (if q[0].is_finite() && q[1].is_finite() { best } else { f32::NAN }, jet)
    }

    /// |y''| per link (see above) for joint rates `r`, accelerations `a`, obstacle `pn` from
    /// the shoulder.
    #[inline]
    fn curvature(&self, r: [f32; 2], a: [f32; 2], pn: f32) -> [f32; 2] {
        let l1 = self.geometry.l1();
        let (rp, ap) = (r[0] + r[1], a[0] + a[1]);
        [(a[0] + r[0] * r[0]) * pn, (ap + rp * rp) * pn + l1 * (a[1] + r[1] * r[1])]
    }

    /// The allowance for f32 rounding in a bound of second order (see above): `b` the
    /// Lipschitz bound of the piece or cell, `y` its curvature term, `dmin` the smallest
    /// link–obstacle distance its jets saw (0 or NaN: nothing is certified on it).
    #[inline]
    fn rounding(&self, b: f32, y: f32, dmin: f32) -> f32 {
        let extent = self.slack * (1.0 / FP_SLACK);
        4.0 * f32::EPSILON * extent / dmin * b + 1e-5 * (b + y)
    }

    /// The lower bound of second order of the clearance on the box `half` around a jet's
    /// configuration.
    fn cell_lower(&self, jet: &Jet, half: [f32; 2]) -> f32 {
        let mut best = f32::INFINITY;
        let (mut ymax, mut dmin) = (0.0f32, f32::INFINITY);
        for (k, o) in self.obstacles.iter().enumerate() {
            let p = o.centre();
            let y = self.curvature(half, [0.0; 2], crate::lanes::sqrtf(p[0] * p[0] + p[1] * p[1]));
            for (i, yi) in y.into_iter().enumerate() {
                let (Some(&d), Some(&g)) = (jet.d.get(2 * k + i), jet.g.get(2 * k + i)) else {
                    return f32::NAN;
                };
                let lo = d - libm::fabsf(g[0]) * half[0] - libm::fabsf(g[1]) * half[1] - 0.5 * yi;
                best = min_nan(best, lo - o.radius() - self.geometry.radius());
                ymax = max_f(ymax, yi);
                dmin = min_nan(dmin, d);
            }
        }
        best - self.rounding(self.geometry.sweep_bound(half), ymax, dmin)
    }

    /// The lower bound of second order of the clearance along the motion's curve over the
    /// piece, from its ends' jets, and the `u` where the bound is smallest. `b` is the piece's
    /// Lipschitz bound (it bounds |d'|·w, so it scales the rounding allowance).
    fn piece_lower(&self, m: &Motion, iv: &Interval, ends: &(Jet, Jet), b: f32) -> (f32, f32) {
        let (ja, jb) = ends;
        let (va, vb) = (m.rate(iv.ua), m.rate(iv.ub));
        let w = iv.ub - iv.ua;
        // q' is linear in u (largest at an end), q'' = 2κ.
        let r =
            [max_f(libm::fabsf(va[0]), libm::fabsf(vb[0])), max_f(libm::fabsf(va[1]), libm::fabsf(vb[1]))];
        let a = [2.0 * libm::fabsf(m.kappa[0]), 2.0 * libm::fabsf(m.kappa[1])];
        let mut best = (f32::INFINITY, 0.5 * w);
        let (mut ymax, mut dmin) = (0.0f32, f32::INFINITY);
        for (k, o) in self.obstacles.iter().enumerate() {
            let p = o.centre();
            let y = self.curvature(r, a, crate::lanes::sqrtf(p[0] * p[0] + p[1] * p[1]));
            for (i, yi) in y.into_iter().enumerate() {
                let j = 2 * k + i;
                let (Some(&da), Some(&ga), Some(&db), Some(&gb)) =
                    (ja.d.get(j), ja.g.get(j), jb.d.get(j), jb.g.get(j))
                else {
                    return (f32::NAN, iv.ua + 0.5 * w);
                };
                dmin = min_nan(dmin, min_nan(da, db));
                let sa = ga[0] * va[0] + ga[1] * va[1];
                let sb = gb[0] * vb[0] + gb[1] * vb[1];
                let (lo, at) = parabola_lower((da, sa), (db, sb), yi, w);
                let c = lo - o.radius() - self.geometry.radius();
                if !(c >= best.0) {
                    // Smaller, or NaN (which stays: nothing is certified on it).
                    best = (c, at);
                }
                if best.0.is_nan() {
                    return (f32::NAN, iv.ua + 0.5 * w);
                }
                ymax = max_f(ymax, yi);
            }
        }
        (best.0 - self.rounding(b, ymax * w * w, dmin), iv.ua + best.1)
    }

    /// [`certify`](Self::certify) with the bound of second order beside the Lipschitz one.
    fn certify_jets(&self, m: &Motion, root: Interval, checks: &mut u32) -> bool {
        // Depth-first: at most one pending sibling per level (see `certify`); the pending ones
        // in a stack that costs nothing until a piece is split.
        let mut pending: heapless::Vec<JetInterval, { MAX_DEPTH + 2 }> = heapless::Vec::new();
        let mut cur = JetInterval { iv: root, ends: None };
        loop {
            match self.piece_jets(m, &cur, checks) {
                Some(None) => match pending.pop() {
                    Some(next) => cur = next,
                    None => return true,
                },
                Some(Some((upper, lower))) => {
                    if pending.push(upper).is_err() {
                        return false;
                    }
                    cur = lower;
                }
                None => return false,
            }
        }
    }

    /// One piece of [`certify_jets`](Self::certify_jets): `Some(None)` certified, `None`
    /// rejected, else its upper and lower parts, split where the bound of second order is
    /// smallest (within the middle half), so that a motion that does dip below the
    /// requirement is found at once.
    fn piece_jets(
        &self,
        m: &Motion,
        cur: &JetInterval,
        checks: &mut u32,
    ) -> Option<Option<(JetInterval, JetInterval)>> {
        let iv = &cur.iv;
        let b = self.geometry.sweep_bound(m.length(iv.ua, iv.ub));
        let lower = min_nan(min_nan(iv.ca, iv.cb), 0.5 * (iv.ca + iv.cb - b));
        let req = if iv.ra > iv.rb { iv.ra } else { iv.rb };
        let need = req + m.margin_on(iv.ua, iv.ub);
        if lower >= need {
            return Some(None);
        }
        if !(lower.is_finite() && iv.ca >= iv.ra + m.margin_at(iv.ua) && iv.cb >= iv.rb + m.margin_at(iv.ub))
        {
            return None;
        }
        // The ends' jets, once per piece the Lipschitz bound leaves open (a root's: its
        // samples'; a half's come from its parent). Evaluated whatever the budget, which only
        // cuts the sequence short: so a larger budget or a lower requirement (the re-check of
        // a plan's remainder) never refuses what this accepted.
        let (ja, jb) = match cur.ends {
            Some(e) => e,
            None => {
                if self.sweep.max_checks.saturating_sub(*checks) < 2 {
                    return None;
                }
                *checks = checks.saturating_add(2);
                (self.jet(m.at(iv.ua)).1, self.jet(m.at(iv.ub)).1)
            }
        };
        let (so, at) = self.piece_lower(m, iv, &(ja, jb), b);
        if so >= need {
            return Some(None);
        }
        if 0.5 * b <= self.sweep.tolerance
            || iv.depth as usize >= MAX_DEPTH
            || *checks >= self.sweep.max_checks
        {
            return None;
        }
        // Split where the bound is smallest, within the piece's middle half (a NaN `at`
        // keeps the midpoint): a motion that dips below the requirement is found there.
        let q = 0.25 * (iv.ub - iv.ua);
        let um = if at >= iv.ua + q && at <= iv.ub - q {
            at
        } else if at > iv.ub - q {
            iv.ub - q
        } else if at < iv.ua + q {
            iv.ua + q
        } else {
            0.5 * (iv.ua + iv.ub)
        };
        let qm = m.at(um);
        // The requirement is linear along the motion (exactly itself when constant).
        // As a weighted sum: monotone in both ends (the re-check of a plan asks less of each).
        let rm = if iv.ra == iv.rb {
            iv.ra
        } else {
            let f = (um - iv.ua) / (iv.ub - iv.ua);
            iv.ra * (1.0 - f) + iv.rb * f
        };
        let (cm, jm) = self.jet(qm);
        *checks = checks.saturating_add(1);
        if !(cm >= rm + m.margin_at(um)) {
            return None;
        }
        let d = iv.depth + 1;
        Some(Some((
            JetInterval { iv: Interval { ua: um, ca: cm, ra: rm, depth: d, ..*iv }, ends: Some((jm, jb)) },
            JetInterval { iv: Interval { ub: um, cb: cm, rb: rm, depth: d, ..*iv }, ends: Some((ja, jm)) },
        )))
    }

    /// [`certify_box`](Self::certify_box)'s cells with the bound of second order beside the
    /// Lipschitz one (the whole box's first-order test has failed; the centre passed).
    fn certify_box_jets(
        &self,
        centre: [f32; 2],
        c_centre: f32,
        half: [f32; 2],
        req: f32,
        checks: &mut u32,
    ) -> bool {
        let mut pending: heapless::Vec<JetCell, { MAX_BOX_DEPTH + 2 }> = heapless::Vec::new();
        let mut cell = JetCell { q: reduced_pose(centre), c: c_centre, half, depth: 0, jet: None };
        loop {
            let b = self.geometry.sweep_bound(cell.half);
            if !(cell.c >= req) {
                return false;
            }
            let settled = cell.c - b >= req || {
                // The centre's jet (the root's, once; a half's came with its clearance),
                // whatever the budget, which only cuts the sequence short (see `piece_jets`).
                let jet = match cell.jet {
                    Some(j) => j,
                    None => {
                        if self.sweep.max_checks.saturating_sub(*checks) < 1 {
                            return false;
                        }
                        *checks = checks.saturating_add(1);
                        self.jet(cell.q).1
                    }
                };
                self.cell_lower(&jet, cell.half) >= req
            };
            if settled {
                match pending.pop() {
                    Some(next) => cell = next,
                    None => return true,
                }
                continue;
            }
            if b <= self.sweep.tolerance
                || cell.depth as usize >= MAX_BOX_DEPTH
                || self.sweep.max_checks.saturating_sub(*checks) < 2
            {
                return false;
            }
            let Some((qa, qb, h)) = self.split_cell(cell.q, cell.half) else { return false };
            let ((ca, ja), (cb, jb)) = (self.jet(qa), self.jet(qb));
            *checks = checks.saturating_add(2);
            let d = cell.depth + 1;
            if pending.push(JetCell { q: qb, c: cb, half: h, depth: d, jet: Some(jb) }).is_err() {
                return false;
            }
            cell = JetCell { q: qa, c: ca, half: h, depth: d, jet: Some(ja) };
        }
    }
}

/// min over s in [0, w] of max(T_a(s), T_b(s)), T_a = d_a + s_a·s − y/2·s² and
/// T_b = d_b − s_b·(w − s) − y/2·(w − s)², and the s where it is: an end's value or the
/// crossing's (T_a − T_b is linear, so each side of the crossing has one concave parabola,
/// smallest at that side's ends). NaN in, NaN out.
#[inline]
fn parabola_lower(a: (f32, f32), b: (f32, f32), y: f32, w: f32) -> (f32, f32) {
    let ((da, sa), (db, sb)) = (a, b);
    if !(da.is_finite() && sa.is_finite() && db.is_finite() && sb.is_finite()) {
        return (f32::NAN, 0.5 * w);
    }
    let mut lo = if da < db { (da, 0.0) } else { (db, w) };
    let den = sb - sa + y * w;
    if den != 0.0 {
        let s = (da - db + sb * w + 0.5 * y * w * w) / den;
        if s > 0.0 && s < w {
            let t = da + sa * s - 0.5 * y * s * s;
            if !(t >= lo.0) {
                lo = (t, s);
            }
        }
    }
    lo
}

impl SafetyFilter<'_> {
    /// A box cell `q ± half` split in two across the joint with the larger share of its
    /// Lipschitz bound: the halves' centres and half-widths.
    #[inline]
    fn split_cell(&self, q: [f32; 2], half: [f32; 2]) -> Option<([f32; 2], [f32; 2], [f32; 2])> {
        let (l1, l2) = (self.geometry.l1(), self.geometry.l2());
        let j = if half[0] * (l1 + l2) >= half[1] * l2 { 0 } else { 1 };
        let mut h = half;
        let hj = h.get_mut(j)?;
        *hj *= 0.5;
        let off = *hj;
        let (mut qa, mut qb) = (q, q);
        let (a, b) = (qa.get_mut(j)?, qb.get_mut(j)?);
        *a -= off;
        *b += off;
        Some((qa, qb, h))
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

/// The largest magnitude in `[lo, hi]` (NaN: ∞).
#[inline]
fn max_abs(i: [f32; 2]) -> f32 {
    let (a, b) = (libm::fabsf(i[0]), libm::fabsf(i[1]));
    if a.is_nan() || b.is_nan() {
        f32::INFINITY
    } else if a > b {
        a
    } else {
        b
    }
}

#[inline]
fn max_f(a: f32, b: f32) -> f32 {
    if a > b || b.is_nan() { a } else { b }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::rng::{ControlRng, Rng, SeedableRng};

    fn u(r: &mut ControlRng, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * ((r.next_u32() >> 8) as f32 / 16_777_216.0)
    }

    /// Scenes of one or two obstacles near the arm's reach.
    fn scene(r: &mut ControlRng) -> ([Obstacle; 2], usize) {
        let mut o = || Obstacle::new([u(r, -0.25, 0.25), u(r, -0.25, 0.25)], u(r, 0.0, 0.05)).unwrap();
        let obs = [o(), o()];
        (obs, 1 + (r.next_u32() % 2) as usize)
    }

    fn filter(obs: &[Obstacle]) -> SafetyFilter<'_> {
        SafetyFilter::new(ArmGeometry::REACHER, obs, BoundaryLayer::NONE, SweepConfig::ROUND).unwrap()
    }

    #[test]
    fn a_jets_clearance_is_the_filters_bit_for_bit() {
        let mut r = ControlRng::seed_from_u64(1);
        for _ in 0..20_000 {
            let (obs, n) = scene(&mut r);
            let f = filter(&obs[..n]);
            let q = [u(&mut r, -40.0, 40.0), u(&mut r, -3.0, 3.0)];
            assert_eq!(f.jet(q).0.to_bits(), f.clearance(q).to_bits(), "{q:?}");
        }
        let obs = [Obstacle::new([0.1, 0.1], 0.02).unwrap()];
        assert!(filter(&obs).jet([f32::NAN, 0.0]).0.is_nan());
    }

    #[test]
    fn a_jets_gradient_is_the_distances() {
        let mut r = ControlRng::seed_from_u64(2);
        let mut worst = 0.0f64;
        for _ in 0..20_000 {
            let (obs, n) = scene(&mut r);
            let f = filter(&obs[..n]);
            let q = [u(&mut r, -3.0, 3.0), u(&mut r, -3.0, 3.0)];
            let j = f.jet(q).1;
            for i in 0..2 * n {
                // Away from the segment and from where the closest point jumps ends.
                if !(j.d[i] > 0.01) {
                    continue;
                }
                for k in 0..2 {
                    let h = 1e-3f32;
                    let (mut a, mut b) = (q, q);
                    a[k] -= h;
                    b[k] += h;
                    let (da, db) = (f.jet(a).1.d[i] as f64, f.jet(b).1.d[i] as f64);
                    let fd = (db - da) / (2.0 * h as f64);
                    worst = worst.max((fd - j.g[i][k] as f64).abs());
                }
            }
        }
        // Central differences of step 1e-3 rad: curvature terms of a few 1e-4 m/rad.
        assert!(worst < 2e-3, "gradient off by {worst}");
    }

    /// A stop box of negative half-widths is refused, not mirrored: the bound of second
    /// order reads them with their sign (before this was refused, 622 of 2 135 such boxes that
    /// are not clear over ±|half| were accepted).
    #[test]
    fn a_box_of_negative_half_widths_is_refused() {
        let mut r = ControlRng::seed_from_u64(4);
        for _ in 0..2_000 {
            let (obs, n) = scene(&mut r);
            for sweep in [SweepConfig::DEFAULT, SweepConfig::ROUND] {
                let f =
                    SafetyFilter::new(ArmGeometry::REACHER, &obs[..n], BoundaryLayer::NONE, sweep).unwrap();
                let centre = [u(&mut r, -3.0, 3.0), u(&mut r, -3.0, 3.0)];
                let half = [-u(&mut r, 0.0, 0.3), u(&mut r, -0.3, 0.3)];
                let (b1, b2) = (StopBox { centre, half }, StopBox { centre, half: [half[1], half[0]] });
                assert!(!f.box_is_clear(&b1, &mut 0) && !f.box_is_clear(&b2, &mut 0), "{centre:?} {half:?}");
            }
        }
    }

    /// Motions that graze an obstacle: its radius is chosen from the exact f64 distance
    /// of its centre to the arm along the joint-space line (dense samples, then a zoom), so
    /// that the motion's clearance is δ ± (1e-9 … 1e-3) m. Every accepted one keeps δ up to
    /// the slack, and most of those clear by more than the tolerance are accepted.
    #[test]
    fn grazing_motions_accepted_are_clear_in_f64() {
        fn seg(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> f64 {
            let (ab, ap) = ([b[0] - a[0], b[1] - a[1]], [p[0] - a[0], p[1] - a[1]]);
            let l = ab[0] * ab[0] + ab[1] * ab[1];
            let t = if l > 0.0 { ((ap[0] * ab[0] + ap[1] * ab[1]) / l).clamp(0.0, 1.0) } else { 0.0 };
            ((ap[0] - t * ab[0]).powi(2) + (ap[1] - t * ab[1]).powi(2)).sqrt()
        }
        let g = ArmGeometry::REACHER;
        let (l1, l2, cap) = (g.l1() as f64, g.l2() as f64, g.radius() as f64);
        let mut r = ControlRng::seed_from_u64(5);
        let (mut accepted, mut tight, mut clear_by_tol, mut clear_accepted) = (0, 0, 0, 0);
        for case in 0..3_000 {
            let delta = u(&mut r, 0.0, 0.01);
            let qa = [u(&mut r, -3.0, 3.0), u(&mut r, -2.5, 2.5)];
            let qb = [qa[0] + u(&mut r, -0.4, 0.4), qa[1] + u(&mut r, -0.4, 0.4)];
            let c = [u(&mut r, -0.25, 0.25), u(&mut r, -0.25, 0.25)];
            let p = [c[0] as f64, c[1] as f64];
            // The exact distance of the centre to the arm along the motion.
            let dist = |t: f64| {
                let q =
                    [qa[0] as f64 + t * (qb[0] - qa[0]) as f64, qa[1] as f64 + t * (qb[1] - qa[1]) as f64];
                let e = [l1 * q[0].cos(), l1 * q[0].sin()];
                let tip = [e[0] + l2 * (q[0] + q[1]).cos(), e[1] + l2 * (q[0] + q[1]).sin()];
                seg([0.0; 2], e, p).min(seg(e, tip, p))
            };
            let n = 4_000;
            let (mut m, mut at) = (f64::INFINITY, 0.0);
            for k in 0..=n {
                let t = k as f64 / n as f64;
                if dist(t) < m {
                    (m, at) = (dist(t), t);
                }
            }
            for k in 0..=400 {
                m = m.min(dist((at + (k as f64 / 200.0 - 1.0) / n as f64).clamp(0.0, 1.0)));
            }
            let eps = 10f64.powf(u(&mut r, -9.0, -3.0) as f64) * if case % 2 == 0 { 1.0 } else { -1.0 };
            let rad = (m - cap - delta as f64 - eps) as f32;
            let Ok(o) = Obstacle::new(c, rad) else { continue };
            let obs = [o];
            let min = m - rad as f64 - cap;
            let start = ArmState { q: qa, qd: [0.0; 2] };
            let f = SafetyFilter::new(
                g,
                &obs,
                BoundaryLayer::new(delta).unwrap(),
                SweepConfig { max_checks: 1 << 20, ..SweepConfig::ROUND },
            )
            .unwrap();
            if !(f.clearance(qa) >= delta + f.slack()) {
                continue;
            }
            let safe = f.check(&start, &[ArmState { q: qb, qd: [0.0; 2] }]).safe;
            if safe {
                accepted += 1;
                tight += u32::from(min < delta as f64 + 1e-5);
                assert!(min >= delta as f64 - f.slack() as f64, "case {case}: accepted at {min} < δ {delta}");
            }
            if min >= delta as f64 + 1.1e-3 {
                clear_by_tol += 1;
                clear_accepted += u32::from(safe);
            }
        }
        assert!(accepted > 300 && tight > 30, "fixture: {accepted} accepted, {tight} within 0.01 mm of δ");
        assert_eq!(clear_accepted, clear_by_tol, "clear by the tolerance but refused");
    }

    /// The box bound against a dense grid of the box, and the motion bound against dense
    /// samples of the curve: never above the clearance they bound.
    #[test]
    fn the_second_order_bounds_are_lower_bounds() {
        let mut r = ControlRng::seed_from_u64(3);
        let (mut boxes, mut pieces, mut tight) = (0, 0, 0);
        for _ in 0..4_000 {
            let (obs, n) = scene(&mut r);
            let f = filter(&obs[..n]);
            let c = [u(&mut r, -3.0, 3.0), u(&mut r, -3.0, 3.0)];
            let half = [u(&mut r, 0.0, 0.3), u(&mut r, 0.0, 0.3)];
            let lo = f.cell_lower(&f.jet(c).1, half);
            let mut min = f32::INFINITY;
            for a in 0..=40 {
                for b in 0..=40 {
                    let q =
                        [c[0] + half[0] * (a as f32 / 20.0 - 1.0), c[1] + half[1] * (b as f32 / 20.0 - 1.0)];
                    min = min.min(f.clearance(q));
                }
            }
            assert!(lo <= min + 1e-6, "box {c:?} ± {half:?}: bound {lo} > {min}");
            boxes += 1;
            // A motion with curvature, and a piece of it.
            let qa = c;
            let dq = [u(&mut r, -0.6, 0.6), u(&mut r, -0.6, 0.6)];
            let kappa = [u(&mut r, -0.1, 0.1), u(&mut r, -0.1, 0.1)];
            let m = Motion { qa, dq, kappa, margin: 0.0 };
            let (ua, ub) = {
                let (x, y) = (u(&mut r, 0.0, 1.0), u(&mut r, 0.0, 1.0));
                if x < y { (x, y) } else { (y, x) }
            };
            if ub - ua < 1e-3 {
                continue;
            }
            let iv = Interval { ua, ca: 0.0, ra: 0.0, ub, cb: 0.0, rb: 0.0, depth: 0 };
            let b = f.geometry.sweep_bound(m.length(ua, ub));
            let (lo, at) = f.piece_lower(&m, &iv, &(f.jet(m.at(ua)).1, f.jet(m.at(ub)).1), b);
            let mut min = f32::INFINITY;
            for i in 0..=2000 {
                min = min.min(f.clearance(m.at(ua + (ub - ua) * i as f32 / 2000.0)));
            }
            assert!(lo <= min + 1e-6, "motion {m:?} on [{ua}, {ub}]: bound {lo} > {min}");
            assert!((ua..=ub).contains(&at) || lo.is_nan());
            tight += u32::from(min - lo < 0.1 * b);
            pieces += 1;
        }
        // And it is tight where it matters: mostly far closer than the Lipschitz bound.
        assert!(boxes == 4_000 && pieces > 3_000 && tight > pieces / 2, "{boxes} {pieces} {tight}");
    }
}

#[cfg(test)]
mod brake_tube_tests {
    use super::*;
    use crate::rng::{ControlRng, Rng, SeedableRng};

    fn u(r: &mut ControlRng, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * ((r.next_u32() >> 8) as f32 / 16_777_216.0)
    }

    /// The decoupled arm the bounds describe, at one corner (T·kt, D·kd per joint),
    /// integrated finely over one period under `law`: (path min, path max, end, end speed).
    fn simulate(b: &PlantBounds, v0: f32, j: usize, law: Law, kt: f32, kd: f32) -> (f32, f32, f32, f32) {
        let (t, d) = (b.torque_accel()[j] * kt, b.damping()[j] * kd);
        let a = match law {
            Law::Held(a) => a[j].clamp(-1.0, 1.0),
            Law::Brake(g) => (-g * v0).clamp(-1.0, 1.0),
        };
        let n = 2000;
        let h = b.dt() / n as f32;
        let (mut q, mut v, mut lo, mut hi) = (0.0f32, v0, 0.0f32, 0.0f32);
        for _ in 0..n {
            let acc = t * a - d * v;
            q += v * h + 0.5 * acc * h * h;
            v += acc * h;
            lo = lo.min(q);
            hi = hi.max(q);
        }
        (lo, hi, q, v)
    }

    /// Every corner arm started anywhere in the speed interval ends inside what `period`
    /// says, held action or brake, on both joints.
    #[test]
    fn one_period_holds_every_corner_arm() {
        let b = PlantBounds::REACHER;
        let mut r = ControlRng::seed_from_u64(7);
        let slack = 1e-5;
        for _ in 0..3000 {
            let c = [u(&mut r, -20.0, 20.0), u(&mut r, -20.0, 20.0)];
            let w = [u(&mut r, 0.0, 3.0), u(&mut r, 0.0, 3.0)];
            let v = [[c[0] - w[0], c[0] + w[0]], [c[1] - w[1], c[1] + w[1]]];
            let law = if r.next_u32() & 1 == 0 {
                Law::Held([u(&mut r, -1.0, 1.0), u(&mut r, -1.0, 1.0)])
            } else {
                Law::Brake(0.25)
            };
            let p = b.period(v, law);
            for j in 0..2 {
                for k in 0..=4 {
                    let v0 = v[j][0] + (v[j][1] - v[j][0]) * k as f32 / 4.0;
                    for (kt, kd) in [(0.75, 0.75), (0.75, 1.25), (1.25, 0.75), (1.25, 1.25), (1.0, 1.0)] {
                        let (lo, hi, end, ve) = simulate(&b, v0, j, law, kt, kd);
                        assert!(
                            lo >= p.span[j][0] - slack && hi <= p.span[j][1] + slack,
                            "{v:?} {law:?} {j}: path"
                        );
                        assert!(
                            end >= p.end[j][0] - slack && end <= p.end[j][1] + slack,
                            "{v:?} {law:?} {j}: end"
                        );
                        assert!(ve >= p.v[j][0] - 1e-3 && ve <= p.v[j][1] + 1e-3, "{v:?} {law:?} {j}: speed");
                    }
                }
            }
        }
    }

    fn reacher_filter(obs: &[Obstacle]) -> SafetyFilter<'_> {
        SafetyFilter::new(
            ArmGeometry::REACHER,
            obs,
            BoundaryLayer::new(0.003).unwrap(),
            SweepConfig::DEPLOYED,
        )
        .unwrap()
        .with_plant(PlantBounds::REACHER, 0.25)
        .unwrap()
    }

    /// The tube admits what stops clear and refuses what cannot; where both admit, it is the
    /// finer certificate: it admits every state `admits`' single box admits, and more.
    #[test]
    fn the_brake_tube_admits_what_stops_clear_and_is_finer_than_one_box() {
        let obs = [Obstacle::new([0.1, 0.1], 0.02).unwrap()];
        let f = reacher_filter(&obs);
        let mut c = 0;
        // Far from the obstacle, at rest: full action and the brake are admitted.
        let rest = ArmState::from_array([-2.0, 0.5, 0.0, 0.0]);
        assert!(f.admits_brake_tube(&rest, Law::Held([1.0, 1.0]), &mut c));
        assert!(f.admits_brake_tube(&rest, Law::Brake(0.25), &mut c));
        // Without plant bounds, or from a non-finite state: never.
        let plain = SafetyFilter::new(ArmGeometry::REACHER, &obs, BoundaryLayer::NONE, SweepConfig::DEPLOYED)
            .unwrap();
        assert!(!plain.admits_brake_tube(&rest, Law::Brake(0.25), &mut c));
        assert!(!f.admits_brake_tube(
            &ArmState::from_array([f32::NAN, 0.0, 0.0, 0.0]),
            Law::Brake(0.25),
            &mut c
        ));
        assert!(!f.admits_brake_tube(&rest, Law::Held([f32::NAN, 0.0]), &mut c));
        // Random states: the tube's verdict against `admits`'.
        let mut r = ControlRng::seed_from_u64(11);
        let (mut both, mut tube_only, mut box_only) = (0, 0, 0);
        for _ in 0..4000 {
            let s = ArmState::from_array([
                u(&mut r, -3.1, 3.1),
                u(&mut r, -2.5, 2.5),
                u(&mut r, -12.0, 12.0),
                u(&mut r, -12.0, 12.0),
            ]);
            if f.clearance(s.q) < 0.003 {
                continue;
            }
            let a = [u(&mut r, -1.0, 1.0), u(&mut r, -1.0, 1.0)];
            let t = f.admits_brake_tube(&s, Law::Held(a), &mut c);
            let b = f.admits(&s, &a, &mut c);
            match (t, b) {
                (true, true) => both += 1,
                (true, false) => tube_only += 1,
                (false, true) => box_only += 1,
                _ => {}
            }
        }
        assert_eq!(box_only, 0, "the tube refused what one box admits");
        assert!(tube_only > both / 4, "the tube is hardly finer: {tube_only} more than {both}");
    }
}
