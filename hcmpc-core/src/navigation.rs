//! A navigation cost for the planners: the fingertip's shortest collision-free path to the
//! goal, over a grid in joint space, instead of the straight-line distance.
//!
//! The reaching cost ([`crate::planner::ReacherCost`]) is the fingertip-goal distance of each
//! predicted state. With an obstacle on the straight way to the goal its minimum over a short
//! horizon sits in front of the obstacle: the filter refuses the plans that would go through,
//! and the planner stalls there (safe MPC with K = 1000, H = 10 reaches about half of the
//! randomised scenarios' goals). [`CostToGo`] replaces the distance by a cost-to-go: for every
//! cell of a grid over (q1, q2) the length of the shortest fingertip path, through cells whose
//! arm keeps a margin to every obstacle, to a cell at the goal (a wavefront, computed by
//! Gauss-Seidel sweeps in alternating orders). On the converged grid every reachable cell but
//! the goal's has a neighbour of lower cost: the grid has no local minimum, in front of an
//! obstacle or anywhere. The planner reads its bilinear interpolation, which can still have
//! shallow minima inside a cell where the path turns (70 of the fixed scenario's 24 687
//! reached vertices have no way down within 0.5 cell); the 10-step horizon's candidates
//! reach over them.
//!
//! The grid is a value of const size (`N1 × N2` f32, `CostToGo<180, 150>` is 105 KiB), built
//! in place with no allocation ([`CostToGo::build`], once per goal and obstacle set), and read
//! by bilinear interpolation. It shapes which certified plan is preferred; it is not a safety
//! argument: the filter certifies every plan whatever the cost.

use crate::arm::{Action, ArmGeometry, ArmState, Point, Task};
use crate::error::{ConfigError, StepError};
use crate::planner::TrajectoryCost;
use core::f32::consts::PI;

/// Cost of a cell with no path to the goal (inside an obstacle's margin, or cut off), on top
/// of its straight distance: larger than any path across the workspace, so plans leave it.
pub const UNREACHED: f32 = 1.0;

/// Sweeps at most per build. Each of the four sweep orders carries a path's stretches that
/// run its way in one pass, so a path with few turns converges in a few sweeps (7 for the
/// fixed scenario's obstacle).
pub const MAX_SWEEPS: u32 = 256;

/// What [`CostToGo::build`] found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Wavefront {
    /// Sweeps run, the last of which changed nothing (or [`MAX_SWEEPS`]: costs are then
    /// still lengths of real paths, only perhaps not the shortest).
    pub sweeps: u32,
    /// Cells with a path to the goal.
    pub reached: u32,
    /// Cells seeded as the goal (the fingertip within `goal_radius` of the closest any
    /// free cell comes).
    pub goal_cells: u32,
}

/// The cost-to-go grid and the reaching cost read from it: `stage(s', a)` is the
/// interpolated path length at `s'.q` plus `w·|a|²`.
///
/// All-zero is a valid, unbuilt value ([`crate::zeroable::Zeroable`]); an unbuilt grid costs
/// every state 0, so [`build`](Self::build) it before use (its `Ok` says it is built).
#[derive(Clone, Debug)]
#[repr(C)]
pub struct CostToGo<const N1: usize, const N2: usize> {
    table: [[f32; N2]; N1],
    /// Joint 2's grid range is ±q2_max.
    q2_max: f32,
    control_weight: f32,
    built: bool,
}

// SAFETY: f32 arrays, f32 and bool fields only.
unsafe impl<const N1: usize, const N2: usize> crate::zeroable::Zeroable for CostToGo<N1, N2> {}

impl<const N1: usize, const N2: usize> CostToGo<N1, N2> {
    /// An unbuilt grid (a `const fn`, so firmware can place one in `.bss`).
    pub const fn new() -> Self {
        Self { table: [[0.0; N2]; N1], q2_max: 0.0, control_weight: 0.0, built: false }
    }

    /// Whether [`build`](Self::build) succeeded last.
    pub fn is_built(&self) -> bool {
        self.built
    }

    /// Grid steps (q1 over the full turn, q2 over ±q2_max).
    fn steps(&self) -> (f32, f32) {
        (2.0 * PI / N1 as f32, 2.0 * self.q2_max / (N2 - 1) as f32)
    }

    fn angles(&self, i: usize, j: usize) -> [f32; 2] {
        let (d1, d2) = self.steps();
        [-PI + i as f32 * d1, -self.q2_max + j as f32 * d2]
    }

    /// Computes the grid for `task` (goal and obstacles) on an arm of `geometry` whose joint 2
    /// stays within ±`q2_limit` (clamped to π). A cell is free when the arm there keeps
    /// clearance > `margin` to every obstacle; the goal cells are the free cells whose
    /// fingertip lies within `goal_radius` of the closest that any free cell comes to the goal
    /// (so an unreachable goal still has cells). Refused: a grid under 3 × 2 cells, a goal
    /// [`crate::arm::check_goal`] refuses, a `q2_limit` below 1e-3 rad (or NaN), a negative or
    /// non-finite margin or radius, a non-finite weight. On `Err` the grid is left unbuilt.
    pub fn build(
        &mut self,
        geometry: &ArmGeometry,
        q2_limit: f32,
        task: &Task<'_>,
        margin: f32,
        goal_radius: f32,
        control_weight: f32,
    ) -> Result<Wavefront, StepError> {
        self.built = false;
        crate::arm::check_goal(task.goal)?;
        let nonneg = |v: f32| v.is_finite() && v >= 0.0;
        if N1 < 3 || N2 < 2 || q2_limit.is_nan() || q2_limit < 1e-3 {
            return Err(StepError::Config(ConfigError::Cost));
        }
        if !(nonneg(margin) && nonneg(goal_radius) && control_weight.is_finite()) {
            return Err(StepError::Config(ConfigError::Cost));
        }
        self.q2_max = if q2_limit < PI { q2_limit } else { PI };
        self.control_weight = control_weight;
        let (d1, d2) = self.steps();

        // Pass 1: the fingertip's distance to the goal in every free cell (blocked: -1).
        let mut closest = f32::INFINITY;
        for i in 0..N1 {
            for j in 0..N2 {
                let q = self.angles(i, j);
                let free = geometry.clearance(q, task.obstacles) > margin;
                let d = distance(geometry.fingertip(q), task.goal);
                if let Some(c) = self.table.get_mut(i).and_then(|r| r.get_mut(j)) {
                    *c = if free { d } else { -1.0 };
                }
                if free && d < closest {
                    closest = d;
                }
            }
        }
        // Seeds: the goal cells keep their distance; every other free cell starts at +inf.
        let mut goal_cells = 0u32;
        for row in self.table.iter_mut() {
            for c in row.iter_mut() {
                if *c >= 0.0 && *c <= closest + goal_radius {
                    goal_cells += 1;
                } else if *c >= 0.0 {
                    *c = f32::INFINITY;
                }
            }
        }

        // Edge lengths: the fingertip's displacement |J·Δq| for a grid step (a·d1, b·d2),
        // which depends on q2 only: |J1|² = l1² + l2² + 2·l1·l2·cos q2, |J2| = l2,
        // J1·J2 = l2·(l2 + l1·cos q2). Taken at the step's mid q2.
        let (l1, l2) = (geometry.l1(), geometry.l2());
        let edge = |q2: f32, a: f32, b: f32| {
            let c = libm::cosf(q2);
            let j11 = l1 * l1 + l2 * l2 + 2.0 * l1 * l2 * c;
            let j12 = l2 * (l2 + l1 * c);
            let sq = j11 * a * a * d1 * d1 + l2 * l2 * b * b * d2 * d2 + 2.0 * j12 * a * b * d1 * d2;
            crate::lanes::sqrtf(if sq > 0.0 { sq } else { 0.0 })
        };

        let mut lengths = [[0.0f32; 8]; N2];
        for (j, row) in lengths.iter_mut().enumerate() {
            let q2 = self.angles(0, j)[1];
            for (w, (di, dj)) in row.iter_mut().zip(NEIGHBOURS) {
                *w = edge(q2 + 0.5 * dj as f32 * d2, di as f32, dj as f32);
            }
        }

        let mut sweeps = 0u32;
        while sweeps < MAX_SWEEPS {
            let order = sweeps % 4;
            sweeps += 1;
            let mut changed = false;
            for ii in 0..N1 {
                let i = if order & 1 == 0 { ii } else { N1 - 1 - ii };
                for jj in 0..N2 {
                    let j = if order & 2 == 0 { jj } else { N2 - 1 - jj };
                    let here = self.at(i, j);
                    if here < 0.0 {
                        continue;
                    }
                    let mut best = here;
                    let len = lengths.get(j).copied().unwrap_or([f32::INFINITY; 8]);
                    for ((di, dj), w) in NEIGHBOURS.into_iter().zip(len) {
                        let Some(nj) = j.checked_add_signed(dj).filter(|nj| *nj < N2) else {
                            continue;
                        };
                        // q1 wraps round the full turn.
                        let ni = (i + N1).wrapping_add_signed(di) % N1;
                        let there = self.at(ni, nj);
                        if there < 0.0 || there == f32::INFINITY {
                            continue;
                        }
                        let c = there + w;
                        if c < best {
                            best = c;
                        }
                    }
                    if best < here {
                        changed = true;
                        if let Some(c) = self.table.get_mut(i).and_then(|r| r.get_mut(j)) {
                            *c = best;
                        }
                    }
                }
            }
            if !changed {
                break;
            }
        }

        // Blocked and cut-off cells: their straight distance plus UNREACHED.
        let mut reached = 0u32;
        for i in 0..N1 {
            for j in 0..N2 {
                let v = self.at(i, j);
                let q = self.angles(i, j);
                let value = if (0.0..f32::INFINITY).contains(&v) {
                    reached += 1;
                    v
                } else {
                    UNREACHED + distance(geometry.fingertip(q), task.goal)
                };
                if let Some(c) = self.table.get_mut(i).and_then(|r| r.get_mut(j)) {
                    *c = value;
                }
            }
        }
        self.built = true;
        Ok(Wavefront { sweeps, reached, goal_cells })
    }

    #[inline]
    fn at(&self, i: usize, j: usize) -> f32 {
        self.table.get(i).and_then(|r| r.get(j)).copied().unwrap_or(f32::NAN)
    }

    /// The cost-to-go at joint angles `q`: bilinear between the four surrounding cells, q1
    /// reduced round the turn (exactly, for angles of any size), q2 clamped to the grid. NaN
    /// for a non-finite `q`, finite otherwise; 0 unbuilt.
    pub fn at_angles(&self, q: [f32; 2]) -> f32 {
        if !self.built {
            return 0.0;
        }
        if !(q[0].is_finite() && q[1].is_finite()) {
            return f32::NAN;
        }
        let (d1, d2) = self.steps();
        // Reduced exactly only when (q1 + π) / d1 could lose the turn (the planners' states
        // are wrapped each step: their q1 stays near [−π, π], read as it is).
        let q1 = if libm::fabsf(q[0]) > 1e4 { crate::arm::reduce_angle(q[0]) } else { q[0] };
        let mut x = (q1 + PI) / d1;
        x -= N1 as f32 * libm::floorf(x / N1 as f32);
        let y = (q[1] + self.q2_max) / d2;
        let y = if y < 0.0 {
            0.0
        } else if y > (N2 - 1) as f32 {
            (N2 - 1) as f32
        } else {
            y
        };
        let (fx, fy) = (libm::floorf(x), libm::floorf(y));
        let (tx, ty) = (x - fx, y - fy);
        let i0 = (fx as usize) % N1;
        let i1 = (i0 + 1) % N1;
        let j0 = (fy as usize).min(N2 - 1);
        let j1 = (j0 + 1).min(N2 - 1);
        let lo = self.at(i0, j0) * (1.0 - tx) + self.at(i1, j0) * tx;
        let hi = self.at(i0, j1) * (1.0 - tx) + self.at(i1, j1) * tx;
        lo * (1.0 - ty) + hi * ty
    }
}

impl<const N1: usize, const N2: usize> Default for CostToGo<N1, N2> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N1: usize, const N2: usize> TrajectoryCost for CostToGo<N1, N2> {
    #[inline]
    fn stage(&self, next: &ArmState, a: &Action) -> f32 {
        self.at_angles(next.q) + self.control_weight * (a[0] * a[0] + a[1] * a[1])
    }
}

/// The eight grid neighbours (Δi, Δj).
const NEIGHBOURS: [(isize, isize); 8] =
    [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)];

fn distance(a: Point, b: Point) -> f32 {
    libm::hypotf(a[0] - b[0], a[1] - b[1])
}

#[cfg(test)]
mod tests;
