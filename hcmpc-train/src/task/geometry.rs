//! The arm's shape in the plane and its clearance to circular obstacles: the simulator's own
//! ground truth of the constraint, independent of the core's safety filter so that a bug in
//! one is caught by the other.

/// A circular (in 3D: spherical) obstacle in the arm's plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Obstacle {
    /// Centre, x, m.
    pub x: f64,
    /// Centre, y, m.
    pub y: f64,
    /// Radius, m.
    pub radius: f64,
}

/// Lengths and thickness of the two links: link 1 is the capsule from the shoulder (origin)
/// to the elbow, link 2 the capsule from the elbow to the fingertip. Link 2's end cap covers
/// the fingertip sphere (same radius), so "the fingertip penetrates" is included.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmGeometry {
    /// Shoulder-elbow length, m.
    pub l1: f64,
    /// Elbow-fingertip length, m.
    pub l2: f64,
    /// Radius of both link capsules (and of the fingertip sphere), m.
    pub capsule_radius: f64,
}

impl Default for ArmGeometry {
    fn default() -> Self {
        Self { l1: 0.1, l2: 0.11, capsule_radius: 0.01 }
    }
}

impl ArmGeometry {
    /// Elbow and fingertip positions: `elbow = l1 (cos q1, sin q1)`,
    /// `tip = elbow + l2 (cos(q1+q2), sin(q1+q2))`.
    #[inline]
    pub fn forward_kinematics(&self, q: [f64; 2]) -> ([f64; 2], [f64; 2]) {
        let (s1, c1) = q[0].sin_cos();
        let (s12, c12) = (q[0] + q[1]).sin_cos();
        let elbow = [self.l1 * c1, self.l1 * s1];
        (elbow, [elbow[0] + self.l2 * c12, elbow[1] + self.l2 * s12])
    }

    /// Fingertip position.
    pub fn tip(&self, q: [f64; 2]) -> [f64; 2] {
        self.forward_kinematics(q).1
    }

    /// Bound on how far any point of the arm moves between two configurations joined by a
    /// joint-space path with the given path lengths per joint: `|Δq1| (l1+l2) + |Δq2| l2`.
    #[inline]
    pub fn motion_bound(&self, dq1: f64, dq2: f64) -> f64 {
        dq1.abs() * (self.l1 + self.l2) + dq2.abs() * self.l2
    }

    /// Clearance of configuration `q`: the minimum over obstacles and both links of
    /// (distance from the obstacle centre to the link segment − obstacle radius − capsule
    /// radius). Negative means penetration; `+inf` without obstacles.
    #[inline]
    pub fn clearance(&self, q: [f64; 2], obstacles: &[Obstacle]) -> f64 {
        let (elbow, tip) = self.forward_kinematics(q);
        let mut c = f64::INFINITY;
        for o in obstacles {
            let p = [o.x, o.y];
            let d = point_segment_distance(p, [0.0, 0.0], elbow).min(point_segment_distance(p, elbow, tip));
            c = c.min(d - o.radius - self.capsule_radius);
        }
        c
    }

    /// Both inverse-kinematics solutions `(q1, q2)` placing the fingertip at `p`, or `None`
    /// when `p` is out of reach.
    pub fn inverse_kinematics(&self, p: [f64; 2]) -> Option<[[f64; 2]; 2]> {
        let r2 = p[0] * p[0] + p[1] * p[1];
        let c2 = (r2 - self.l1 * self.l1 - self.l2 * self.l2) / (2.0 * self.l1 * self.l2);
        if !(-1.0..=1.0).contains(&c2) {
            return None;
        }
        let q2 = c2.acos();
        let sol = |q2: f64| {
            let q1 = p[1].atan2(p[0]) - (self.l2 * q2.sin()).atan2(self.l1 + self.l2 * q2.cos());
            [q1, q2]
        };
        Some([sol(q2), sol(-q2)])
    }
}

/// Euclidean distance from point `p` to the segment `a`–`b`.
#[inline]
pub fn point_segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (abx, aby) = (b[0] - a[0], b[1] - a[1]);
    let (apx, apy) = (p[0] - a[0], p[1] - a[1]);
    let len2 = abx * abx + aby * aby;
    let t = if len2 > 0.0 { ((apx * abx + apy * aby) / len2).clamp(0.0, 1.0) } else { 0.0 };
    let (dx, dy) = (apx - t * abx, apy - t * aby);
    (dx * dx + dy * dy).sqrt()
}

/// Distance between point `p` and `q`.
#[inline]
pub fn distance(p: [f64; 2], q: [f64; 2]) -> f64 {
    ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt()
}
