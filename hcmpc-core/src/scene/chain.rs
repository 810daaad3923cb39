//! A planar serial chain of `N` revolute joints: kinematics, clearance to a scene, and the
//! sweep bound of a straight joint-space motion.
//!
//! Joint 0 sits at the base (the origin); each joint angle `q_j` is relative to the previous
//! link, so link `j`'s absolute angle is `q_0 + … + q_j`. Link `j` is a capsule of length
//! `lengths[j]` and radius `radii[j]` from point `j − 1` (the base for `j = 0`) to point `j`.

use super::shape::Shape;
use crate::arm::{ArmGeometry, Point, min_nan};
use crate::error::ConfigError;

/// `[sin q_j, cos q_j]` of each joint ([`chain_trig`]); computed once per pose and shared by
/// everything that reads it, as [`crate::arm::Trig`] is for the 2-link arm.
pub type ChainTrig<const N: usize> = [[f32; 2]; N];

/// The [`ChainTrig`] of joint angles `q`: one `libm::sincosf` (exact argument reduction) per
/// joint. For `N = 2` the same bits as [`crate::arm::trig`].
#[inline]
pub fn chain_trig<const N: usize>(q: &[f32; N]) -> ChainTrig<N> {
    q.map(|q| {
        let (s, c) = libm::sincosf(q);
        [s, c]
    })
}

/// The links of a planar chain: length and capsule radius of each.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(C)]
pub struct ChainGeometry<const N: usize> {
    lengths: [f32; N],
    radii: [f32; N],
}

/// Which shape and which link attained a chain's clearance ([`ChainGeometry::clearance_nearest`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Contact {
    /// Index of the shape in the scene.
    pub shape: usize,
    /// Index of the link (0 at the base).
    pub link: usize,
}

/// A chain's clearance and where it is attained.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Nearest {
    /// [`ChainGeometry::clearance`], bit for bit.
    pub clearance: f32,
    /// The first (shape, link) pair, shapes in scene order and links from the base, at which
    /// the minimum took its final value (for NaN: the first pair that was NaN). `None` for an
    /// empty scene or a pose that is not finite.
    pub contact: Option<Contact>,
}

impl<const N: usize> ChainGeometry<N> {
    /// Checked like [`ArmGeometry::new`]: every length finite in (0, 100) m, every radius
    /// finite in [0, 100) m, at least one link; the first refused link is named
    /// ([`ConfigError::ChainLink`]). A `const fn`, so a firmware's chain is checked at compile
    /// time.
    pub const fn new(lengths: [f32; N], radii: [f32; N]) -> Result<Self, ConfigError> {
        if N == 0 {
            return Err(ConfigError::ChainLink { link: 0 });
        }
        let mut i = 0;
        while i < N {
            #[allow(clippy::indexing_slicing)] // i < N: the loop bound is the arrays' length.
            let (l, r) = (lengths[i], radii[i]);
            let length_ok = l.is_finite() && 0.0 < l && l < 100.0;
            let radius_ok = r.is_finite() && 0.0 <= r && r < 100.0;
            if !(length_ok && radius_ok) {
                return Err(ConfigError::ChainLink { link: i });
            }
            i += 1;
        }
        Ok(Self { lengths, radii })
    }
    /// Link lengths, from the base.
    pub const fn lengths(&self) -> [f32; N] {
        self.lengths
    }
    /// Capsule radius of each link, from the base.
    pub const fn radii(&self) -> [f32; N] {
        self.radii
    }
    /// `Σ l`: the farthest any point of a link's axis is from the base.
    #[inline]
    pub fn reach(&self) -> f32 {
        self.lengths.iter().fold(0.0, |a, l| a + l)
    }

    /// The end point of each link (the base is the origin), for angles of any finite size.
    ///
    /// Link 0's direction is `(cos q_0, sin q_0)`; link `j`'s is link `j − 1`'s turned by
    /// `q_j` by the angle-sum identity from the joint's own sine and cosine, never `sincosf`
    /// of a sum of angles (for a large angle the f32 sum drops the low bits of the others and
    /// names another pose). The identity's products of f32 values are exact in f64, so each
    /// direction is rounded once. For `N = 2` the operations and their order are those of
    /// [`ArmGeometry::kinematics_from`]: the same bits.
    ///
    /// Rounding, with `u = 2^-24`: direction `j` is within about `3(j + 1)u` of the exact
    /// one (each joint's `sincosf` within `u` per component, each rotation rounded once),
    /// and each point within `(5N + 2)·u·reach`.
    #[inline]
    pub fn points(&self, trig: &ChainTrig<N>) -> [Point; N] {
        let mut out = [[0.0f32; 2]; N];
        // The previous link's direction (cos, sin) and end point; none before link 0.
        let mut prev: Option<(Point, Point)> = None;
        for ((o, &l), &[s, c]) in out.iter_mut().zip(&self.lengths).zip(trig) {
            let (dir, end) = match prev {
                None => ([c, s], [l * c, l * s]),
                Some(([pc, ps], p)) => {
                    let (pcd, psd, sd, cd) = (pc as f64, ps as f64, s as f64, c as f64);
                    let sn = (psd * cd + pcd * sd) as f32;
                    let cn = (pcd * cd - psd * sd) as f32;
                    ([cn, sn], [p[0] + l * cn, p[1] + l * sn])
                }
            };
            *o = end;
            prev = Some((dir, end));
        }
        out
    }

    /// [`points`](Self::points) of joint angles `q`.
    #[inline]
    pub fn forward_kinematics(&self, q: &[f32; N]) -> [Point; N] {
        self.points(&chain_trig(q))
    }

    /// Signed clearance of the chain at `q` to every shape of `scene`: the minimum over
    /// shapes and links of the shape's clearance to the link's capsule ([`Shape::clearance`]).
    /// `+∞` for an empty scene; NaN when a component of `q` is not finite (callers treat NaN
    /// as unsafe). `trig` must be `chain_trig(q)`.
    ///
    /// For `N = 2`, equal radii and a scene of discs ([`super::Scene::from_obstacles`]), the
    /// same bits as [`ArmGeometry::clearance_from`]: per link `d − r_o − r` is monotone in
    /// `d`, so the least of the links' values is the arm's `min(d1, d2) − r_o − r`.
    #[inline]
    pub fn clearance(&self, q: &[f32; N], trig: &ChainTrig<N>, scene: &[Shape]) -> f32 {
        let mut best = f32::INFINITY;
        self.scan(trig, scene, |_, _, c| best = min_nan(best, c));
        if q.iter().all(|q| q.is_finite()) { best } else { f32::NAN }
    }

    /// [`clearance`](Self::clearance) (the same bits) and the shape and link that attained it.
    #[inline]
    pub fn clearance_nearest(&self, q: &[f32; N], trig: &ChainTrig<N>, scene: &[Shape]) -> Nearest {
        let mut best = f32::INFINITY;
        let mut contact = None;
        self.scan(trig, scene, |shape, link, c| {
            let next = min_nan(best, c);
            if next.to_bits() != best.to_bits() {
                contact = Some(Contact { shape, link });
            }
            best = next;
        });
        if q.iter().all(|q| q.is_finite()) {
            Nearest { clearance: best, contact }
        } else {
            Nearest { clearance: f32::NAN, contact: None }
        }
    }

    /// Every (shape, link) clearance, shapes in scene order and links from the base; one
    /// match per shape.
    #[inline(always)]
    fn scan(&self, trig: &ChainTrig<N>, scene: &[Shape], mut visit: impl FnMut(usize, usize, f32)) {
        let points = self.points(trig);
        for (i, shape) in scene.iter().enumerate() {
            match shape {
                Shape::Disc(s) => self.links(&points, |a, b, r| s.clearance(a, b, r), |k, c| visit(i, k, c)),
                Shape::Capsule(s) => {
                    self.links(&points, |a, b, r| s.clearance(a, b, r), |k, c| visit(i, k, c))
                }
                Shape::HalfPlane(s) => {
                    self.links(&points, |a, b, r| s.clearance(a, b, r), |k, c| visit(i, k, c))
                }
            }
        }
    }

    /// `visit(k, f(start_k, end_k, radius_k))` for each link `k`.
    #[inline(always)]
    fn links(
        &self,
        points: &[Point; N],
        f: impl Fn(Point, Point, f32) -> f32,
        mut visit: impl FnMut(usize, f32),
    ) {
        let mut start = [0.0f32; 2];
        for (k, (&end, &r)) in points.iter().zip(&self.radii).enumerate() {
            visit(k, f(start, end, r));
            start = end;
        }
    }

    /// An upper bound on how far any point of any link's axis moves when the joints move by
    /// `dq` along a straight line in joint space: `Σ_j |dq_j|·reach_j`, `reach_j = Σ_{k>=j} l_k`.
    ///
    /// Proof: a point `x` of link `k`'s axis turns about joint `j <= k` as `q_j` changes, so
    /// `|∂x/∂q_j| = |x − joint_j| <= reach_j` (and `∂x/∂q_j = 0` for `j > k`); along `q + u·dq`,
    /// `|dx/du| <= Σ_j |dq_j|·reach_j`, and integrating over `u` in [0, 1] bounds `|Δx|`.
    ///
    /// Every shape's clearance is 1-Lipschitz in the axis points (see [the module](super)), so
    /// the chain's clearance also changes by at most this bound over such a motion, whatever
    /// the shapes. The bound is evaluated in f32 (relative rounding about `2N·2^-24`). For
    /// `N = 2` the same bits as [`ArmGeometry::sweep_bound`].
    #[inline]
    pub fn sweep_bound(&self, dq: &[f32; N]) -> f32 {
        // From the tip: reach_j is a running sum. (f32 addition commutes, so for N = 2 this is
        // the arm's `|dq1|(l1 + l2) + |dq2| l2`.)
        let (mut reach, mut bound) = (0.0f32, 0.0f32);
        for (l, d) in self.lengths.iter().zip(dq).rev() {
            reach += l;
            bound += libm::fabsf(*d) * reach;
        }
        bound
    }
}

impl From<ArmGeometry> for ChainGeometry<2> {
    /// The 2-link arm as a chain: both links of the arm's radius (its checks are this chain's).
    fn from(g: ArmGeometry) -> Self {
        Self { lengths: [g.l1(), g.l2()], radii: [g.radius(); 2] }
    }
}
