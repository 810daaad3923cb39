//! What one safe-sampling step returns: the action, its status and the step's telemetry.

use super::*;

/// What the sampler chose.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Chosen {
    /// Candidate index within its round.
    pub index: u32,
    /// Round it came from (0 = first sampling, then resampling rounds).
    pub round: u32,
    /// Safe candidates in the set it was chosen from (the round, or the lazy chunk).
    pub safe_candidates: u32,
    /// Drawn from π_primary.
    pub from_primary: bool,
    /// Unclipped Gaussian draw of the first action.
    pub raw: Action,
    /// Policy mean at s_t.
    pub mean: Action,
    /// Minimum predicted clearance of the chosen trajectory (over f_θ* and, with
    /// [`SafeSampler::step_ensemble`], every member; over its certified states).
    pub min_clearance: f32,
    /// Predicted states its certificate covers: H, or fewer with the brake tail.
    pub plan_len: u32,
}

/// Outcome of a control step.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Status {
    /// A trajectory passed G(τ) = 0; its first action is applied.
    Safe(Chosen),
    /// No candidate of any round passed: the action is the [`brake`] fallback. The trainer
    /// ends the episode here ("learning from failure").
    NoSafeTrajectory,
}

/// Counters of one control step.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Telemetry {
    /// Candidates rolled out.
    pub candidates: u32,
    /// Candidates the filter rejected.
    pub rejected: u32,
    /// Rounds used (1 = no resampling).
    pub rounds: u32,
    /// Largest minimum predicted clearance over all candidates (how close to feasible).
    pub best_min_clearance: f32,
    /// Clearance evaluations spent by the filter beyond the predicted states.
    pub sweep_checks: u32,
    /// The step's candidate budget ran out (deployed mode's deadline).
    pub budget_spent: bool,
}

/// An action and why.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Decision {
    /// Apply this; always finite and inside the actuator range.
    pub action: Action,
    /// Safe (with the choice) or the fallback.
    pub status: Status,
    /// Counters.
    pub telemetry: Telemetry,
}

/// The decision for the certified candidate in workspace slot `j` (candidate `index` of
/// `round`, one of `safe`): its first action, clipped (belt and braces: never a non-finite
/// or out-of-range action), and what the slot recorded of it. One place for both the
/// chunks and the deployed mode's mean probe.
pub(super) fn chosen_decision<const K: usize, const H: usize>(
    ws: &Rollouts<K, H>,
    j: usize,
    index: u32,
    round: u32,
    safe: u32,
    bounds: &ActionBounds,
    telemetry: Telemetry,
) -> Option<Decision> {
    let (Some(action), Some(raw), Some(mean), Some(from_primary), Some(min_clearance), Some(plan_len)) = (
        ws.actions.first().and_then(|row| row.get(j)).copied(),
        ws.first_raw.get(j).copied(),
        ws.first_mean.get(j).copied(),
        ws.primary.get(j).copied(),
        ws.score.get(j).copied(),
        ws.len.get(j).copied(),
    ) else {
        return None;
    };
    let chosen =
        Chosen { index, round, safe_candidates: safe, from_primary, raw, mean, min_clearance, plan_len };
    Some(Decision { action: bounds.clip(action), status: Status::Safe(chosen), telemetry })
}
