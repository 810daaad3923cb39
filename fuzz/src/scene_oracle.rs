//! An f64 oracle for the scene module (`hcmpc_core::scene`), written independently of it.
//!
//! * **Chain points**: absolute link angles as cumulative sums `θ_j = q_0 + … + q_j` of the
//!   f32 joint angles widened to f64, `p_j = p_{j−1} + l_j (cos θ_j, sin θ_j)` with
//!   `f64::cos`/`sin` (glibc reduces any argument exactly). The sum of at most four f32 angles
//!   below 2^20 rad is off the exact one by at most ~4·2^-53·2^20 ≈ 5e-10 rad, so a point is
//!   off by at most that times the reach: far below the f32 tolerance the properties allow.
//!   (The core turns each link's direction by the angle-sum identity instead.)
//! * **Distances**: point to segment by the clamped projection; segment to segment by a
//!   golden-section search of `s ↦ dist(a + s(b − a), cd)`, which is convex (the distance to
//!   a convex set along a line), plus both ends: no orientation test, so a crossing is found
//!   as a distance that shrinks to 0. Half-planes: the least height of the segment's ends
//!   over the line, with the normal as given normalised here in f64.
//! * **Sweep bound and joint-range margins**: the closed forms, in f64.

/// A point in f64.
pub type P64 = [f64; 2];

/// The end point of each link of a chain at joint angles `q` (base at the origin).
pub fn chain_points(lengths: &[f32], q: &[f32]) -> Vec<P64> {
    let (mut theta, mut p) = (0.0f64, [0.0f64; 2]);
    lengths
        .iter()
        .zip(q)
        .map(|(&l, &q)| {
            theta += f64::from(q);
            let l = f64::from(l);
            p = [p[0] + l * theta.cos(), p[1] + l * theta.sin()];
            p
        })
        .collect()
}

/// Each link's axis `(start, end)`, from the base.
pub fn links(points: &[P64]) -> Vec<(P64, P64)> {
    let mut start = [0.0f64; 2];
    points
        .iter()
        .map(|&end| {
            let s = start;
            start = end;
            (s, end)
        })
        .collect()
}

fn lerp(a: P64, b: P64, s: f64) -> P64 {
    [a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])]
}

/// Euclidean distance.
pub fn dist(a: P64, b: P64) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Distance from `p` to the segment `a`–`b` (the clamped projection).
pub fn point_segment(p: P64, a: P64, b: P64) -> f64 {
    let d = [b[0] - a[0], b[1] - a[1]];
    let len2 = d[0] * d[0] + d[1] * d[1];
    if len2 == 0.0 {
        return dist(p, a);
    }
    let t = (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / len2).clamp(0.0, 1.0);
    dist(p, lerp(a, b, t))
}

/// Distance between the segments `a`–`b` and `c`–`d`: golden-section search along `a`–`b`
/// (80 steps shrink the bracket to 0.618^80 ≈ 2e-17 of the segment), and both ends.
pub fn segment_segment(a: P64, b: P64, c: P64, d: P64) -> f64 {
    let f = |s: f64| point_segment(lerp(a, b, s), c, d);
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    let (mut x1, mut x2) = (hi - g * (hi - lo), lo + g * (hi - lo));
    let (mut f1, mut f2) = (f(x1), f(x2));
    for _ in 0..80 {
        if f1 <= f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - g * (hi - lo);
            f1 = f(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + g * (hi - lo);
            f2 = f(x2);
        }
    }
    f1.min(f2).min(f(0.0)).min(f(1.0)).min(point_segment(c, a, b)).min(point_segment(d, a, b))
}

/// A shape with the values its constructor was given (the half-plane's normal before the
/// core normalises it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RawShape {
    Disc { centre: [f32; 2], radius: f32 },
    Capsule { a: [f32; 2], b: [f32; 2], radius: f32 },
    HalfPlane { normal: [f32; 2], offset: f32 },
}

fn to64(p: [f32; 2]) -> P64 {
    [f64::from(p[0]), f64::from(p[1])]
}

impl RawShape {
    /// Signed distance from the capsule `a`–`b` of radius `r` to the shape.
    pub fn clearance(&self, a: P64, b: P64, r: f64) -> f64 {
        match *self {
            RawShape::Disc { centre, radius } => point_segment(to64(centre), a, b) - f64::from(radius) - r,
            RawShape::Capsule { a: ca, b: cb, radius } => {
                segment_segment(a, b, to64(ca), to64(cb)) - f64::from(radius) - r
            }
            RawShape::HalfPlane { normal, offset } => {
                let n = to64(normal);
                let len = n[0].hypot(n[1]);
                let h = |p: P64| (n[0] * p[0] + n[1] * p[1]) / len;
                h(a).min(h(b)) - f64::from(offset) - r
            }
        }
    }

    /// The largest magnitude the shape brings into the f32 arithmetic (coordinates plus
    /// radius, or the wall's offset).
    pub fn extent(&self) -> f64 {
        let m = |p: [f32; 2]| f64::from(p[0].abs().max(p[1].abs()));
        match *self {
            RawShape::Disc { centre, radius } => m(centre) + f64::from(radius),
            RawShape::Capsule { a, b, radius } => m(a).max(m(b)) + f64::from(radius),
            RawShape::HalfPlane { offset, .. } => f64::from(offset.abs()),
        }
    }
}

/// Every (shape, link) clearance of a chain at `q`, shapes in order, links from the base.
pub fn pair_clearances(lengths: &[f32], radii: &[f32], q: &[f32], shapes: &[RawShape]) -> Vec<f64> {
    let axes = links(&chain_points(lengths, q));
    shapes
        .iter()
        .flat_map(|s| axes.iter().zip(radii).map(move |((a, b), &r)| s.clearance(*a, *b, f64::from(r))))
        .collect()
}

/// The chain's clearance: the least pair clearance, `+∞` for no shape.
pub fn clearance(lengths: &[f32], radii: &[f32], q: &[f32], shapes: &[RawShape]) -> f64 {
    pair_clearances(lengths, radii, q, shapes).into_iter().fold(f64::INFINITY, f64::min)
}

/// `Σ_j |dq_j| · Σ_{k>=j} l_k`.
pub fn sweep_bound(lengths: &[f32], dq: &[f32]) -> f64 {
    (0..lengths.len())
        .map(|j| f64::from(dq[j]).abs() * lengths[j..].iter().map(|&l| f64::from(l)).sum::<f64>())
        .sum()
}

/// The least margin `min(q_j − lo_j, hi_j − q_j)` over the joints (an infinite bound gives
/// an infinite margin on its side), `+∞` when no joint is limited.
pub fn range_margin(lo: &[f32], hi: &[f32], q: &[f32]) -> f64 {
    (0..q.len())
        .map(|j| {
            let q = f64::from(q[j]);
            (q - f64::from(lo[j])).min(f64::from(hi[j]) - q)
        })
        .fold(f64::INFINITY, f64::min)
}
