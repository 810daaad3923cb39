//! Batched rollouts: many independent arms stepped by one call, for data collection and MPC.

use super::dynamics::{Arm, ArmState};

impl Arm {
    /// Steps every arm once: `states[i]` under `actions[i]`.
    ///
    /// # Panics
    /// If the slices differ in length.
    pub fn step_batch(&self, states: &mut [ArmState], actions: &[[f64; 2]]) {
        assert_eq!(states.len(), actions.len(), "one action per state");
        for (s, &a) in states.iter_mut().zip(actions) {
            self.step(s, a);
        }
    }

    /// Rolls `starts.len()` arms for `n = actions.len() / starts.len()` env steps each.
    /// Arm `i` is driven by `actions[i * n .. (i + 1) * n]` and its state after step `k` is
    /// written to `traj[i * n + k]` (the start itself is not repeated).
    ///
    /// # Panics
    /// If `actions.len()` is not a multiple of `starts.len()` or `traj` is not as long as
    /// `actions`.
    pub fn rollout(&self, starts: &[ArmState], actions: &[[f64; 2]], traj: &mut [ArmState]) {
        if starts.is_empty() {
            assert!(actions.is_empty(), "actions without starts");
            return;
        }
        let n = actions.len() / starts.len();
        assert_eq!(n * starts.len(), actions.len(), "actions.len() must be a multiple of starts.len()");
        assert_eq!(traj.len(), actions.len(), "traj must be as long as actions");
        if n == 0 {
            return;
        }
        for ((start, acts), out) in starts.iter().zip(actions.chunks_exact(n)).zip(traj.chunks_exact_mut(n)) {
            let mut s = *start;
            for (&a, o) in acts.iter().zip(out.iter_mut()) {
                self.step(&mut s, a);
                *o = s;
            }
        }
    }
}
