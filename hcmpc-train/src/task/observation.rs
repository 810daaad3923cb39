//! The observation vector, a contract shared with hcmpc-core.
//!
//! | index | value |
//! |---|---|
//! | 0, 1 | cos q1, cos q2 |
//! | 2, 3 | sin q1, sin q2 |
//! | 4, 5 | goal x, goal y |
//! | 6, 7 | q1', q2' |
//! | 8, 9 | tip x − goal x, tip y − goal y |
//! | 10, 11 | tip x − obstacle 0 x, tip y − obstacle 0 y |
//! | 12 | obstacle 0 radius |
//!
//! Indices 0..10 are exactly Reacher-v5's observation; 10..13 tell the policy about the first
//! obstacle (zeros when there is none).

use super::geometry::{ArmGeometry, Obstacle};
use crate::sim::ArmState;

/// Length of Reacher-v5's observation.
pub const REACHER_OBS_DIM: usize = 10;
/// The observation with the first obstacle (`shapes::OBS` long: the policy's input).
pub type Observation = [f64; crate::shapes::OBS];

/// The observation of state `s` in a world with `goal` and `obstacles`.
pub fn observe(geo: &ArmGeometry, s: &ArmState, goal: [f64; 2], obstacles: &[Obstacle]) -> Observation {
    let (s1, c1) = s.q[0].sin_cos();
    let (s2, c2) = s.q[1].sin_cos();
    let tip = geo.tip(s.q);
    let (o, r) = obstacles.first().map_or(([tip[0], tip[1]], 0.0), |o| ([o.x, o.y], o.radius));
    [
        c1,
        c2,
        s1,
        s2,
        goal[0],
        goal[1],
        s.qd[0],
        s.qd[1],
        tip[0] - goal[0],
        tip[1] - goal[1],
        tip[0] - o[0],
        tip[1] - o[1],
        r,
    ]
}
