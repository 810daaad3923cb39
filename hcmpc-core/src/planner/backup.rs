//! What runs when no plan is certified: the brake, the plant-set shield on a chosen first
//! action, and the brake tails (a certified prefix, then the brake).

use super::*;

/// The documented fallback when no trajectory is safe: oppose the joint velocities,
/// `a = clip(−gain · q̇)`, to stop the arm as fast as the actuators allow. It is **not**
/// proven safe; it is what a controller does when it cannot prove anything better.
pub fn brake(state: &ArmState, gain: f32, bounds: &ActionBounds) -> Action {
    let a = [-gain * state.qd[0], -gain * state.qd[1]];
    // A NaN velocity clips to the lower bound; callers reject non-finite states before.
    let a = if state.is_finite() { a } else { [0.0, 0.0] };
    bounds.clip(a)
}

/// With the filter's plant-set shield on ([`SafetyFilter::with_shield`]), a certified
/// candidate `j` stays certified only if the shield admits its first action from `state`.
pub(super) fn shield_first<const K: usize, const H: usize>(
    filter: &SafetyFilter<'_>,
    state: &ArmState,
    ws: &Rollouts<K, H>,
    j: usize,
    v: &mut Verdict,
    checks: &mut u32,
) {
    if !(v.safe && filter.shielded()) {
        return;
    }
    let first = ws.actions.first().and_then(|row| row.get(j)).copied();
    let mut c = 0u32;
    v.safe = first.is_some_and(|a| filter.admits_brake_tube(state, crate::plant::Law::Held(a), &mut c));
    *checks = checks.saturating_add(c);
}

/// The brake-tail pass over workspace slots `0 .. n`, none of which is certified over the
/// whole horizon: slot j's `len` holds its certified prefix p; m = p, p/2, … 1 is tried until
/// [`SafetyFilter::check`] over its first m states passes (the same check, from the same
/// state, as any plan of m states: its stop box is that of ŝ_{t+m}, one trajectory's check
/// budget covers the motions and the box, so the supervisor's re-checks of the remainder ask
/// what this one asked). A slot that passes is accepted with `len = m` and that verdict's box
/// and minimum clearance. With `first_only` (the deployed mode: the lowest certified index is
/// chosen) the pass stops at the first. Measured on seeds 3 and 5, that beat taking the
/// longest tail (which would prefer a candidate that goes around the obstacle over the mean
/// cut short in front of it).
///
/// `budget` is what is left of the step's tail work ([`TAIL_BUDGET_CHUNKS`] trajectories'
/// worth of checks, at most what the step's check budget has left; a try costs its checks
/// and its m clearance evaluations): a try it cannot pay for in full is not started, so the
/// deployed step's worst case grows by a bounded amount. Each try may spend at most `limit`
/// checks. Returns the accepted.
#[allow(clippy::too_many_arguments)]
pub(super) fn brake_tails<const K: usize, const H: usize>(
    filter: &SafetyFilter<'_>,
    state: &ArmState,
    ws: &mut Rollouts<K, H>,
    n: usize,
    limit: u32,
    first_only: bool,
    budget: &mut u32,
    checks: &mut u32,
) -> u32 {
    let per_try = filter.sweep().max_checks.min(limit);
    let mut safe = 0u32;
    for j in 0..n {
        let p = ws.len.get(j).copied().unwrap_or(0) as usize;
        if let Some(len) = ws.len.get_mut(j) {
            *len = 0;
        }
        let mut m = p;
        while m >= 1 && *budget >= per_try.saturating_add(m as u32) {
            let v = filter.check_scored_within(state, ws.scored(j, m), limit);
            *budget = budget.saturating_sub(v.sweep_checks.saturating_add(m as u32));
            *checks = checks.saturating_add(v.sweep_checks);
            if v.safe {
                if let (Some(acc), Some(sc), Some(stop), Some(len)) =
                    (ws.accepted.get_mut(j), ws.score.get_mut(j), ws.stop.get_mut(j), ws.len.get_mut(j))
                {
                    (*acc, *sc, *stop, *len) = (true, v.min_clearance, v.stop, m as u32);
                    safe += 1;
                }
                break;
            }
            m /= 2;
        }
        if first_only && safe > 0 {
            break;
        }
    }
    safe
}
