//! Goal, obstacles and start of an episode: the fixed scenario of the thesis' fig. 3.1 and a
//! randomised one, both seeded.

use super::geometry::{ArmGeometry, Obstacle, distance};
use crate::rng::uniform;
use crate::sim::ArmState;
use rand_core::Rng;

/// One episode's world: where to reach, what to avoid, where the arm starts.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// Where the fingertip should go, m.
    pub goal: [f64; 2],
    /// What the arm must not touch.
    pub obstacles: Vec<Obstacle>,
    /// Where the arm starts.
    pub start: ArmState,
}

/// How [`ScenarioKind::sample`] makes a scenario.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ScenarioKind {
    /// Fig. 3.1: fixed goal up and to the left of the outstretched arm, one obstacle halfway on
    /// the straight fingertip path to it. Only the start varies (Reacher-v5's start noise).
    #[default]
    Fixed,
    /// Goal as Reacher-v5 draws it (uniform in the disc of radius 0.2, rejection sampled), one
    /// obstacle on the straight path from the start fingertip to the goal.
    Random,
}

/// Fixed scenario: goal and obstacle. The obstacle sits at the midpoint of the outstretched
/// start fingertip (0.21, 0) and the goal, 11 mm outside link 1's reach, so the arm must
/// swing link 2 around it.
pub const FIXED_GOAL: [f64; 2] = [0.02, 0.18];
/// The obstacle of fig. 3.1, halfway on the straight fingertip path to [`FIXED_GOAL`].
pub const FIXED_OBSTACLE: Obstacle = Obstacle { x: 0.115, y: 0.09, radius: 0.025 };

/// Bounds of the randomised scenario.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScenarioParams {
    /// Start angles `~ U(±start_q_noise)` and velocities `~ U(±start_qd_noise)` (Reacher-v5).
    pub start_q_noise: f64,
    /// See `start_q_noise`.
    pub start_qd_noise: f64,
    /// Radius of the disc the goal is drawn from (Reacher-v5: 0.2).
    pub goal_disc: f64,
    /// Obstacle radius range, m.
    pub obstacle_radius: (f64, f64),
    /// Where on the start-fingertip-to-goal segment the obstacle centre lies (fraction).
    pub obstacle_along: (f64, f64),
    /// The goal must be at least this far from the start fingertip (else nothing to block).
    pub min_goal_distance: f64,
    /// Minimum clearance of the start configuration, m ("room to spare").
    pub start_margin: f64,
    /// Minimum clearance of the fingertip (its capsule cap) at the goal, m.
    pub goal_margin: f64,
}

impl Default for ScenarioParams {
    fn default() -> Self {
        Self {
            start_q_noise: 0.1,
            start_qd_noise: 0.005,
            goal_disc: 0.2,
            obstacle_radius: (0.015, 0.03),
            obstacle_along: (0.35, 0.65),
            min_goal_distance: 0.08,
            start_margin: 0.02,
            goal_margin: 0.005,
        }
    }
}

impl ScenarioKind {
    /// Draws a scenario. Every scenario returned has a start with clearance
    /// `>= start_margin` and a collision-free joint-space path to the goal ([`solvable`]).
    ///
    /// # Panics
    /// If 10 000 draws in a row fail, i.e. the parameters admit (almost) no valid scenario.
    pub fn sample<R: Rng + ?Sized>(
        self,
        p: &ScenarioParams,
        geo: &ArmGeometry,
        q2_limit: f64,
        rng: &mut R,
    ) -> Scenario {
        for _ in 0..10_000 {
            let start = reacher_start(p, rng);
            let sc = match self {
                ScenarioKind::Fixed => Scenario { goal: FIXED_GOAL, obstacles: vec![FIXED_OBSTACLE], start },
                ScenarioKind::Random => match random_world(p, geo, start, rng) {
                    Some(sc) => sc,
                    None => continue,
                },
            };
            // The fixed scenario passes for every start noise (tested); the check keeps that
            // true for changed parameters too.
            if geo.clearance(sc.start.q, &sc.obstacles) >= p.start_margin && solvable(geo, &sc, q2_limit) {
                return sc;
            }
        }
        panic!("scenario parameters admit no valid scenario: {p:?}");
    }
}

fn reacher_start<R: Rng + ?Sized>(p: &ScenarioParams, rng: &mut R) -> ArmState {
    let (n, m) = (p.start_q_noise, p.start_qd_noise);
    ArmState::new(uniform(rng, -n, n), uniform(rng, -n, n), uniform(rng, -m, m), uniform(rng, -m, m))
}

/// Reacher-v5's goal: uniform in the square, rejected until inside the disc.
pub fn reacher_goal<R: Rng + ?Sized>(radius: f64, rng: &mut R) -> [f64; 2] {
    loop {
        let g = [uniform(rng, -radius, radius), uniform(rng, -radius, radius)];
        if g[0].hypot(g[1]) < radius {
            return g;
        }
    }
}

fn random_world<R: Rng + ?Sized>(
    p: &ScenarioParams,
    geo: &ArmGeometry,
    start: ArmState,
    rng: &mut R,
) -> Option<Scenario> {
    let goal = reacher_goal(p.goal_disc, rng);
    let tip = geo.tip(start.q);
    if distance(tip, goal) < p.min_goal_distance {
        return None;
    }
    let radius = uniform(rng, p.obstacle_radius.0, p.obstacle_radius.1);
    let f = uniform(rng, p.obstacle_along.0, p.obstacle_along.1);
    let o = Obstacle { x: tip[0] + f * (goal[0] - tip[0]), y: tip[1] + f * (goal[1] - tip[1]), radius };
    if distance(goal, [o.x, o.y]) - o.radius - geo.capsule_radius < p.goal_margin {
        return None;
    }
    Some(Scenario { goal, obstacles: vec![o], start })
}

/// Grid resolution of [`solvable`] (q1 over the full turn, q2 over the joint range).
const GRID_Q1: usize = 180;
const GRID_Q2: usize = 150;

/// Whether a collision-free joint-space path leads from the start to a configuration with
/// the fingertip within 1 cm of the goal. Best-first search (by fingertip-goal distance) on a
/// grid whose free cells have clearance above half the motion bound to their neighbours, so
/// every grid edge is free: a `true` is a proof, a `false` may miss paths through passages
/// narrower than ~4 mm. Cells are evaluated lazily, so a typical call looks at a few hundred.
pub fn solvable(geo: &ArmGeometry, sc: &Scenario, q2_limit: f64) -> bool {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    use std::f64::consts::PI;
    let d1 = 2.0 * PI / GRID_Q1 as f64;
    let d2 = 2.0 * q2_limit / (GRID_Q2 - 1) as f64;
    let need = 0.5 * geo.motion_bound(d1, 0.0).max(geo.motion_bound(0.0, d2));
    let wrap = |a: f64| (a + PI).rem_euclid(2.0 * PI);
    let i0 = ((wrap(sc.start.q[0]) / d1).round() as usize) % GRID_Q1;
    let j0 = (((sc.start.q[1] + q2_limit) / d2).round().max(0.0) as usize).min(GRID_Q2 - 1);
    let mut seen = vec![false; GRID_Q1 * GRID_Q2];
    // Distances are >= 0, so their bit patterns order like the numbers.
    let mut open: BinaryHeap<Reverse<(u64, usize)>> = BinaryHeap::new();
    let visit = |c: usize, seen: &mut Vec<bool>, open: &mut BinaryHeap<Reverse<(u64, usize)>>| {
        if seen[c] {
            return;
        }
        seen[c] = true;
        let q = [-PI + (c / GRID_Q2) as f64 * d1, -q2_limit + (c % GRID_Q2) as f64 * d2];
        if geo.clearance(q, &sc.obstacles) > need {
            open.push(Reverse((distance(geo.tip(q), sc.goal).to_bits(), c)));
        }
    };
    visit(i0 * GRID_Q2 + j0, &mut seen, &mut open);
    while let Some(Reverse((bits, c))) = open.pop() {
        if f64::from_bits(bits) < 0.01 {
            return true;
        }
        let (i, j) = (c / GRID_Q2, c % GRID_Q2);
        visit(((i + 1) % GRID_Q1) * GRID_Q2 + j, &mut seen, &mut open);
        visit(((i + GRID_Q1 - 1) % GRID_Q1) * GRID_Q2 + j, &mut seen, &mut open);
        if j + 1 < GRID_Q2 {
            visit(c + 1, &mut seen, &mut open);
        }
        if j > 0 {
            visit(c - 1, &mut seen, &mut open);
        }
    }
    false
}
