//! The 2-link planar arm: state, geometry, obstacles and the clearance between them; its
//! actions and actuator range, and the task (goal and obstacles) a controller is given.
//!
//! The arm is two capsules: link 1 from the base (origin) to the elbow, link 2 from the elbow
//! to the fingertip, both of radius `radius`. Obstacles are spheres in the arm's plane
//! (circles). Clearance is the signed distance between the arm's surface and the nearest
//! obstacle's surface: negative means penetration (an actual violation).

use crate::error::ConfigError;
use crate::rng::Rng;
use crate::zeroable::Zeroable;

/// Joint angles `q = (q1, q2)` (rad) and velocities `qd` (rad/s).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(C)]
pub struct ArmState {
    /// Shoulder and elbow angle; q2 is relative to link 1.
    pub q: [f32; 2],
    /// Joint velocities.
    pub qd: [f32; 2],
}

// SAFETY: only f32 arrays.
unsafe impl Zeroable for ArmState {}

impl ArmState {
    /// `[q1, q2, qd1, qd2]`.
    pub const fn from_array(s: [f32; 4]) -> Self {
        Self { q: [s[0], s[1]], qd: [s[2], s[3]] }
    }
    /// `[q1, q2, qd1, qd2]`.
    pub const fn to_array(&self) -> [f32; 4] {
        [self.q[0], self.q[1], self.qd[0], self.qd[1]]
    }
    /// Every component finite.
    pub fn is_finite(&self) -> bool {
        self.to_array().iter().all(|v| v.is_finite())
    }

    /// The same pose with joint 1's angle reduced into [−π, π] (an angle within it is kept
    /// bit for bit). Joint 1 is unlimited, so a measured angle may be any finite size; f32
    /// arithmetic on a large angle (a rollout's `q + Δq`) would lose the low bits that say
    /// where the arm is. `sincosf` reduces its argument exactly, and `atan2f` of the result
    /// is the reduced angle to about one ulp of π. Joint 2 is limited (its soft limit may be
    /// pressed a little beyond ±π on a hard impact): its angle is kept as it is, so the limit
    /// keeps its side; the geometry is exact for any size of either angle.
    pub fn wrapped(&self) -> Self {
        Self { q: [reduce_angle(self.q[0]), self.q[1]], qd: self.qd }
    }
}

/// `[sin q1, cos q1, sin q2, cos q2]` of a pose ([`trig`]). A rollout computes it once per
/// predicted state and shares it among everything that reads the pose (the dynamics'
/// features, the policy's observation, the clearance): the same bits as each computing its
/// own, a third of the `sincosf` calls.
pub type Trig = [f32; 4];

/// The [`Trig`] of joint angles `q`: one `sincosf` (exact argument reduction) per joint.
#[inline]
pub fn trig(q: [f32; 2]) -> Trig {
    let (s1, c1) = libm::sincosf(q[0]);
    let (s2, c2) = libm::sincosf(q[1]);
    [s1, c1, s2, c2]
}

/// [`trig`] of every state of a block, bit for bit (libm's `sincosf` for all lanes at once,
/// [`crate::lanes`]).
#[inline]
pub fn trig_block<const N: usize>(s: &[ArmState; N]) -> [Trig; N] {
    let q1: [f32; N] = core::array::from_fn(|l| s.get(l).map_or(f32::NAN, |s| s.q[0]));
    let q2: [f32; N] = core::array::from_fn(|l| s.get(l).map_or(f32::NAN, |s| s.q[1]));
    let (mut s1, mut c1, mut s2, mut c2) = ([0.0f32; N], [0.0f32; N], [0.0f32; N], [0.0f32; N]);
    crate::lanes::sincos_lanes(&q1, &mut s1, &mut c1);
    crate::lanes::sincos_lanes(&q2, &mut s2, &mut c2);
    core::array::from_fn(|l| match (s1.get(l), c1.get(l), s2.get(l), c2.get(l)) {
        (Some(&a), Some(&b), Some(&c), Some(&d)) => [a, b, c, d],
        _ => [f32::NAN; 4],
    })
}

/// Both joint angles reduced into [−π, π] (angles within it kept bit for bit): the same
/// pose, for geometry only (joint 2's limit is not periodic; see [`ArmState::wrapped`]).
/// Arithmetic on the reduced angles (a midpoint `q + u·Δq`) keeps the low bits that f32
/// drops at the size of a large angle.
pub fn reduced_pose(q: [f32; 2]) -> [f32; 2] {
    [reduce_angle(q[0]), reduce_angle(q[1])]
}

/// One angle reduced into [−π, π], kept bit for bit when already there (or not finite):
/// `sincosf` reduces its argument exactly, `atan2f` of the result is within an ulp of π.
#[inline]
pub fn reduce_angle(q: f32) -> f32 {
    if libm::fabsf(q) <= core::f32::consts::PI || !q.is_finite() {
        q
    } else {
        let (s, c) = libm::sincosf(q);
        libm::atan2f(s, c)
    }
}

/// A point in the arm's plane, m.
pub type Point = [f32; 2];

/// Link lengths and capsule radius. Reacher: `l1 = 0.1`, `l2 = 0.11` (elbow to fingertip),
/// `radius = 0.01` (the fingertip sphere of radius 0.01 is link 2's end cap).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(C)]
pub struct ArmGeometry {
    l1: f32,
    l2: f32,
    radius: f32,
}

impl ArmGeometry {
    /// MuJoCo's Reacher.
    pub const REACHER: Self = Self { l1: 0.1, l2: 0.11, radius: 0.01 };

    /// Checked: finite, lengths > 0, radius >= 0, all below 100 m. A `const fn`, so an
    /// embedded controller's geometry is checked at compile time.
    pub const fn new(l1: f32, l2: f32, radius: f32) -> Result<Self, ConfigError> {
        const fn sane(v: f32) -> bool {
            v.is_finite() && 0.0 <= v && v < 100.0
        }
        if sane(l1) && sane(l2) && sane(radius) && l1 > 0.0 && l2 > 0.0 {
            Ok(Self { l1, l2, radius })
        } else {
            Err(ConfigError::Geometry)
        }
    }
    /// Base to elbow.
    pub fn l1(&self) -> f32 {
        self.l1
    }
    /// Elbow to fingertip.
    pub fn l2(&self) -> f32 {
        self.l2
    }
    /// Capsule radius of both links.
    pub fn radius(&self) -> f32 {
        self.radius
    }

    /// Elbow and fingertip positions for joint angles `q`, for angles of any finite size.
    ///
    /// The link-2 direction is formed by the angle-sum identity from each joint's own sine
    /// and cosine (each reduced exactly by `sincosf`), not as `sincosf(q1 + q2)`: for a
    /// large q1 the f32 sum drops q2's low bits and names another pose. The products of two
    /// f32 values are exact in f64, so the identity is evaluated with one rounding.
    #[inline]
    pub fn forward_kinematics(&self, q: [f32; 2]) -> (Point, Point) {
        Self::kinematics_from(self, trig(q))
    }

    /// [`forward_kinematics`](Self::forward_kinematics) from `[sin q1, cos q1, sin q2, cos q2]`
    /// (callers that already hold them share one evaluation).
    #[inline]
    pub fn kinematics_from(&self, sc: [f32; 4]) -> (Point, Point) {
        let [s1, c1, s2, c2] = sc;
        let (s1d, c1d, s2d, c2d) = (s1 as f64, c1 as f64, s2 as f64, c2 as f64);
        let s12 = (s1d * c2d + c1d * s2d) as f32;
        let c12 = (c1d * c2d - s1d * s2d) as f32;
        let elbow = [self.l1 * c1, self.l1 * s1];
        (elbow, [elbow[0] + self.l2 * c12, elbow[1] + self.l2 * s12])
    }

    /// The fingertip position.
    #[inline]
    pub fn fingertip(&self, q: [f32; 2]) -> Point {
        self.forward_kinematics(q).1
    }

    /// An upper bound on how far any point of the arm moves when the joints move by `dq`
    /// along a straight line in joint space: link 2's points lie within `l1 + l2` of the
    /// shoulder and `l2` of the elbow, so `|Δp| <= |Δq1|(l1 + l2) + |Δq2| l2`.
    #[inline]
    pub fn sweep_bound(&self, dq: [f32; 2]) -> f32 {
        libm::fabsf(dq[0]) * (self.l1 + self.l2) + libm::fabsf(dq[1]) * self.l2
    }

    /// Signed clearance of the arm at `q` to every obstacle: the minimum over obstacles and
    /// both capsules of `dist(centre, segment) − r_obstacle − r_capsule`. `+∞` without
    /// obstacles; NaN when `q` is not finite (callers treat NaN as unsafe).
    pub fn clearance(&self, q: [f32; 2], obstacles: &[Obstacle]) -> f32 {
        self.clearance_from(q, trig(q), obstacles)
    }

    /// [`clearance`](Self::clearance) of `q` from its [`Trig`] `sc`, which must be
    /// `trig(q)` (then the same bits).
    #[inline]
    pub fn clearance_from(&self, q: [f32; 2], sc: Trig, obstacles: &[Obstacle]) -> f32 {
        let (elbow, tip) = self.kinematics_from(sc);
        let mut best = f32::INFINITY;
        for o in obstacles {
            let d1 = segment_distance([0.0, 0.0], elbow, o.centre);
            let d2 = segment_distance(elbow, tip, o.centre);
            let c = min_nan(d1, d2) - o.radius - self.radius;
            best = min_nan(best, c);
        }
        if q[0].is_finite() && q[1].is_finite() { best } else { f32::NAN }
    }
}

/// min that propagates NaN (f32::min drops it).
#[inline(always)]
pub(crate) fn min_nan(a: f32, b: f32) -> f32 {
    if a.is_nan() || b.is_nan() {
        f32::NAN
    } else if a < b {
        a
    } else {
        b
    }
}

/// Distance from point `p` to the segment `a`–`b`.
#[inline]
pub fn segment_distance(a: Point, b: Point, p: Point) -> f32 {
    segment_closest(a, b, p).0
}

/// [`segment_distance`] (the same bits) with where it is attained: `(d, t, p − x)` for the
/// closest point `x = a + t·(b − a)`, `t` in [0, 1].
#[inline]
pub(crate) fn segment_closest(a: Point, b: Point, p: Point) -> (f32, f32, Point) {
    let ab = [b[0] - a[0], b[1] - a[1]];
    let ap = [p[0] - a[0], p[1] - a[1]];
    let len2 = ab[0] * ab[0] + ab[1] * ab[1];
    let t = if len2 > 0.0 { (ap[0] * ab[0] + ap[1] * ab[1]) / len2 } else { 0.0 };
    #[allow(clippy::manual_clamp)] // clamp would panic-check bounds; NaN handled by caller
    let t = if t < 0.0 {
        0.0
    } else if t > 1.0 {
        1.0
    } else {
        t
    };
    let d = [ap[0] - t * ab[0], ap[1] - t * ab[1]];
    (crate::lanes::sqrtf(d[0] * d[0] + d[1] * d[1]), t, d)
}

/// A sphere obstacle, seen in the arm's plane as a circle.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(C)]
pub struct Obstacle {
    centre: Point,
    radius: f32,
}

/// The largest |coordinate|, m (exclusive), of an obstacle's centre ([`Obstacle::new`]) and
/// of a goal ([`check_goal`]): 1 km.
pub const MAX_COORD: f32 = 1e3;

impl Obstacle {
    /// Checked: finite centre within 1 km ([`MAX_COORD`]), finite radius >= 0.
    pub fn new(centre: Point, radius: f32) -> Result<Self, ConfigError> {
        let ok = centre.iter().all(|c| c.is_finite() && libm::fabsf(*c) < MAX_COORD)
            && radius.is_finite()
            && (0.0..1e3).contains(&radius);
        if ok { Ok(Self { centre, radius }) } else { Err(ConfigError::Obstacle) }
    }
    /// Centre.
    pub fn centre(&self) -> Point {
        self.centre
    }
    /// Radius.
    pub fn radius(&self) -> f32 {
        self.radius
    }
}

/// Up to `N` obstacles, stored inline. Pass `as_slice()` on so code is not copied per `N`.
pub type Obstacles<const N: usize> = heapless::Vec<Obstacle, N>;

/// Checked construction of an obstacle set.
pub fn obstacles<const N: usize>(items: &[Obstacle]) -> Result<Obstacles<N>, ConfigError> {
    Obstacles::from_slice(items).map_err(|_| ConfigError::TooManyObstacles)
}

/// Action components: one motor command per joint.
pub const ACTION: usize = 2;

/// An action: normalized motor commands.
pub type Action = [f32; ACTION];

/// What a task gives the controller besides the state: the goal, and the obstacles to keep clear of.
#[derive(Clone, Copy, Debug)]
pub struct Task<'a> {
    /// Goal of the fingertip.
    pub goal: Point,
    /// Obstacles to keep clear of.
    pub obstacles: &'a [Obstacle],
}

/// The largest |joint angle|, rad (inclusive), the planners accept ([`check_state`]): 4096 rad,
/// 652 turns. f32 angles lose precision as they grow (at 4096 one unit in the last place is
/// 0.5 mrad, 0.1 mm of fingertip), and a measured angle far beyond any turn count a joint
/// makes is a sensor fault, not a pose.
pub const MAX_ANGLE: f32 = 4096.0;

/// A state the planners accept: finite (checked before), every joint angle within
/// [`MAX_ANGLE`]. Joint 2's physical range and the speed bound are the supervisor's to judge
/// (it brakes beyond them), so that training, which may press the soft limit, is not aborted.
pub fn check_state(s: &ArmState) -> Result<(), crate::error::StepError> {
    if s.q.iter().all(|q| libm::fabsf(*q) <= MAX_ANGLE) {
        Ok(())
    } else {
        Err(crate::error::StepError::StateOutOfRange)
    }
}

/// A goal the planners accept: finite, each coordinate within [`MAX_COORD`] of the base.
pub fn check_goal(goal: Point) -> Result<(), crate::error::StepError> {
    if !(goal[0].is_finite() && goal[1].is_finite()) {
        Err(crate::error::StepError::NonFiniteGoal)
    } else if !(libm::fabsf(goal[0]) < MAX_COORD && libm::fabsf(goal[1]) < MAX_COORD) {
        Err(crate::error::StepError::GoalOutOfRange)
    } else {
        Ok(())
    }
}

/// Actuator range; sampled actions are clipped into it.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(C)]
pub struct ActionBounds {
    low: Action,
    high: Action,
}

impl ActionBounds {
    /// Reacher's motors: `[-1, 1]²`.
    pub const UNIT: Self = Self { low: [-1.0; ACTION], high: [1.0; ACTION] };

    /// Checked: finite, `low < high` per component. A `const fn`, so an embedded
    /// controller's range is checked at compile time.
    pub const fn new(low: Action, high: Action) -> Result<Self, ConfigError> {
        let mut i = 0;
        while i < ACTION {
            #[allow(clippy::indexing_slicing)] // i < ACTION: the loop bound is the arrays' length.
            let (l, h) = (low[i], high[i]);
            if !(l.is_finite() && h.is_finite() && l < h) {
                return Err(ConfigError::ActionBounds);
            }
            i += 1;
        }
        Ok(Self { low, high })
    }
    /// Lower bounds.
    pub fn low(&self) -> Action {
        self.low
    }
    /// Upper bounds.
    pub fn high(&self) -> Action {
        self.high
    }
    /// Clip into the range; a NaN component becomes the midpoint's side-free 0-clamped value
    /// (the range's lower bound), so the result is always finite and in range.
    #[inline]
    pub fn clip(&self, a: Action) -> Action {
        core::array::from_fn(|i| {
            let (lo, hi) =
                (self.low.get(i).copied().unwrap_or(-1.0), self.high.get(i).copied().unwrap_or(1.0));
            let x = a.get(i).copied().unwrap_or(lo);
            if x >= hi {
                hi
            } else if x > lo {
                x
            } else {
                lo // also NaN
            }
        })
    }
    /// Uniform sample from the range (π_RAND).
    #[inline]
    pub fn sample_uniform<R: Rng + ?Sized>(&self, rng: &mut R) -> Action {
        core::array::from_fn(|i| {
            let (lo, hi) =
                (self.low.get(i).copied().unwrap_or(-1.0), self.high.get(i).copied().unwrap_or(1.0));
            crate::rng::uniform(rng, lo, hi)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinematics_of_reacher() {
        let g = ArmGeometry::REACHER;
        let (e, t) = g.forward_kinematics([0.0, 0.0]);
        assert_eq!(e, [0.1, 0.0]);
        assert!((t[0] - 0.21).abs() < 1e-7 && t[1] == 0.0);
        let (e, t) = g.forward_kinematics([core::f32::consts::FRAC_PI_2, -core::f32::consts::FRAC_PI_2]);
        assert!(e[0].abs() < 1e-7 && (e[1] - 0.1).abs() < 1e-7);
        assert!((t[0] - 0.11).abs() < 1e-6 && (t[1] - 0.1).abs() < 1e-6);
    }

    #[test]
    fn clearance_cases() {
        let g = ArmGeometry::REACHER;
        // Obstacle on the x axis beyond the fingertip: gap 0.3 - 0.21 - 0.05 - 0.01.
        let far = [Obstacle::new([0.3, 0.0], 0.05).unwrap()];
        assert!((g.clearance([0.0, 0.0], &far) - 0.03).abs() < 1e-6);
        // Obstacle above link 1's middle.
        let above = [Obstacle::new([0.05, 0.04], 0.02).unwrap()];
        assert!((g.clearance([0.0, 0.0], &above) - 0.01).abs() < 1e-6);
        // Penetration is negative.
        let hit = [Obstacle::new([0.15, 0.0], 0.02).unwrap()];
        assert!((g.clearance([0.0, 0.0], &hit) + 0.03).abs() < 1e-6);
        // Minimum over several, none gives +inf, NaN state gives NaN.
        let both = [far[0], above[0]];
        assert!((g.clearance([0.0, 0.0], &both) - 0.01).abs() < 1e-6);
        assert_eq!(g.clearance([0.0, 0.0], &[]), f32::INFINITY);
        assert!(g.clearance([f32::NAN, 0.0], &both).is_nan());
    }

    #[test]
    fn sweep_bound_dominates_motion() {
        let g = ArmGeometry::REACHER;
        let (qa, dq) = ([0.3f32, -1.2f32], [0.7f32, -0.9f32]);
        let bound = g.sweep_bound(dq);
        let (ea, ta) = g.forward_kinematics(qa);
        for k in 0..=100 {
            let l = k as f32 / 100.0;
            let (e, t) = g.forward_kinematics([qa[0] + l * dq[0], qa[1] + l * dq[1]]);
            let de = libm::hypotf(e[0] - ea[0], e[1] - ea[1]);
            let dt = libm::hypotf(t[0] - ta[0], t[1] - ta[1]);
            assert!(de <= bound * l + 1e-6 && dt <= bound * l + 1e-6);
        }
    }

    #[test]
    fn refuses_bad_parameters() {
        assert!(ArmGeometry::new(0.0, 0.1, 0.01).is_err());
        assert!(ArmGeometry::new(0.1, f32::NAN, 0.01).is_err());
        assert!(ArmGeometry::new(0.1, 0.1, -0.01).is_err());
        assert!(Obstacle::new([f32::INFINITY, 0.0], 0.1).is_err());
        assert!(Obstacle::new([0.0, 0.0], -1.0).is_err());
        let o = Obstacle::new([0.0, 0.0], 0.1).unwrap();
        assert!(obstacles::<1>(&[o, o]).is_err());
        assert_eq!(obstacles::<2>(&[o, o]).unwrap().len(), 2);
    }
}
