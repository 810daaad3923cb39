//! The planners' cost of the reaching task, as `[stage1.mpc] cost` chooses: the thesis'
//! fingertip-goal distance (`ReacherCost`) or the core's cost-to-go over a joint-space grid
//! (`hcmpc_core::navigation::CostToGo`), built once per goal and obstacle set.

use crate::config::MpcCost;
use crate::learn::nn::boxed_zeroed;
use anyhow::anyhow;
use hcmpc_core::arm::{Action, ArmGeometry, ArmState, Obstacle, Point, Task};
use hcmpc_core::navigation::CostToGo;
use hcmpc_core::planner::{ReacherCost, TrajectoryCost};

/// The grid: q1 in 2° cells over the full turn, q2 in 150 cells over ±q2_limit.
pub type Grid = CostToGo<180, 150>;

/// Clearance a grid path keeps to every obstacle, m: the deployed layer (3 mm) plus room
/// for the candidates round it to be certified.
pub const GRID_MARGIN: f32 = 0.01;
/// Goal cells: within this of the closest a free cell comes to the goal, m.
pub const GOAL_RADIUS: f32 = 0.005;

/// A planner cost: one of the two, for one task.
#[derive(Clone, Copy, Debug)]
pub enum PlannerCost<'a> {
    /// The thesis' fingertip-goal distance (`ReacherCost`).
    Distance(ReacherCost),
    /// The cost-to-go of a grid built for the task's goal and obstacles.
    ToGo(&'a Grid),
}

impl TrajectoryCost for PlannerCost<'_> {
    #[inline]
    fn stage(&self, next: &ArmState, a: &Action) -> f32 {
        match self {
            PlannerCost::Distance(c) => c.stage(next, a),
            PlannerCost::ToGo(c) => c.stage(next, a),
        }
    }
}

/// Makes the cost of each task; the grid is rebuilt only when the arm's geometry, the goal or
/// the obstacles change (once per episode).
pub struct Navigator {
    kind: MpcCost,
    control_weight: f32,
    q2_limit: f32,
    grid: Box<Grid>,
    key: Option<(ArmGeometry, Point, Vec<Obstacle>)>,
}

impl Navigator {
    /// A navigator of `kind` with control weight `w`, on the controller's nominal arm
    /// (joint 2's limit).
    pub fn of(kind: MpcCost, w: f32) -> Self {
        Self {
            kind,
            control_weight: w,
            q2_limit: crate::sim::ArmParams::reacher_v5().q2_limit as f32,
            grid: boxed_zeroed::<Grid>(),
            key: None,
        }
    }

    /// The cost for `task` on an arm of `geometry`.
    pub fn cost(&mut self, geometry: &ArmGeometry, task: &Task<'_>) -> anyhow::Result<PlannerCost<'_>> {
        match self.kind {
            MpcCost::Distance => Ok(PlannerCost::Distance(
                ReacherCost::new(*geometry, task.goal, self.control_weight)
                    .map_err(|e| anyhow!("cost: {e:?}"))?,
            )),
            MpcCost::CostToGo => {
                let fresh = self
                    .key
                    .as_ref()
                    .is_some_and(|(a, g, o)| a == geometry && *g == task.goal && o[..] == *task.obstacles);
                if !fresh {
                    self.key = None;
                    self.grid
                        .build(geometry, self.q2_limit, task, GRID_MARGIN, GOAL_RADIUS, self.control_weight)
                        .map_err(|e| anyhow!("cost-to-go grid: {e}"))?;
                    self.key = Some((*geometry, task.goal, task.obstacles.to_vec()));
                }
                Ok(PlannerCost::ToGo(&self.grid))
            }
        }
    }
}
