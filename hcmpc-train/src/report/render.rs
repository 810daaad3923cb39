//! Pictures of an episode: arm, goal, obstacles with their δ layer, the fingertip path, and
//! violations marked, as PNG or SVG. A user would rather look than read.
//!
//! Legend (no text is drawn, to keep font crates out): grey arm = start, dark blue arm =
//! end, pale arms = every few steps in between, blue line = fingertip path, green disc =
//! goal inside its proximity-bonus circle, red disc = obstacle, orange ring = its δ layer,
//! red arm and cross = the worst pose of a step that penetrated an obstacle, orange cross =
//! the worst fingertip of a step that only entered the δ layer; with a controller's modes,
//! a purple square marks the fingertip after a step the backup plan drove and a black
//! diamond after a brake step.

use crate::sim::ArmState;
use crate::task::{ArmGeometry, Safety, Scenario};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// What to draw.
pub struct Picture<'a> {
    /// The arm's shape (links, capsule radius).
    pub geo: ArmGeometry,
    /// The episode's world (goal, obstacles).
    pub scenario: &'a Scenario,
    /// Boundary layer δ, m.
    pub delta: f64,
    /// Radius of the proximity bonus around the goal, m.
    pub prox_radius: f64,
    /// Env-step states; the first is the start.
    pub states: &'a [ArmState],
    /// Per step (`states.len() - 1` entries): its safety and the worst configuration in it.
    pub steps: &'a [(Safety, [f64; 2])],
    /// Per step, which of the controller's modes chose its action (empty: not marked).
    pub marks: &'a [Mark],
}

/// Which of a controller's modes chose a step's action.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mark {
    /// A new (certified) plan, or a policy acting alone.
    Plan,
    /// The last certified plan's remainder (the backup).
    Backup,
    /// The brake.
    Brake,
}

/// Picture size in pixels (square).
pub const SIZE: u32 = 800;
/// Half-width of the drawn world, m: the reach 0.21 plus the capsule and a margin.
const HALF: f64 = 0.24;

const WORKSPACE: RGBColor = RGBColor(244, 244, 246);
const OBSTACLE: RGBColor = crate::report::plot::RED;
const LAYER: RGBColor = RGBColor(255, 190, 120);
const GOAL: RGBColor = RGBColor(40, 160, 60);
const PATH: RGBColor = crate::report::plot::BLUE;
const START: RGBColor = crate::report::plot::GREY;
const END: RGBColor = RGBColor(20, 45, 120);
const BOUNDARY: RGBColor = RGBColor(240, 140, 0);
const BACKUP: RGBColor = RGBColor(130, 40, 170);

fn circle(c: (f64, f64), r: f64) -> Vec<(f64, f64)> {
    (0..72)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / 72.0;
            (c.0 + r * a.cos(), c.1 + r * a.sin())
        })
        .collect()
}

/// The outline with its first point repeated, so that a path closes.
fn closed(mut v: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    if let Some(&f) = v.first() {
        v.push(f);
    }
    v
}

/// Outline of the capsule of radius `r` around segment `a`–`b`.
fn capsule(a: [f64; 2], b: [f64; 2], r: f64) -> Vec<(f64, f64)> {
    let ang = (b[1] - a[1]).atan2(b[0] - a[0]);
    let half = |c: [f64; 2], from: f64| {
        (0..=18).map(move |k| {
            let t = from + k as f64 * std::f64::consts::PI / 18.0;
            (c[0] + r * t.cos(), c[1] + r * t.sin())
        })
    };
    let fp = std::f64::consts::FRAC_PI_2;
    half(b, ang - fp).chain(half(a, ang + fp)).collect()
}

fn arm_shapes(geo: &ArmGeometry, q: [f64; 2]) -> [Vec<(f64, f64)>; 2] {
    let (e, t) = geo.forward_kinematics(q);
    [capsule([0.0, 0.0], e, geo.capsule_radius), capsule(e, t, geo.capsule_radius)]
}

type DrawResult<E> = Result<(), DrawingAreaErrorKind<E>>;

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, p: &Picture) -> DrawResult<DB::ErrorType> {
    root.fill(&WHITE)?;
    let chart = ChartBuilder::on(root).margin(8).build_cartesian_2d(-HALF..HALF, -HALF..HALF)?;
    let area = chart.plotting_area();
    let geo = &p.geo;
    let reach = geo.l1 + geo.l2 + geo.capsule_radius;
    area.draw(&Polygon::new(circle((0.0, 0.0), reach), WORKSPACE.filled()))?;
    area.draw(&PathElement::new(closed(circle((0.0, 0.0), reach)), RGBColor(210, 210, 215).stroke_width(1)))?;

    for o in &p.scenario.obstacles {
        if p.delta > 0.0 {
            area.draw(&Polygon::new(circle((o.x, o.y), o.radius + p.delta), LAYER.filled()))?;
        }
        area.draw(&Polygon::new(circle((o.x, o.y), o.radius), OBSTACLE.filled()))?;
    }
    let g = (p.scenario.goal[0], p.scenario.goal[1]);
    area.draw(&PathElement::new(closed(circle(g, p.prox_radius)), GOAL.mix(0.6).stroke_width(1)))?;
    area.draw(&Polygon::new(circle(g, 0.009), GOAL.filled()))?;

    // Ghost poses every few steps, then the start and the end on top.
    let n = p.states.len();
    let every = (n / 8).max(1);
    for s in p.states.iter().step_by(every).skip(1) {
        for shape in arm_shapes(geo, s.q) {
            area.draw(&Polygon::new(shape, END.mix(0.08).filled()))?;
        }
    }
    if let Some(first) = p.states.first() {
        for shape in arm_shapes(geo, first.q) {
            area.draw(&Polygon::new(shape, START.mix(0.55).filled()))?;
        }
    }
    for (safety, q) in p.steps {
        if safety.violation {
            for shape in arm_shapes(geo, *q) {
                area.draw(&Polygon::new(shape.clone(), OBSTACLE.mix(0.25).filled()))?;
                area.draw(&PathElement::new(closed(shape), OBSTACLE.stroke_width(1)))?;
            }
        }
    }
    if n > 1
        && let Some(last) = p.states.last()
    {
        for shape in arm_shapes(geo, last.q) {
            area.draw(&Polygon::new(shape, END.mix(0.85).filled()))?;
        }
    }
    let tips: Vec<(f64, f64)> = p
        .states
        .iter()
        .map(|s| {
            let t = geo.tip(s.q);
            (t[0], t[1])
        })
        .collect();
    area.draw(&PathElement::new(tips.clone(), PATH.stroke_width(2)))?;
    for &t in &tips {
        area.draw(&Circle::new(t, 2, PATH.filled()))?;
    }
    // The fingertip after each step, marked by the mode that chose the step's action.
    for (t, m) in tips.iter().skip(1).zip(p.marks) {
        let (x, y) = (t.0, t.1);
        let s = 0.004;
        match m {
            Mark::Plan => {}
            Mark::Backup => {
                let sq = vec![(x - s, y - s), (x + s, y - s), (x + s, y + s), (x - s, y + s), (x - s, y - s)];
                area.draw(&PathElement::new(sq, BACKUP.stroke_width(2)))?;
            }
            Mark::Brake => {
                let d = vec![(x, y - s), (x + s, y), (x, y + s), (x - s, y), (x, y - s)];
                area.draw(&Polygon::new(d.clone(), BLACK.mix(0.7).filled()))?;
            }
        }
    }
    for (safety, q) in p.steps {
        if safety.boundary_violation {
            let t = geo.tip(*q);
            let color = if safety.violation { OBSTACLE } else { BOUNDARY };
            area.draw(&Cross::new((t[0], t[1]), 6, color.stroke_width(3)))?;
        }
    }
    area.draw(&Circle::new((0.0, 0.0), 4, BLACK.filled()))?;
    chart.plotting_area().present()
}

/// The picture as an SVG document.
pub fn svg(p: &Picture) -> Result<String, String> {
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (SIZE, SIZE)).into_drawing_area();
        draw(&root, p).map_err(|e| e.to_string())?;
    }
    Ok(out)
}

/// Writes the picture as PNG to `path` (which must end in `.png`).
pub fn png(p: &Picture, path: &Path) -> Result<(), String> {
    let root = BitMapBackend::new(path, (SIZE, SIZE)).into_drawing_area();
    draw(&root, p).map_err(|e| e.to_string())
}
