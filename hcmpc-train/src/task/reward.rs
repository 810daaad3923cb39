//! The reward of appendix A.1: `r = -d_dist + d_prox - d_failure`, plus Reacher's optional
//! control cost.

/// Reward parameters. The thesis names the terms but not their constants; these are ours.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RewardParams {
    /// Weight of the fingertip-goal distance (Reacher-v5: 1).
    pub dist_weight: f64,
    /// The proximity bonus is paid while the fingertip is within this distance of the goal, m.
    /// 2 cm: the fingertip sphere (1 cm) touching the goal marker (0.9 cm) and a little more.
    pub prox_radius: f64,
    /// Size of the proximity bonus per step: half a typical mid-episode distance term, so
    /// sitting on the goal clearly beats hovering near it.
    pub prox_bonus: f64,
    /// Control cost weight on `|a|^2` of the action as given (Reacher-v5 uses 0.1; the
    /// thesis' reward has none, hence 0 by default).
    pub ctrl_weight: f64,
    /// Weight w of the failure cost `d_failure = w · n_remaining · d_dist` (appendix A.1: 1).
    pub failure_weight: f64,
}

impl Default for RewardParams {
    fn default() -> Self {
        Self { dist_weight: 1.0, prox_radius: 0.02, prox_bonus: 0.05, ctrl_weight: 0.0, failure_weight: 1.0 }
    }
}

/// The terms of one step's reward, each as a non-negative magnitude.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RewardTerms {
    /// `d_dist`: fingertip-goal distance, m (unweighted).
    pub dist: f64,
    /// `d_prox`: the bonus actually paid.
    pub prox: f64,
    /// Control cost paid.
    pub ctrl: f64,
    /// `d_failure = w · n_remaining · d_dist` on the failing transition, else 0.
    pub failure: f64,
}

impl RewardTerms {
    /// `-w d_dist + d_prox - ctrl - d_failure`.
    pub fn total(&self, p: &RewardParams) -> f64 {
        -p.dist_weight * self.dist + self.prox - self.ctrl - self.failure
    }
}

impl RewardParams {
    /// Terms of an ordinary step that ended at distance `dist` under `action`.
    pub fn step_terms(&self, dist: f64, action: [f64; 2]) -> RewardTerms {
        RewardTerms {
            dist,
            prox: if dist < self.prox_radius { self.prox_bonus } else { 0.0 },
            ctrl: self.ctrl_weight * (action[0] * action[0] + action[1] * action[1]),
            failure: 0.0,
        }
    }

    /// Terms of "learning from failure": no safe trajectory was found at distance `dist` with
    /// `n_remaining` steps left, so the episode ends and pays `w · n_remaining · d_dist` at once
    /// (no action is taken, so no distance, bonus or control term besides).
    pub fn failure_terms(&self, dist: f64, n_remaining: usize) -> RewardTerms {
        RewardTerms {
            dist: 0.0,
            prox: 0.0,
            ctrl: 0.0,
            failure: self.failure_weight * n_remaining as f64 * dist,
        }
    }
}
