use super::*;
use crate::arm::Obstacle;

const G: ArmGeometry = ArmGeometry::REACHER;
type Grid = CostToGo<180, 150>;
const LIMIT: f32 = 3.0;

fn built(goal: Point, obstacles: &[Obstacle], margin: f32) -> (Grid, Wavefront) {
    let mut g = Grid::new();
    let w = g.build(&G, LIMIT, &Task { goal, obstacles }, margin, 0.005, 0.0).unwrap();
    (g, w)
}

fn dist(a: Point, b: Point) -> f32 {
    libm::hypotf(a[0] - b[0], a[1] - b[1])
}

/// Grid cell (i, j) of a built grid: its angles.
fn cell(g: &Grid, i: usize, j: usize) -> [f32; 2] {
    g.angles(i, j)
}

#[test]
fn without_obstacles_the_cost_is_a_path_length_not_below_the_straight_distance() {
    let goal = [-0.05, 0.12];
    let (g, w) = built(goal, &[], 0.0);
    assert!(w.sweeps < MAX_SWEEPS, "{w:?}");
    assert_eq!(w.reached as usize, 180 * 150, "every cell has a path: {w:?}");
    let mut worst_ratio = 0.0f32;
    for i in 0..180 {
        for j in 0..150 {
            let q = cell(&g, i, j);
            let d = dist(G.fingertip(q), goal);
            let c = g.at(i, j);
            // A path's length is at least the straight distance (a little slack for the
            // linearised edge lengths, which are arcs measured at the edge's middle).
            assert!(c >= 0.98 * d - 1e-4, "cell {i},{j}: cost {c} < distance {d}");
            if d > 0.05 {
                worst_ratio = worst_ratio.max(c / d);
            }
        }
    }
    // ... and not a detour: without obstacles the grid path stays within a small factor.
    assert!(worst_ratio < 2.0, "worst cost / distance {worst_ratio}");
}

#[test]
fn every_reached_cell_but_the_goal_has_a_lower_neighbour() {
    // The fixed scenario: the obstacle halfway on the straight fingertip path.
    let o = [Obstacle::new([0.115, 0.09], 0.025).unwrap()];
    let goal = [0.02, 0.18];
    let (g, w) = built(goal, &o, 0.01);
    // Measured: 7 sweeps, 13 goal cells, 24 687 of 27 000 cells reached.
    assert!(w.sweeps <= 16 && w.goal_cells > 0, "{w:?}");
    let mut minima = 0;
    for i in 0..180 {
        for j in 0..150 {
            let c = g.at(i, j);
            let q = cell(&g, i, j);
            let d = dist(G.fingertip(q), goal);
            if c >= UNREACHED || c <= d + 1e-6 {
                continue; // blocked, cut off, or a goal cell (its cost is its distance)
            }
            let lower = NEIGHBOURS.iter().any(|&(di, dj)| {
                let nj = j as isize + dj;
                (0..150).contains(&nj) && g.at((i + 180).wrapping_add_signed(di) % 180, nj as usize) < c
            });
            minima += usize::from(!lower);
        }
    }
    assert_eq!(minima, 0, "local minima of the cost-to-go");
}

#[test]
fn descending_the_grid_goes_round_the_obstacle_to_the_goal() {
    let o = [Obstacle::new([0.115, 0.09], 0.025).unwrap()];
    let goal = [0.02, 0.18];
    let margin = 0.01;
    let (g, _) = built(goal, &o, margin);
    // The outstretched arm: the straight distance's gradient points into the obstacle.
    let start = [0.0f32, 0.0];
    let straight = dist(G.fingertip(start), goal);
    assert!(g.at_angles(start) > 1.1 * straight, "{} vs {straight}", g.at_angles(start));
    // Steepest descent over cells: every cell on the way keeps the margin, and it ends at
    // the goal.
    let (mut i, mut j) = (90usize, 75usize); // q = (0, 0)
    for _ in 0..2000 {
        let q = cell(&g, i, j);
        assert!(G.clearance(q, &o) > margin, "path cell {q:?} inside the margin");
        let (ni, nj) = NEIGHBOURS
            .iter()
            .filter_map(|&(di, dj)| {
                let nj = j as isize + dj;
                (0..150).contains(&nj).then(|| ((i + 180).wrapping_add_signed(di) % 180, nj as usize))
            })
            .min_by(|a, b| g.at(a.0, a.1).total_cmp(&g.at(b.0, b.1)))
            .unwrap();
        if g.at(ni, nj) >= g.at(i, j) {
            break;
        }
        (i, j) = (ni, nj);
    }
    let end = G.fingertip(cell(&g, i, j));
    assert!(dist(end, goal) < 0.015, "descent ended {:.1} mm from the goal", 1e3 * dist(end, goal));
}

#[test]
fn interpolation_meets_the_cells_wraps_q1_and_clamps_q2() {
    let (g, _) = built([0.1, 0.1], &[], 0.0);
    for (i, j) in [(0, 0), (17, 42), (179, 149), (90, 75)] {
        let q = cell(&g, i, j);
        assert!((g.at_angles(q) - g.at(i, j)).abs() < 1e-5, "cell {i},{j}");
    }
    let q = [0.3f32, 0.7];
    let turned = [0.3 + 2.0 * PI, 0.7];
    assert!((g.at_angles(q) - g.at_angles(turned)).abs() < 1e-4);
    assert_eq!(g.at_angles([0.3, 10.0]), g.at_angles([0.3, LIMIT]));
    assert!(g.at_angles([f32::NAN, 0.0]).is_nan());
    assert!(g.at_angles([0.0, f32::INFINITY]).is_nan());
    // Angles of any finite size name a pose: finite costs, the reduced angle's.
    for big in [1e6f32, -1e30, f32::MAX, -f32::MAX] {
        let c = g.at_angles([big, f32::MAX]);
        assert!(c.is_finite(), "{big}: {c}");
        let r = crate::arm::reduce_angle(big);
        assert_eq!(c, g.at_angles([r, LIMIT]), "{big}");
    }
    for q1 in [-9000.0f32, -7.0, 4.0, 9000.0] {
        let r = crate::arm::reduce_angle(q1);
        assert!((g.at_angles([q1, 0.5]) - g.at_angles([r, 0.5])).abs() < 1e-3, "{q1}");
    }
    // Between cells: within the four corners' range.
    let (d1, d2) = g.steps();
    let mid = [cell(&g, 10, 10)[0] + 0.5 * d1, cell(&g, 10, 10)[1] + 0.5 * d2];
    let corners = [g.at(10, 10), g.at(11, 10), g.at(10, 11), g.at(11, 11)];
    let v = g.at_angles(mid);
    assert!(corners.iter().any(|c| *c <= v) && corners.iter().any(|c| *c >= v));
}

#[test]
fn stage_cost_adds_the_control_cost() {
    let mut g = Grid::new();
    let task = Task { goal: [0.1, 0.1], obstacles: &[] };
    g.build(&G, LIMIT, &task, 0.0, 0.005, 0.5).unwrap();
    let s = ArmState::from_array([0.2, -0.4, 0.0, 0.0]);
    let c0 = g.stage(&s, &[0.0, 0.0]);
    assert_eq!(c0, g.at_angles([0.2, -0.4]));
    assert!((g.stage(&s, &[1.0, -1.0]) - (c0 + 1.0)).abs() < 1e-6);
}

#[test]
fn bad_input_is_refused_and_leaves_the_grid_unbuilt() {
    let mut g = Grid::new();
    assert!(!g.is_built());
    assert_eq!(g.at_angles([0.0, 0.0]), 0.0, "an unbuilt grid costs nothing");
    let ok = Task { goal: [0.1, 0.1], obstacles: &[] };
    g.build(&G, LIMIT, &ok, 0.0, 0.005, 0.0).unwrap();
    assert!(g.is_built());
    let nan = Task { goal: [f32::NAN, 0.1], obstacles: &[] };
    assert_eq!(g.build(&G, LIMIT, &nan, 0.0, 0.005, 0.0), Err(StepError::NonFiniteGoal));
    assert!(!g.is_built());
    g.build(&G, LIMIT, &ok, 0.0, 0.005, 0.0).unwrap();
    let far = Task { goal: [0.1, 1e3], obstacles: &[] };
    assert_eq!(g.build(&G, LIMIT, &far, 0.0, 0.005, 0.0), Err(StepError::GoalOutOfRange));
    assert!(!g.is_built());
    let cost = Err(StepError::Config(ConfigError::Cost));
    assert_eq!(g.build(&G, LIMIT, &ok, -1.0, 0.005, 0.0), cost);
    assert_eq!(g.build(&G, LIMIT, &ok, 0.0, f32::INFINITY, 0.0), cost);
    assert_eq!(g.build(&G, LIMIT, &ok, 0.0, 0.005, f32::NAN), cost);
    assert_eq!(g.build(&G, 0.0, &ok, 0.0, 0.005, 0.0), cost);
    assert_eq!(g.build(&G, f32::NAN, &ok, 0.0, 0.005, 0.0), cost);
    assert_eq!(g.build(&G, 1e-44, &ok, 0.0, 0.005, 0.0), cost, "a subnormal joint range");
    assert_eq!(CostToGo::<2, 2>::new().build(&G, LIMIT, &ok, 0.0, 0.005, 0.0), cost);
    // No free cell at all (an obstacle covering the workspace): built, every cell unreached.
    let all = [Obstacle::new([0.0, 0.0], 1.0).unwrap()];
    let w = g.build(&G, LIMIT, &Task { goal: [0.1, 0.1], obstacles: &all }, 0.0, 0.005, 0.0).unwrap();
    assert_eq!((w.reached, w.goal_cells), (0, 0));
    assert!(g.at_angles([0.0, 0.0]) >= UNREACHED);
}
