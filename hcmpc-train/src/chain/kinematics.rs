//! Forward kinematics of the planar chain: joint, centre-of-mass and fingertip positions.

use super::description::MAX_LINKS;
use super::dynamics::{Chain, ChainError};
use super::linalg::Vector;

/// Where everything is at one configuration (world frame, m), and each link's direction.
pub(crate) struct Frames {
    /// Joint `i` at `p[i]`; `p[n]` is the fingertip.
    pub(crate) p: [[f64; 2]; MAX_LINKS + 1],
    /// Centre of mass of link `i`.
    pub(crate) c: [[f64; 2]; MAX_LINKS],
}

impl Chain {
    /// Positions at joint angles `q` (the first `n` entries): link i points along the sum of
    /// the angles of joints 0..=i.
    pub(crate) fn frames(&self, q: &Vector) -> Frames {
        let mut f = Frames { p: [[0.0; 2]; MAX_LINKS + 1], c: [[0.0; 2]; MAX_LINKS] };
        let mut theta = 0.0;
        for i in 0..self.n {
            theta += q[i];
            let (s, c) = theta.sin_cos();
            let [x, y] = f.p[i];
            f.c[i] = [x + self.com[i] * c, y + self.com[i] * s];
            f.p[i + 1] = [x + self.length[i] * c, y + self.length[i] * s];
        }
        f
    }

    /// Positions of joints 0..n and then the fingertip (n + 1 points, the first the base at
    /// the origin), m.
    pub fn joint_positions(&self, q: &[f64]) -> Result<Vec<[f64; 2]>, ChainError> {
        let q = self.vector("q", q)?;
        let f = self.frames(&q);
        Ok(f.p[..=self.n].to_vec())
    }

    /// Fingertip position, m.
    pub fn fingertip(&self, q: &[f64]) -> Result<[f64; 2], ChainError> {
        let q = self.vector("q", q)?;
        Ok(self.frames(&q).p[self.n])
    }
}
