//! The round's workspace of imagined trajectories and the block rollout that fills it.

use super::*;

/// Imagined trajectories of one round: storage for up to `K` candidates over up to `H` steps.
/// About `K·H·24` bytes; place it in a `static` on firmware, on the heap on the desktop.
#[repr(C)]
pub struct Rollouts<const K: usize, const H: usize> {
    /// `states[t][j]`: candidate j's predicted ŝ_{t+1+t}.
    pub states: [[ArmState; K]; H],
    /// `actions[t][j]`: the (clipped) action applied at step t.
    pub actions: [[Action; K]; H],
    /// Unclipped Gaussian draw of each candidate's first action (SafeSampler only).
    pub first_raw: [Action; K],
    /// Policy mean of each candidate's first action (SafeSampler only).
    pub first_mean: [Action; K],
    /// Drawn from π_primary (SafeSampler only).
    pub primary: [bool; K],
    /// Verdict of the filter (SafeSampler) or finite cost (RandomShooting).
    pub accepted: [bool; K],
    /// Minimum predicted clearance (SafeSampler) or trajectory cost (RandomShooting).
    pub score: [f32; K],
    /// Each candidate's certified stop box (SafeSampler and SafeShooting with plant bounds).
    pub stop: [StopBox; K],
    /// Each certified candidate's plan length: H, or with the brake tail the states its
    /// certificate covers (its first `len` actions, then the brake).
    pub len: [u32; K],
    /// `clearance[t][j]`: the round's filter's clearance of `states[t][j]`, computed by the
    /// SafeSampler's rollout from the state's [`Trig`] it already holds; read only by the
    /// checks of the same chunk, with the same filter (anything else recomputes).
    pub(super) clearance: [[f32; K]; H],
}

// SAFETY: f32 arrays, ArmState (Zeroable) and bool (0 = false).
unsafe impl<const K: usize, const H: usize> Zeroable for Rollouts<K, H> {}

impl<const K: usize, const H: usize> Rollouts<K, H> {
    /// Empty storage (const, so it can initialise a `static`).
    pub const ZERO: Self = Self {
        states: [[ArmState { q: [0.0; 2], qd: [0.0; 2] }; K]; H],
        actions: [[[0.0; 2]; K]; H],
        first_raw: [[0.0; 2]; K],
        first_mean: [[0.0; 2]; K],
        primary: [false; K],
        accepted: [false; K],
        score: [0.0; K],
        stop: [StopBox { centre: [0.0; 2], half: [0.0; 2] }; K],
        len: [0; K],
        clearance: [[0.0; K]; H],
    };

    /// Predicted states ŝ_{t+1} … ŝ_{t+h} of candidate `j`.
    pub fn trajectory(&self, j: usize, h: usize) -> impl Iterator<Item = &ArmState> + '_ {
        self.states.iter().take(h).filter_map(move |row| row.get(j))
    }

    /// The first `h` predicted states of candidate `j` with their clearances (see
    /// `clearance`: only for the chunk the current round's rollout wrote).
    pub(super) fn scored(&self, j: usize, h: usize) -> impl Iterator<Item = (&ArmState, f32)> + '_ {
        self.states
            .iter()
            .zip(&self.clearance)
            .take(h)
            .filter_map(move |(srow, crow)| Some((srow.get(j)?, *crow.get(j)?)))
    }

    /// Actions a_t … a_{t+h−1} of candidate `j`.
    pub fn action_sequence(&self, j: usize, h: usize) -> impl Iterator<Item = &Action> + '_ {
        self.actions.iter().take(h).filter_map(move |row| row.get(j))
    }
}

/// Seeds candidate `j` of a round: a distinct odd multiple keeps streams apart.
#[inline]
pub(crate) fn candidate_rng(round_seed: u64, j: usize) -> ControlRng {
    ControlRng::seed_from_u64(round_seed ^ (j as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

/// Rolls out the block of candidates `base .. base + LANES` over `h` steps. `propose` fills
/// the block's actions (clipped, raw, mean) from the block's current states and their
/// [`Trig`]s. Each predicted state's `Trig` is computed once and serves the dynamics, the
/// policy and, with a `filter`, the state's clearance for that filter's checks.
pub(super) fn rollout_block<const K: usize, const H: usize, M: Model + ?Sized, F>(
    dynamics: &M,
    filter: Option<&SafetyFilter<'_>>,
    start: &ArmState,
    h: usize,
    base: usize,
    ws: &mut Rollouts<K, H>,
    mut propose: F,
) where
    F: FnMut(
        usize,
        &[ArmState; LANES],
        &[Trig; LANES],
        &mut [Action; LANES],
        &mut [Action; LANES],
        &mut [Action; LANES],
    ),
{
    let mut cur = [*start; LANES];
    let mut sc = [trig(start.q); LANES];
    let mut next = [ArmState::default(); LANES];
    let mut act = [[0.0f32; 2]; LANES];
    let mut raw = [[0.0f32; 2]; LANES];
    let mut mean = [[0.0f32; 2]; LANES];
    for t in 0..h {
        propose(t, &cur, &sc, &mut act, &mut raw, &mut mean);
        dynamics.predict_block_trig(&cur, &sc, &act, &mut next);
        // The next states' trig: the next step's inputs, and their clearances now.
        if t + 1 < h || filter.is_some() {
            sc = trig_block(&next);
        }
        if let (Some(srow), Some(arow)) = (ws.states.get_mut(t), ws.actions.get_mut(t)) {
            let dst = srow.iter_mut().zip(arow.iter_mut()).skip(base);
            for ((s, a), (n, x)) in dst.zip(next.iter().zip(&act)) {
                *s = *n;
                *a = *x;
            }
        }
        if let (Some(f), Some(crow)) = (filter, ws.clearance.get_mut(t)) {
            for (c, (n, sc)) in crow.iter_mut().skip(base).zip(next.iter().zip(&sc)) {
                *c = f.clearance_from(n.q, *sc);
            }
        }
        if t == 0 {
            let dst = ws.first_raw.iter_mut().zip(ws.first_mean.iter_mut()).skip(base);
            for ((r, m), (rv, mv)) in dst.zip(raw.iter().zip(&mean)) {
                *r = *rv;
                *m = *mv;
            }
        }
        cur = next;
    }
}
