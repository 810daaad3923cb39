//! The shapes of a scene and the signed distance from one link's capsule to each.
//!
//! A link is a capsule: the segment `a`–`b` (its axis) with a radius `r`. Each shape's
//! `clearance(a, b, r)` is the signed distance between the capsule's surface and the
//! shape's: negative means penetration. NaN in gives NaN out ([`min_nan`]).
//!
//! Every such distance is 1-Lipschitz in the axis points: if no point of the axis moves by
//! more than `B`, the clearance changes by at most `B` (a distance between sets changes by
//! at most the Hausdorff distance the set moved; `n·p` with `|n| = 1` by at most `|Δp|`).
//! This is why one sweep bound on the axis serves every shape
//! ([`ChainGeometry::sweep_bound`](super::ChainGeometry::sweep_bound)).

use crate::arm::{MAX_COORD, Point, min_nan, segment_distance};
use crate::error::{ConfigError, ShapeError};

/// The largest radius (exclusive) of a disc or a capsule, m: the bound of an obstacle's.
const MAX_RADIUS: f32 = 1e3;

const fn point_ok(p: Point) -> bool {
    p[0].is_finite() && p[1].is_finite() && p[0].abs() < MAX_COORD && p[1].abs() < MAX_COORD
}

const fn radius_ok(r: f32) -> bool {
    r.is_finite() && 0.0 <= r && r < MAX_RADIUS
}

/// A disc: a sphere obstacle seen in the arm's plane (what [`crate::arm::Obstacle`] is).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(C)]
pub struct Disc {
    centre: Point,
    radius: f32,
}

impl Disc {
    /// Checked: finite centre, each coordinate within 1 km ([`MAX_COORD`], exclusive); finite
    /// radius in [0, 1000) m. A `const fn`, so a firmware's scene is checked at compile time.
    pub const fn new(centre: Point, radius: f32) -> Result<Self, ConfigError> {
        if !point_ok(centre) {
            Err(ConfigError::Shape(ShapeError::DiscCentre))
        } else if !radius_ok(radius) {
            Err(ConfigError::Shape(ShapeError::DiscRadius))
        } else {
            Ok(Self { centre, radius })
        }
    }
    /// Centre.
    pub const fn centre(&self) -> Point {
        self.centre
    }
    /// Radius.
    pub const fn radius(&self) -> f32 {
        self.radius
    }
    /// Signed distance to the capsule `a`–`b` of radius `r`: `dist(centre, segment) − radius − r`
    /// (the operations of [`crate::arm::ArmGeometry::clearance_from`] for one link).
    #[inline]
    pub fn clearance(&self, a: Point, b: Point, r: f32) -> f32 {
        segment_distance(a, b, self.centre) - self.radius - r
    }
}

/// A capsule: the segment `a`–`b` with a radius (a bar, a table's edge seen end on). `a = b`
/// is a disc.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(C)]
pub struct Capsule {
    a: Point,
    b: Point,
    radius: f32,
}

impl Capsule {
    /// Checked: finite ends, each coordinate within 1 km ([`MAX_COORD`], exclusive); finite
    /// radius in [0, 1000) m. A `const fn`.
    pub const fn new(a: Point, b: Point, radius: f32) -> Result<Self, ConfigError> {
        if !(point_ok(a) && point_ok(b)) {
            Err(ConfigError::Shape(ShapeError::CapsuleEnd))
        } else if !radius_ok(radius) {
            Err(ConfigError::Shape(ShapeError::CapsuleRadius))
        } else {
            Ok(Self { a, b, radius })
        }
    }
    /// One end of the axis.
    pub const fn a(&self) -> Point {
        self.a
    }
    /// The other end of the axis.
    pub const fn b(&self) -> Point {
        self.b
    }
    /// Radius.
    pub const fn radius(&self) -> f32 {
        self.radius
    }
    /// Signed distance to the capsule `a`–`b` of radius `r`: the distance between the two
    /// axes ([`segment_segment_distance`]) `− radius − r`.
    #[inline]
    pub fn clearance(&self, a: Point, b: Point, r: f32) -> f32 {
        segment_segment_distance(a, b, self.a, self.b) - self.radius - r
    }
}

/// A half-plane: a wall or the floor. The free side is `normal·p >= offset`; the wall's
/// surface is the line `normal·p = offset`, `offset` its signed distance from the base along
/// the unit `normal`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(C)]
pub struct HalfPlane {
    normal: Point,
    offset: f32,
}

impl HalfPlane {
    /// How far from 1 the length of a given normal may be: a normal written to a few
    /// decimals (`[0.7071, 0.7071]`) is meant as a unit one, a normal further off is a mistake.
    pub const NORMAL_TOLERANCE: f32 = 1e-3;

    /// Checked: a finite `normal` whose length is 1 within [`NORMAL_TOLERANCE`](Self::NORMAL_TOLERANCE)
    /// (so not zero), and a finite `offset` within 1 km ([`MAX_COORD`], exclusive). The normal
    /// is divided by its length (the result is a unit vector to f32 rounding; a unit normal
    /// such as `[0, 1]` is kept bit for bit) and the offset is kept: it stays the distance of
    /// the wall from the base. A `const fn`.
    pub const fn new(normal: Point, offset: f32) -> Result<Self, ConfigError> {
        let [nx, ny] = normal;
        if !(nx.is_finite() && ny.is_finite()) {
            return Err(ConfigError::Shape(ShapeError::HalfPlaneNormal));
        }
        let (x, y) = (nx as f64, ny as f64);
        let s = x * x + y * y;
        let (lo, hi) = (1.0 - Self::NORMAL_TOLERANCE as f64, 1.0 + Self::NORMAL_TOLERANCE as f64);
        if !(lo * lo <= s && s <= hi * hi) {
            return Err(ConfigError::Shape(ShapeError::HalfPlaneNormal));
        }
        if !(offset.is_finite() && offset.abs() < MAX_COORD) {
            return Err(ConfigError::Shape(ShapeError::HalfPlaneOffset));
        }
        // sqrt(s) by Newton's iteration from 1 (`const`, no libm): |sqrt(s) − 1| <= 1e-3, and
        // the error squares each step (5e-7, 1e-13, 1e-26), so four steps reach f64 rounding.
        let mut len = 1.0f64;
        let mut i = 0;
        while i < 4 {
            len = 0.5 * (len + s / len);
            i += 1;
        }
        Ok(Self { normal: [(x / len) as f32, (y / len) as f32], offset })
    }
    /// The unit normal, pointing to the free side.
    pub const fn normal(&self) -> Point {
        self.normal
    }
    /// The wall's signed distance from the base along the normal.
    pub const fn offset(&self) -> f32 {
        self.offset
    }
    /// Signed distance to the capsule `a`–`b` of radius `r`:
    /// `min(normal·a, normal·b) − offset − r` (a linear function is least at an end).
    #[inline]
    pub fn clearance(&self, a: Point, b: Point, r: f32) -> f32 {
        min_nan(self.height(a), self.height(b)) - self.offset - r
    }
    #[inline(always)]
    fn height(&self, p: Point) -> f32 {
        self.normal[0] * p[0] + self.normal[1] * p[1]
    }
}

/// One shape of a scene.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Shape {
    /// A disc (a sphere obstacle).
    Disc(Disc),
    /// A segment with a radius.
    Capsule(Capsule),
    /// A wall.
    HalfPlane(HalfPlane),
}

impl Shape {
    /// Signed distance to the capsule `a`–`b` of radius `r` (the shape's own `clearance`).
    #[inline]
    pub fn clearance(&self, a: Point, b: Point, r: f32) -> f32 {
        match self {
            Shape::Disc(s) => s.clearance(a, b, r),
            Shape::Capsule(s) => s.clearance(a, b, r),
            Shape::HalfPlane(s) => s.clearance(a, b, r),
        }
    }
}

impl From<Disc> for Shape {
    fn from(s: Disc) -> Self {
        Shape::Disc(s)
    }
}

impl From<Capsule> for Shape {
    fn from(s: Capsule) -> Self {
        Shape::Capsule(s)
    }
}

impl From<HalfPlane> for Shape {
    fn from(s: HalfPlane) -> Self {
        Shape::HalfPlane(s)
    }
}

/// The distance between the segments `a`–`b` and `c`–`d`: 0 when they cross, otherwise the
/// least distance from an end of one to the other (in the plane, two segments that do not
/// meet are nearest at an end of one of them). NaN in gives NaN out.
///
/// Whether they cross is decided by the signs of four orientations, evaluated in f64 from
/// the f32 coordinates (differences and products there carry about 2^-52 relative error): a
/// crossing misjudged as none has an end within about 2^-26 of the segments' length from
/// the other segment, below f32's own rounding of the ends' distances.
#[inline]
pub fn segment_segment_distance(a: Point, b: Point, c: Point, d: Point) -> f32 {
    let crosses = opposite(orient(a, b, c), orient(a, b, d)) && opposite(orient(c, d, a), orient(c, d, b));
    if crosses {
        0.0
    } else {
        min_nan(
            min_nan(segment_distance(c, d, a), segment_distance(c, d, b)),
            min_nan(segment_distance(a, b, c), segment_distance(a, b, d)),
        )
    }
}

/// `(p − o) × (q − o)`: positive when `q` is left of the line from `o` through `p`.
#[inline(always)]
fn orient(o: Point, p: Point, q: Point) -> f64 {
    let (ox, oy) = (o[0] as f64, o[1] as f64);
    (p[0] as f64 - ox) * (q[1] as f64 - oy) - (p[1] as f64 - oy) * (q[0] as f64 - ox)
}

/// Strictly opposite signs (false for a zero or a NaN).
#[inline(always)]
fn opposite(x: f64, y: f64) -> bool {
    (x < 0.0 && y > 0.0) || (x > 0.0 && y < 0.0)
}
