//! Target `scene`: scenes of discs, capsules and half-planes and the N-link planar chain
//! (`hcmpc_core::scene`), N = 2, 3, 4, against the f64 oracle of `scene_oracle.rs`.
//!
//! # Properties (each a panic when violated)
//! * **S1 no panic** for any input: lengths, radii, shape parameters, angles and motions of
//!   any f32 value (NaN, ±∞, negative, huge), scenes of up to [`MAX_INPUT_SHAPES`] shapes.
//! * **S2 constructors** accept exactly what their documentation says and name the culprit:
//!   `ChainGeometry::new` (every length finite in (0, 100), every radius finite in [0, 100);
//!   else the first refused link), `Disc::new`, `Capsule::new` (coordinates finite and below
//!   `MAX_COORD` in magnitude, checked before the radius, finite in [0, 1000)),
//!   `HalfPlane::new` (a finite normal of length 1 within `NORMAL_TOLERANCE`, then a finite
//!   offset below `MAX_COORD`; the stored normal is a unit vector along the given one, a
//!   normal of length exactly 1 kept bit for bit, the offset kept), `JointRange(s)::new`
//!   (`lo < hi`; else the first refused joint), `Scene::new_checked` and `push` (more than
//!   `MAX_SHAPES` is `TooManyShapes`, the shapes kept in order otherwise); accepted values
//!   read back bit for bit.
//! * **S3 clearance (differential)**: for an accepted chain, the scene's first
//!   `MAX_SHAPES` accepted shapes and a finite pose within ±[`ANGLE_BOX`], every link end
//!   point is within the rustdoc's `(5N + 2)·u·reach` of the oracle's, and `clearance` is
//!   within [`tolerance`] of the oracle's: the points' bound plus 16 roundings at the scene's
//!   largest magnitude, as `hcmpc-core`'s own scene tests state it. `reach` is `Σ l` to f32
//!   rounding.
//! * **S4 nearest**: `clearance_nearest` gives the same bits as `clearance` (any pose); for
//!   a finite pose and a non-empty scene its contact names a (shape, link) pair whose own
//!   clearance (`Shape::clearance` of that link's capsule) has those bits, no pair is below
//!   it and no earlier pair has its bits (the first pair at which the minimum took its final
//!   value); an empty scene gives `+∞` and no contact.
//! * **S5 NaN in, NaN out**: a non-finite joint angle makes `clearance` NaN (empty scene
//!   too), `clearance_nearest` NaN without contact and `JointRanges::margin` NaN; never a
//!   finite, "safe" number.
//! * **S6 the 2-link arm, bit for bit**: for N = 2 with equal radii, `ArmGeometry::new`
//!   accepts the chain exactly when `ChainGeometry::new` does and converts to it,
//!   `Obstacle::new` accepts exactly the discs `Disc::new` accepts, `Scene::from_obstacles`
//!   is the scene of those discs (refused above `MAX_SHAPES`), and the chain's trig, points,
//!   sweep bound and clearance to the discs are the arm's bits (`trig`, `kinematics_from`,
//!   `sweep_bound`, `clearance_from`), for any pose and motion.
//! * **S7 sweep bounds**: `sweep_bound(dq)` is `Σ_j |dq_j|·reach_j` within its stated
//!   relative rounding `2N·u` (NaN for a NaN component, `+∞` past f32's range); along the
//!   motion `q + u·dq` (u = 1/8 … 1, each pose rounded to f32), the clearance at u differs
//!   from the one at 0 by at most `sweep_bound` of the motion made in f32 (`q_u − q`, whose
//!   own rounding is allowed for) plus both clearances' [`tolerance`]. `JointRanges`: `margin` is the f64 minimum rounded once,
//!   `sweep_bound` is exactly the largest `|dq_j|` of a limited joint (0 for none, NaN for a
//!   NaN one), and the margin along the motion changes by at most it plus the margins'
//!   rounding.
//!
//! # Inputs
//! A chain of N = 2 + `links % 3` links at a scale s (log-uniform in [1e-3, 99] m): lengths
//! in [0.1, 1]·s, radii in [0, 0.2]·s (optionally all equal); a pose in ±π per joint plus
//! an optional offset of 1–1e6 rad (log-uniform, optionally whole turns); a motion in
//! ±0.05 or ±2 rad per joint; optional joint ranges (unlimited, one-sided or both sides
//! within ±π, reversed ones refused); up to [`MAX_INPUT_SHAPES`] shapes: free discs and
//! capsules within 1.5 × the reach, half-planes with normals of length 1 ± 1.2e-3 (so the
//! constructor's tolerance is crossed), and shapes **placed against the chain** at its pose
//! (at the core's f32 points: a disc beside a link, a capsule across a link at an angle π·t³
//! (dense near parallel), along it (collinear at zero gap) or ending on it, a wall through a
//! link's point; gaps `0.02·reach·t³`, t in [-1, 1], dense near contact), raw constructor
//! values of any bits; plus on demand non-finite values injected
//! into the pose or the motion, and wild values (any bits, ±∞, NaN, 0, −0, denormals, ±MAX,
//! powers of ten) for any length, radius, angle, motion component, range bound or shape
//! parameter.

use std::sync::atomic::{AtomicU64, Ordering};

use arbitrary::Arbitrary;
use hcmpc_core::arm::{self, ArmGeometry, MAX_COORD, Obstacle};
use hcmpc_core::error::{ConfigError, ShapeError};
use hcmpc_core::scene::{
    Capsule, ChainGeometry, Disc, HalfPlane, JointRange, JointRanges, MAX_SHAPES, Scene8, Shape, chain_trig,
};

use crate::filter::OffsetIn;
use crate::scene_oracle::{self as oracle, P64, RawShape};
use crate::values::{NonFinite, Wild, log_unit, unit};

/// Shapes per input (more are ignored); above `MAX_SHAPES`, so that refusals are exercised.
pub const MAX_INPUT_SHAPES: usize = 12;
/// Joint angles the oracle's f64 angle sums resolve (2^24 rad): the sum of four such angles
/// is off by at most ~2^-27 rad, 1 % of the smallest tolerance.
pub const ANGLE_BOX: f32 = 16_777_216.0;
/// f32's unit roundoff.
pub const U: f64 = 1.0 / 16_777_216.0;
/// Absolute allowance for f32 underflow (2^-60 m): squares of differences below 2^-63 m are
/// subnormal, where rounding is absolute, not relative. Far below any physical length.
pub const UNDERFLOW: f64 = 8.673_617_379_884_035e-19;

/// How often each property got past its preconditions: inputs, chains accepted, S3
/// (oracle) checks, S4 contacts, S6 (arm) comparisons, S7 sweep checks, NaN poses (S5).
pub static STATS: [AtomicU64; 7] = [const { AtomicU64::new(0) }; 7];

/// The largest error / tolerance seen: points (S3), clearance (S3), clearance change /
/// (bound + tolerance) along a motion (S7); f64 bits (non-negative, so they order as numbers).
pub static WORST: [AtomicU64; 3] = [const { AtomicU64::new(0) }; 3];

fn count(i: usize) {
    STATS[i].fetch_add(1, Ordering::Relaxed);
}

fn worst(i: usize, ratio: f64) {
    if ratio.is_finite() {
        WORST[i].fetch_max(ratio.max(0.0).to_bits(), Ordering::Relaxed);
    }
}

/// [`WORST`] as numbers.
pub fn worst_ratios() -> [f64; 3] {
    core::array::from_fn(|i| f64::from_bits(WORST[i].load(Ordering::Relaxed)))
}

#[derive(Arbitrary, Clone, Debug)]
pub struct SceneInput {
    /// N = 2 + links % 3.
    pub links: u8,
    pub scale: u16,
    pub lengths: [u16; 4],
    pub radii: [u16; 4],
    pub equal_radii: bool,
    pub pose: [u16; 4],
    pub offset: [Option<OffsetIn>; 4],
    pub motion: [u16; 4],
    pub large_motion: bool,
    pub ranges: Option<[RangeIn; 4]>,
    pub shapes: Vec<ShapeIn>,
    pub nonfinite: Vec<Injection>,
    pub wild: Vec<WildParam>,
}

#[derive(Arbitrary, Clone, Copy, Debug)]
pub enum RangeIn {
    Unlimited,
    /// `[lo, +∞)`, lo in [-π, π].
    Lower(u16),
    /// `(−∞, hi]`.
    Upper(u16),
    /// `[lo, hi]`, both in [-π, π] (refused when lo ≥ hi).
    Both(u16, u16),
}

#[derive(Arbitrary, Clone, Copy, Debug)]
pub enum ShapeIn {
    /// Centre within ±1.5·reach, radius ≤ 0.3·reach.
    Disc { centre: [u16; 2], radius: u16 },
    /// Ends within ±1.5·reach, radius ≤ 0.1·reach.
    Capsule { a: [u16; 2], b: [u16; 2], radius: u16 },
    /// Normal at `angle`, of length 1 + [-1.2e-3, 1.2e-3]; offset within ±1.2·reach.
    HalfPlane { angle: u16, length: u16, offset: u16 },
    /// Beside the point at fraction `along` of link `link`, on one side, surface gap `gap`.
    TouchDisc { link: u8, along: u16, left: bool, gap: u16, radius: u16 },
    /// Through the point at `along` of `link` (or `gap` beside it, along the link's normal),
    /// at `angle` to the link (π·t³, t in [-1, 1]; none: parallel to it, collinear at zero gap), of half length
    /// `half`·reach; `end`: its end on the point (a T at zero gap).
    TouchCapsule { link: u8, along: u16, angle: Option<u16>, half: u16, gap: u16, radius: u16, end: bool },
    /// A wall whose surface is `gap` beyond the capsule of `link` at its point `along`.
    TouchPlane { link: u8, along: u16, angle: u16, gap: u16 },
    /// The constructor's parameters as any bits: disc, capsule or half-plane by `kind % 3`.
    Raw { kind: u8, values: [Wild; 5] },
}

/// Replaces joint `joint % 4` of the pose (or of the motion) with a non-finite value.
#[derive(Arbitrary, Clone, Copy, Debug)]
pub struct Injection {
    pub joint: u8,
    pub motion: bool,
    pub value: NonFinite,
}

#[derive(Arbitrary, Clone, Copy, Debug)]
pub enum WildParam {
    Length(u8, Wild),
    Radius(u8, Wild),
    Angle(u8, Wild),
    Motion(u8, Wild),
    RangeLo(u8, Wild),
    RangeHi(u8, Wild),
    /// Parameter `field % 5` of shape `shape` (disc: cx, cy, r; capsule: ax, ay, bx, by, r;
    /// half-plane: nx, ny, offset).
    Shape(u8, u8, Wild),
}

/// The decoded instance (joints beyond N are ignored).
#[derive(Clone, Debug)]
pub struct Instance {
    pub n: usize,
    pub lengths: [f32; 4],
    pub radii: [f32; 4],
    pub q: [f32; 4],
    pub dq: [f32; 4],
    pub ranges: Option<([f32; 4], [f32; 4])>,
    pub shapes: Vec<RawShape>,
}

const PI: f32 = core::f32::consts::PI;

/// `0.02 · t³ · reach`, t in [-1, 1]: a surface gap dense near contact.
fn gap(u: u16, reach: f64) -> f64 {
    let t = f64::from(unit(u, -1.0, 1.0));
    0.02 * t * t * t * reach
}

/// The core's link end points (widened to f64) when it accepts the chain and the pose is finite.
fn core_points(n: usize, lengths: &[f32; 4], radii: &[f32; 4], q: &[f32; 4]) -> Option<Vec<P64>> {
    fn at<const N: usize>(lengths: &[f32; 4], radii: &[f32; 4], q: &[f32; 4]) -> Option<Vec<P64>> {
        let g =
            ChainGeometry::<N>::new(core::array::from_fn(|j| lengths[j]), core::array::from_fn(|j| radii[j]))
                .ok()?;
        let q: [f32; N] = core::array::from_fn(|j| q[j]);
        q.iter()
            .all(|v| v.is_finite())
            .then(|| g.forward_kinematics(&q).iter().map(|p| [f64::from(p[0]), f64::from(p[1])]).collect())
    }
    match n {
        2 => at::<2>(lengths, radii, q),
        3 => at::<3>(lengths, radii, q),
        _ => at::<4>(lengths, radii, q),
    }
}

fn f32p(p: P64) -> [f32; 2] {
    [p[0] as f32, p[1] as f32]
}

impl SceneInput {
    pub fn decode(&self) -> Instance {
        let n = 2 + usize::from(self.links % 3);
        let s = log_unit(self.scale, 1e-3, 99.0);
        let mut lengths = self.lengths.map(|u| s * unit(u, 0.1, 1.0));
        let mut radii = self.radii.map(|u| s * unit(u, 0.0, 0.2));
        if self.equal_radii {
            radii = [radii[0]; 4];
        }
        let mut q: [f32; 4] = core::array::from_fn(|j| {
            (f64::from(unit(self.pose[j], -PI, PI)) + self.offset[j].map_or(0.0, OffsetIn::value)) as f32
        });
        let span = if self.large_motion { 2.0 } else { 0.05 };
        let mut dq = self.motion.map(|u| unit(u, -span, span));
        let mut ranges = self.ranges.map(|r| {
            let (mut lo, mut hi) = ([f32::NEG_INFINITY; 4], [f32::INFINITY; 4]);
            for (j, r) in r.iter().enumerate() {
                match *r {
                    RangeIn::Unlimited => {}
                    RangeIn::Lower(a) => lo[j] = unit(a, -PI, PI),
                    RangeIn::Upper(b) => hi[j] = unit(b, -PI, PI),
                    RangeIn::Both(a, b) => (lo[j], hi[j]) = (unit(a, -PI, PI), unit(b, -PI, PI)),
                }
            }
            (lo, hi)
        });
        for w in &self.wild {
            match *w {
                WildParam::Length(j, v) => lengths[usize::from(j) % 4] = v.value(),
                WildParam::Radius(j, v) => radii[usize::from(j) % 4] = v.value(),
                WildParam::Angle(j, v) => q[usize::from(j) % 4] = v.value(),
                WildParam::Motion(j, v) => dq[usize::from(j) % 4] = v.value(),
                WildParam::RangeLo(j, v) => {
                    if let Some((lo, _)) = ranges.as_mut() {
                        lo[usize::from(j) % 4] = v.value();
                    }
                }
                WildParam::RangeHi(j, v) => {
                    if let Some((_, hi)) = ranges.as_mut() {
                        hi[usize::from(j) % 4] = v.value();
                    }
                }
                WildParam::Shape(..) => {}
            }
        }
        // Shapes placed against the chain at its pose (before injections): at the core's own
        // f32 points where it accepts the chain, so that ends meet exactly.
        let pts = core_points(n, &lengths, &radii, &q)
            .unwrap_or_else(|| oracle::chain_points(&lengths[..n], &q[..n]));
        let axes = oracle::links(&pts);
        let reach: f64 = lengths[..n].iter().map(|&l| f64::from(l)).sum();
        let scale = if reach.is_finite() && reach > 0.0 { reach } else { 1.0 };
        let c = |u: u16, k: f64| f64::from(unit(u, -1.0, 1.0)) * k * scale;
        // The point at `along` of link `link`, the link's unit direction and radius.
        let on_link = |link: u8, along: u16| {
            let k = usize::from(link) % n;
            let (a, b) = axes[k];
            let t = f64::from(unit(along, 0.0, 1.0));
            let x = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
            let len = oracle::dist(a, b);
            let dir = if len > 0.0 { [(b[0] - a[0]) / len, (b[1] - a[1]) / len] } else { [1.0, 0.0] };
            (x, dir, f64::from(radii[k]))
        };
        let mut shapes: Vec<RawShape> = self
            .shapes
            .iter()
            .take(MAX_INPUT_SHAPES)
            .map(|sh| match *sh {
                ShapeIn::Disc { centre, radius } => RawShape::Disc {
                    centre: [c(centre[0], 1.5) as f32, c(centre[1], 1.5) as f32],
                    radius: (f64::from(unit(radius, 0.0, 0.3)) * scale) as f32,
                },
                ShapeIn::Capsule { a, b, radius } => RawShape::Capsule {
                    a: [c(a[0], 1.5) as f32, c(a[1], 1.5) as f32],
                    b: [c(b[0], 1.5) as f32, c(b[1], 1.5) as f32],
                    radius: (f64::from(unit(radius, 0.0, 0.1)) * scale) as f32,
                },
                ShapeIn::HalfPlane { angle, length, offset } => {
                    let (phi, len) = (unit(angle, -PI, PI), 1.0 + unit(length, -1.2e-3, 1.2e-3));
                    RawShape::HalfPlane {
                        normal: [len * phi.cos(), len * phi.sin()],
                        offset: c(offset, 1.2) as f32,
                    }
                }
                ShapeIn::TouchDisc { link, along, left, gap: g, radius } => {
                    let (x, d, r) = on_link(link, along);
                    let side = if left { 1.0 } else { -1.0 };
                    let ro = f64::from(unit(radius, 0.0, 0.1)) * scale;
                    let h = r + ro + gap(g, scale);
                    RawShape::Disc {
                        centre: f32p([x[0] - side * d[1] * h, x[1] + side * d[0] * h]),
                        radius: ro as f32,
                    }
                }
                ShapeIn::TouchCapsule { link, along, angle, half, gap: g, radius, end } => {
                    let (x, d, _) = on_link(link, along);
                    let ro = f64::from(unit(radius, 0.0, 0.05)) * scale;
                    // π·t³: dense near parallel, where crossings are hardest to decide.
                    let psi = angle.map_or(0.0, |a| {
                        let t = f64::from(unit(a, -1.0, 1.0));
                        core::f64::consts::PI * t * t * t
                    });
                    let v = [d[0] * psi.cos() - d[1] * psi.sin(), d[0] * psi.sin() + d[1] * psi.cos()];
                    // The axis `gap` from the link's point along its normal: at gap 0 through
                    // it (collinear with the link when parallel).
                    let h = gap(g, scale);
                    let m = [x[0] - d[1] * h, x[1] + d[0] * h];
                    let l = f64::from(unit(half, 0.0, 0.5)) * scale;
                    let (a, b) = if end {
                        (m, [m[0] + 2.0 * l * v[0], m[1] + 2.0 * l * v[1]])
                    } else {
                        ([m[0] - l * v[0], m[1] - l * v[1]], [m[0] + l * v[0], m[1] + l * v[1]])
                    };
                    RawShape::Capsule { a: f32p(a), b: f32p(b), radius: ro as f32 }
                }
                ShapeIn::TouchPlane { link, along, angle, gap: g } => {
                    let (x, _, r) = on_link(link, along);
                    let phi = f64::from(unit(angle, -PI, PI));
                    let nrm = [phi.cos(), phi.sin()];
                    RawShape::HalfPlane {
                        normal: f32p(nrm),
                        offset: (nrm[0] * x[0] + nrm[1] * x[1] - r - gap(g, scale)) as f32,
                    }
                }
                ShapeIn::Raw { kind, values: v } => {
                    let v = v.map(Wild::value);
                    match kind % 3 {
                        0 => RawShape::Disc { centre: [v[0], v[1]], radius: v[2] },
                        1 => RawShape::Capsule { a: [v[0], v[1]], b: [v[2], v[3]], radius: v[4] },
                        _ => RawShape::HalfPlane { normal: [v[0], v[1]], offset: v[2] },
                    }
                }
            })
            .collect();
        for w in &self.wild {
            if let WildParam::Shape(i, field, v) = *w
                && !shapes.is_empty()
            {
                let k = usize::from(i) % shapes.len();
                let v = v.value();
                match (&mut shapes[k], field % 5) {
                    (RawShape::Disc { centre, .. }, f @ 0..=1) => centre[usize::from(f)] = v,
                    (RawShape::Disc { radius, .. }, _) => *radius = v,
                    (RawShape::Capsule { a, .. }, f @ 0..=1) => a[usize::from(f)] = v,
                    (RawShape::Capsule { b, .. }, f @ 2..=3) => b[usize::from(f) - 2] = v,
                    (RawShape::Capsule { radius, .. }, _) => *radius = v,
                    (RawShape::HalfPlane { normal, .. }, f @ 0..=1) => normal[usize::from(f)] = v,
                    (RawShape::HalfPlane { offset, .. }, _) => *offset = v,
                }
            }
        }
        for inj in &self.nonfinite {
            let j = usize::from(inj.joint) % 4;
            if inj.motion {
                dq[j] = inj.value.value();
            } else {
                q[j] = inj.value.value();
            }
        }
        Instance { n, lengths, radii, q, dq, ranges, shapes }
    }
}

pub fn run(input: &SceneInput) {
    count(0);
    let inst = input.decode();
    match inst.n {
        2 => check::<2>(&inst),
        3 => check::<3>(&inst),
        _ => check::<4>(&inst),
    }
}

// ---------------------------------------------------------------- S2: the documented rules

fn coord_ok(v: f32) -> bool {
    v.is_finite() && v.abs() < MAX_COORD
}

fn shape_radius_ok(r: f32) -> bool {
    r.is_finite() && (0.0..1e3).contains(&r)
}

/// What the documentation says the shape's constructor returns.
fn expected_shape(raw: &RawShape) -> Result<(), ShapeError> {
    match *raw {
        RawShape::Disc { centre, radius } => {
            if !centre.iter().all(|&v| coord_ok(v)) {
                Err(ShapeError::DiscCentre)
            } else if !shape_radius_ok(radius) {
                Err(ShapeError::DiscRadius)
            } else {
                Ok(())
            }
        }
        RawShape::Capsule { a, b, radius } => {
            if !a.iter().chain(&b).all(|&v| coord_ok(v)) {
                Err(ShapeError::CapsuleEnd)
            } else if !shape_radius_ok(radius) {
                Err(ShapeError::CapsuleRadius)
            } else {
                Ok(())
            }
        }
        RawShape::HalfPlane { normal, offset } => {
            let tol = f64::from(HalfPlane::NORMAL_TOLERANCE);
            let len = f64::from(normal[0]).hypot(f64::from(normal[1]));
            if !(normal[0].is_finite() && normal[1].is_finite() && (1.0 - tol..=1.0 + tol).contains(&len)) {
                Err(ShapeError::HalfPlaneNormal)
            } else if !coord_ok(offset) {
                Err(ShapeError::HalfPlaneOffset)
            } else {
                Ok(())
            }
        }
    }
}

/// A normal whose length is within f64 rounding of the tolerance's edge: either answer is
/// the documented one.
fn normal_at_the_edge(raw: &RawShape) -> bool {
    let RawShape::HalfPlane { normal, .. } = *raw else { return false };
    let tol = f64::from(HalfPlane::NORMAL_TOLERANCE);
    let len = f64::from(normal[0]).hypot(f64::from(normal[1]));
    (len - (1.0 - tol)).abs() < 1e-12 || (len - (1.0 + tol)).abs() < 1e-12
}

/// Builds the shape with its constructor and checks S2 on it.
fn make_shape(raw: &RawShape) -> Option<Shape> {
    let got: Result<Shape, ConfigError> = match *raw {
        RawShape::Disc { centre, radius } => Disc::new(centre, radius).map(Shape::from),
        RawShape::Capsule { a, b, radius } => Capsule::new(a, b, radius).map(Shape::from),
        RawShape::HalfPlane { normal, offset } => HalfPlane::new(normal, offset).map(Shape::from),
    };
    let want = expected_shape(raw);
    match (&got, want) {
        (Ok(_), Ok(())) => {}
        (Err(e), Err(w)) => assert_eq!(*e, ConfigError::Shape(w), "S2: {raw:?} refused with the wrong error"),
        _ if normal_at_the_edge(raw) => {}
        _ => panic!("S2: {raw:?}: constructor gave {got:?}, the documentation {want:?}"),
    }
    let shape = got.ok()?;
    let bits = |p: [f32; 2]| p.map(f32::to_bits);
    match (shape, *raw) {
        (Shape::Disc(d), RawShape::Disc { centre, radius }) => {
            assert_eq!(bits(d.centre()), bits(centre), "S2: disc centre changed");
            assert_eq!(d.radius().to_bits(), radius.to_bits(), "S2: disc radius changed");
        }
        (Shape::Capsule(c), RawShape::Capsule { a, b, radius }) => {
            assert_eq!((bits(c.a()), bits(c.b())), (bits(a), bits(b)), "S2: capsule ends changed");
            assert_eq!(c.radius().to_bits(), radius.to_bits(), "S2: capsule radius changed");
        }
        (Shape::HalfPlane(h), RawShape::HalfPlane { normal, offset }) => {
            assert_eq!(h.offset().to_bits(), offset.to_bits(), "S2: half-plane offset changed");
            let m = h.normal().map(f64::from);
            let n = normal.map(f64::from);
            let ln = n[0].hypot(n[1]);
            assert!(
                (m[0].hypot(m[1]) - 1.0).abs() < 2.0 * U,
                "S2: {raw:?}: normal {m:?} is not a unit vector"
            );
            assert!(
                (m[0] * n[1] - m[1] * n[0]).abs() / ln < 2.0 * U && m[0] * n[0] + m[1] * n[1] > 0.0,
                "S2: {raw:?}: normal {m:?} turned"
            );
            if n[0] * n[0] + n[1] * n[1] == 1.0 {
                assert_eq!(bits(h.normal()), bits(normal), "S2: a unit normal was not kept bit for bit");
            }
        }
        (s, r) => panic!("S2: {r:?} built as {s:?}"),
    }
    Some(shape)
}

fn expected_chain(lengths: &[f32], radii: &[f32]) -> Result<(), ConfigError> {
    let first = (0..lengths.len()).find(|&j| {
        let (l, r) = (lengths[j], radii[j]);
        !(l.is_finite() && l > 0.0 && l < 100.0 && r.is_finite() && (0.0..100.0).contains(&r))
    });
    first.map_or(Ok(()), |link| Err(ConfigError::ChainLink { link }))
}

// `!(lo < hi)`, not `lo >= hi`: a NaN bound is refused too.
#[allow(clippy::neg_cmp_op_on_partial_ord)]
fn expected_ranges(lo: &[f32], hi: &[f32]) -> Result<(), ConfigError> {
    (0..lo.len()).find(|&j| !(lo[j] < hi[j])).map_or(Ok(()), |joint| Err(ConfigError::JointRange { joint }))
}

// ---------------------------------------------------------------- the properties

/// The rustdoc's bound on a link end point's error: `(5N + 2)·u·reach`.
fn point_tolerance(n: usize, reach: f64) -> f64 {
    (5 * n + 2) as f64 * U * reach + UNDERFLOW
}

/// The bound on the f32 clearance's error (`hcmpc-core`'s scene tests): the points' bound
/// (a shape's clearance is 1-Lipschitz in them) plus about 16 roundings at the largest
/// magnitude involved (differences, projection, square root, the two radius subtractions,
/// the normal's normalisation). The magnitude: the chain's reach plus its largest radius,
/// or a shape's largest coordinate plus its radius (a wall's offset).
pub fn tolerance(n: usize, lengths: &[f32], radii: &[f32], shapes: &[RawShape]) -> f64 {
    let reach: f64 = lengths.iter().map(|&l| f64::from(l)).sum();
    let chain = reach + radii.iter().map(|&r| f64::from(r)).fold(0.0, f64::max);
    let extent = shapes.iter().map(RawShape::extent).fold(chain, f64::max);
    point_tolerance(n, reach) + 16.0 * extent * U
}

/// The chain's own (shape, link) clearances in scan order, from its f32 points.
fn pairs<const N: usize>(g: &ChainGeometry<N>, points: &[[f32; 2]; N], scene: &[Shape]) -> Vec<f32> {
    let mut out = Vec::with_capacity(scene.len() * N);
    for s in scene {
        let mut start = [0.0f32; 2];
        for (end, r) in points.iter().zip(g.radii()) {
            out.push(s.clearance(start, *end, r));
            start = *end;
        }
    }
    out
}

fn check<const N: usize>(inst: &Instance) {
    let lengths: [f32; N] = core::array::from_fn(|j| inst.lengths[j]);
    let radii: [f32; N] = core::array::from_fn(|j| inst.radii[j]);
    let q: [f32; N] = core::array::from_fn(|j| inst.q[j]);
    let dq: [f32; N] = core::array::from_fn(|j| inst.dq[j]);

    // S2: chain, shapes, scene, ranges.
    let chain = ChainGeometry::new(lengths, radii);
    assert_eq!(chain.map(|_| ()), expected_chain(&lengths, &radii), "S2: chain {lengths:?} {radii:?}");
    if let Ok(g) = &chain {
        assert_eq!(g.lengths().map(f32::to_bits), lengths.map(f32::to_bits), "S2: lengths changed");
        assert_eq!(g.radii().map(f32::to_bits), radii.map(f32::to_bits), "S2: radii changed");
    }
    let mut accepted = Vec::new();
    for raw in &inst.shapes {
        if let Some(s) = make_shape(raw) {
            accepted.push((s, *raw));
        }
    }
    let all: Vec<Shape> = accepted.iter().map(|a| a.0).collect();
    let checked = Scene8::new_checked(&all);
    if all.len() > MAX_SHAPES {
        assert_eq!(checked, Err(ConfigError::TooManyShapes), "S2: {} shapes accepted", all.len());
    } else {
        assert_eq!(
            checked.as_ref().map(Scene8::as_slice),
            Ok(&all[..]),
            "S2: new_checked changed the shapes"
        );
    }
    let mut pushed = Scene8::new();
    for (i, s) in all.iter().enumerate() {
        let r = pushed.push(*s);
        assert_eq!(r.is_ok(), i < MAX_SHAPES, "S2: push of shape {i} gave {r:?}");
    }
    let kept = &accepted[..all.len().min(MAX_SHAPES)];
    assert_eq!(pushed.as_slice(), &all[..kept.len()], "S2: push changed the shapes");
    let scene = pushed.as_slice();
    let raws: Vec<RawShape> = kept.iter().map(|a| a.1).collect();

    let ranges = inst.ranges.map(|(lo, hi)| {
        let (lo, hi): ([f32; N], [f32; N]) =
            (core::array::from_fn(|j| lo[j]), core::array::from_fn(|j| hi[j]));
        let r = JointRanges::new(lo, hi);
        assert_eq!(r.map(|_| ()), expected_ranges(&lo, &hi), "S2: ranges {lo:?} {hi:?}");
        for j in 0..N {
            let one = JointRange::new(lo[j], hi[j]);
            assert_eq!(one.is_ok(), lo[j] < hi[j], "S2: range {} {}", lo[j], hi[j]);
            if let Ok(one) = one {
                assert_eq!((one.lo().to_bits(), one.hi().to_bits()), (lo[j].to_bits(), hi[j].to_bits()));
                assert_eq!(one.is_limited(), lo[j].is_finite() || hi[j].is_finite());
            } else {
                assert_eq!(one, Err(ConfigError::JointRange { joint: 0 }));
            }
        }
        (r.ok(), lo, hi)
    });
    if let Some((Some(r), lo, hi)) = &ranges {
        check_ranges(r, lo, hi, &q, &dq);
    }

    // S6: the 2-link arm (whether the chain is accepted or not).
    if N == 2 && radii[0].to_bits() == radii[1].to_bits() {
        check_arm(&lengths, radii[0], &q, &dq, &chain, &inst.shapes);
    }

    let Ok(g) = chain else { return };
    count(1);
    let trig = chain_trig(&q);
    let c = g.clearance(&q, &trig, scene);
    let near = g.clearance_nearest(&q, &trig, scene);
    // S4: the same bits, for any pose.
    assert_eq!(near.clearance.to_bits(), c.to_bits(), "S4: clearance_nearest {near:?} vs clearance {c}");
    check_chain_sweep_bound(&g, &dq);

    if !q.iter().all(|v| v.is_finite()) {
        // S5.
        count(6);
        assert!(c.is_nan(), "S5: {q:?} gave clearance {c}");
        assert!(g.clearance(&q, &trig, &[]).is_nan(), "S5: {q:?} gave a number for the empty scene");
        assert!(near.clearance.is_nan() && near.contact.is_none(), "S5: {q:?} gave {near:?}");
        return;
    }

    let points = g.points(&trig);
    let values = pairs(&g, &points, scene);
    // S4: the contact.
    match near.contact {
        None => assert!(scene.is_empty() && c == f32::INFINITY, "S4: no contact for {near:?}"),
        Some(k) => {
            count(3);
            assert!(k.shape < scene.len() && k.link < N, "S4: contact {k:?} out of range");
            let at = k.shape * N + k.link;
            assert_eq!(values[at].to_bits(), c.to_bits(), "S4: contact {k:?} has {} not {c}", values[at]);
            assert!(values.iter().all(|v| *v >= c), "S4: a pair below {c}: {values:?}");
            assert!(values[..at].iter().all(|v| v.to_bits() != c.to_bits()), "S4: {k:?} is not the first");
        }
    }
    if scene.is_empty() {
        assert_eq!(c, f32::INFINITY, "S4: empty scene gave {c}");
    }

    if !q.iter().all(|v| v.abs() <= ANGLE_BOX) {
        return;
    }
    // S3: the points, reach and clearance against the oracle.
    count(2);
    let reach: f64 = lengths.iter().map(|&l| f64::from(l)).sum();
    let r = f64::from(g.reach());
    assert!((r - reach).abs() <= N as f64 * U * reach, "S3: reach {r} vs {reach}");
    let want_points = oracle::chain_points(&lengths, &q);
    let ptol = point_tolerance(N, reach);
    for (j, (p, w)) in points.iter().zip(&want_points).enumerate() {
        let e = oracle::dist([f64::from(p[0]), f64::from(p[1])], *w);
        assert!(e <= ptol, "S3: point {j} at {q:?}: {p:?} vs {w:?}, error {e:e} > {ptol:e}");
        worst(0, e / ptol);
    }
    let tol = tolerance(N, &lengths, &radii, &raws);
    let want = oracle::clearance(&lengths, &radii, &q, &raws);
    if scene.is_empty() {
        assert_eq!(want, f64::INFINITY);
    } else {
        let e = (f64::from(c) - want).abs();
        worst(1, e / tol);
        assert!(
            e <= tol,
            "S3: clearance at {q:?} is {c}, the oracle's {want}: error {e:e} > {tol:e} \
             (pairs {values:?}, oracle {:?}, shapes {raws:?})",
            oracle::pair_clearances(&lengths, &radii, &q, &raws)
        );
    }

    // S7: the clearance along q + u·dq.
    if !dq.iter().all(|v| v.is_finite()) || scene.is_empty() {
        return;
    }
    for k in 1..=8u8 {
        let u = f32::from(k) / 8.0;
        let qu: [f32; N] = core::array::from_fn(|j| q[j] + u * dq[j]);
        if !qu.iter().all(|v| v.is_finite() && v.abs() <= ANGLE_BOX) {
            continue;
        }
        count(5);
        // The motion made in f32, `q_u − q`, itself rounded (relative error u).
        let made: [f32; N] = core::array::from_fn(|j| qu[j] - q[j]);
        let cu = g.clearance(&qu, &chain_trig(&qu), scene);
        let b = f64::from(g.sweep_bound(&made)) * (1.0 + (4 * N + 2) as f64 * U);
        let change = (f64::from(cu) - f64::from(c)).abs();
        worst(2, change / (b + 2.0 * tol));
        assert!(
            change <= b + 2.0 * tol,
            "S7: from {q:?} to {qu:?} the clearance went {c} -> {cu}, more than the bound {b} + {}",
            2.0 * tol
        );
    }
}

/// S7: the chain's sweep bound against the closed form.
fn check_chain_sweep_bound<const N: usize>(g: &ChainGeometry<N>, dq: &[f32; N]) {
    let got = g.sweep_bound(dq);
    let want = oracle::sweep_bound(&g.lengths(), dq);
    if want.is_nan() {
        assert!(got.is_nan(), "S7: sweep_bound({dq:?}) = {got}, not NaN");
    } else if want > f64::from(f32::MAX) * (1.0 - 2.0 * N as f64 * U) {
        assert!(f64::from(got) >= f64::from(f32::MAX) * (1.0 - 2.0 * N as f64 * U), "S7: {got} vs {want}");
    } else {
        let tol = 2.0 * N as f64 * U * want + 8.0 * f64::from(f32::from_bits(1));
        assert!(
            (f64::from(got) - want).abs() <= tol,
            "S7: sweep_bound({dq:?}) = {got}, the closed form {want}"
        );
    }
}

/// S5, S7 for joint ranges.
fn check_ranges<const N: usize>(
    r: &JointRanges<N>,
    lo: &[f32; N],
    hi: &[f32; N],
    q: &[f32; N],
    dq: &[f32; N],
) {
    let m = r.margin(q);
    if !q.iter().all(|v| v.is_finite()) {
        assert!(m.is_nan(), "S5: margin of {q:?} is {m}");
    } else {
        let want = oracle::range_margin(lo, hi, q);
        assert!(
            m.to_bits() == (want as f32).to_bits() || (f64::from(m) - want).abs() <= U * want.abs(),
            "S7: margin of {q:?} in {lo:?}..{hi:?} is {m}, the oracle's {want}"
        );
    }
    let limited = |j: usize| lo[j].is_finite() || hi[j].is_finite();
    let b = r.sweep_bound(dq);
    if (0..N).any(|j| limited(j) && dq[j].is_nan()) {
        assert!(b.is_nan(), "S7: range sweep_bound({dq:?}) = {b}, not NaN");
    } else {
        let want = (0..N).filter(|&j| limited(j)).map(|j| dq[j].abs()).fold(0.0f32, f32::max);
        assert_eq!(b.to_bits(), want.to_bits(), "S7: range sweep_bound({dq:?}) = {b}, not {want}");
    }
    if !(q.iter().chain(dq).all(|v| v.is_finite()) && m.is_finite()) {
        return;
    }
    for k in 1..=8u8 {
        let u = f32::from(k) / 8.0;
        let qu: [f32; N] = core::array::from_fn(|j| q[j] + u * dq[j]);
        let mu = r.margin(&qu);
        if !mu.is_finite() {
            continue;
        }
        let made: [f32; N] = core::array::from_fn(|j| qu[j] - q[j]);
        let bound = f64::from(r.sweep_bound(&made)) * (1.0 + 2.0 * U);
        let tol = U * (oracle::range_margin(lo, hi, q).abs() + oracle::range_margin(lo, hi, &qu).abs());
        let change = (f64::from(mu) - f64::from(m)).abs();
        assert!(change <= bound + tol, "S7: margin {m} -> {mu} from {q:?} to {qu:?}, bound {bound}");
    }
}

/// S6: the 2-link chain of equal radii is the arm, bit for bit.
fn check_arm<const N: usize>(
    lengths: &[f32; N],
    radius: f32,
    q: &[f32; N],
    dq: &[f32; N],
    chain: &Result<ChainGeometry<N>, ConfigError>,
    shapes: &[RawShape],
) {
    let arm = ArmGeometry::new(lengths[0], lengths[1], radius);
    assert_eq!(arm.is_ok(), chain.is_ok(), "S6: arm {arm:?} vs chain {chain:?}");
    // Every disc: Obstacle::new accepts exactly what Disc::new accepts.
    let mut obstacles = Vec::new();
    for raw in shapes {
        if let RawShape::Disc { centre, radius } = *raw {
            let o = Obstacle::new(centre, radius);
            assert_eq!(o.is_ok(), Disc::new(centre, radius).is_ok(), "S6: obstacle {o:?} vs disc {raw:?}");
            obstacles.extend(o);
        }
    }
    let from = Scene8::from_obstacles(&obstacles);
    if obstacles.len() > MAX_SHAPES {
        assert_eq!(from, Err(ConfigError::TooManyShapes));
        obstacles.truncate(MAX_SHAPES);
    }
    let scene = Scene8::from_obstacles(&obstacles).expect("S6: from_obstacles refused checked obstacles");
    for (s, o) in scene.as_slice().iter().zip(&obstacles) {
        assert_eq!(*s, Shape::Disc(Disc::new(o.centre(), o.radius()).unwrap()), "S6: from_obstacles");
    }
    let (Ok(arm), Ok(g)) = (arm, chain) else { return };
    count(4);
    let g2 = ChainGeometry::from(arm);
    assert_eq!(g2.lengths().map(f32::to_bits)[..], g.lengths().map(f32::to_bits)[..]);
    assert_eq!(g2.radii().map(f32::to_bits)[..], g.radii().map(f32::to_bits)[..]);
    let (q2, dq2) = ([q[0], q[1]], [dq[0], dq[1]]);
    let at = arm::trig(q2);
    let t = chain_trig(&q2);
    assert_eq!(
        t.as_flattened().iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        at.map(f32::to_bits),
        "S6: trig"
    );
    let (e, tip) = arm.kinematics_from(at);
    let [pe, pt] = g2.points(&t);
    assert_eq!(
        (pe.map(f32::to_bits), pt.map(f32::to_bits)),
        (e.map(f32::to_bits), tip.map(f32::to_bits)),
        "S6: points at {q2:?}"
    );
    assert_eq!(g2.sweep_bound(&dq2).to_bits(), arm.sweep_bound(dq2).to_bits(), "S6: sweep_bound({dq2:?})");
    let want = arm.clearance_from(q2, at, &obstacles);
    let got = g2.clearance(&q2, &t, scene.as_slice());
    assert_eq!(got.to_bits(), want.to_bits(), "S6: clearance at {q2:?}: chain {got}, arm {want}");
    let near = g2.clearance_nearest(&q2, &t, scene.as_slice());
    assert_eq!(near.clearance.to_bits(), want.to_bits(), "S6: clearance_nearest at {q2:?}");
}

/// Whether `ChainGeometry::new` accepts the instance's chain (for the seed generator's
/// signatures).
pub fn chain_accepted(inst: &Instance) -> bool {
    let n = inst.n;
    expected_chain(&inst.lengths[..n], &inst.radii[..n]).is_ok()
}
