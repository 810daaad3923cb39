//! The MPC's cost: the system's own reward on predicted transitions.

use crate::engine::systems::{System, Transition};
use hcmpc_core::system::StageCost;
use std::cell::RefCell;

/// `c(s, a, ŝ') = −r(s, a, ŝ')` with `r` the system's reward: the predicted states are widened
/// to f64 `qpos`, `qvel`, observed with the system's `observe` and scored with its `reward`;
/// [`terminal`](StageCost::terminal) is the system's termination of the predicted
/// observation. The planner thus optimises exactly the env's reward (for InvertedPendulum:
/// the alive steps). One per thread (scratch buffers, no allocation per call).
pub struct RewardCost<'a> {
    system: &'a System,
    dt: f64,
    scratch: RefCell<Scratch>,
}

#[derive(Default)]
struct Scratch {
    before: Vec<f64>,
    qpos: Vec<f64>,
    qvel: Vec<f64>,
    action: Vec<f64>,
    obs: Vec<f64>,
}

impl<'a> RewardCost<'a> {
    /// The cost of `system`, whose env step lasts `dt` seconds (`Env::dt`).
    pub fn new(system: &'a System, dt: f64) -> Self {
        Self { system, dt, scratch: RefCell::new(Scratch::default()) }
    }

    /// The reward of the step from `s` under `a` to `next` (f64), and whether `next` is
    /// terminal.
    pub fn reward(&self, s: &[f32], a: &[f32], next: &[f32]) -> (f64, bool) {
        let mut b = self.scratch.borrow_mut();
        let Scratch { before, qpos, qvel, action, obs } = &mut *b;
        let nq = self.system.nq;
        let widen = |v: &mut Vec<f64>, x: &[f32]| {
            v.clear();
            v.extend(x.iter().map(|x| *x as f64));
        };
        widen(before, s.get(..nq).unwrap_or_default());
        widen(qpos, next.get(..nq).unwrap_or_default());
        widen(qvel, next.get(nq..).unwrap_or_default());
        widen(action, a);
        (self.system.observe)(qpos, qvel, obs);
        let r =
            (self.system.reward)(&Transition { qpos_before: before, qpos, qvel, action, obs, dt: self.dt });
        (r, (self.system.terminated)(obs))
    }
}

impl<const S: usize, const A: usize> StageCost<S, A> for RewardCost<'_> {
    fn stage(&self, s: &[f32; S], a: &[f32; A], next: &[f32; S]) -> f32 {
        -self.reward(s, a, next).0 as f32
    }

    fn terminal(&self, next: &[f32; S]) -> bool {
        let mut b = self.scratch.borrow_mut();
        let Scratch { qpos, qvel, obs, .. } = &mut *b;
        let nq = self.system.nq;
        qpos.clear();
        qpos.extend(next.iter().take(nq).map(|x| *x as f64));
        qvel.clear();
        qvel.extend(next.iter().skip(nq).map(|x| *x as f64));
        (self.system.observe)(qpos, qvel, obs);
        (self.system.terminated)(obs)
    }
}
