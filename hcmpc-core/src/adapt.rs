//! Online gain adaptation: the learned model corrected, per joint, by how much faster or
//! slower the real arm accelerates than the model predicts.
//!
//! The filter certifies the model's prediction. An arm whose gear or armature is 20 % off
//! accelerates 1.2–1.25 times what the model fitted to the nominal arm predicts, so from
//! rest a plan's full-torque first action already leaves the arm off its plan by the next
//! sample, and at speed near the obstacle no plan can be certified from where it is
//! (README, "Where it still fails"). A mismatch of the torque-to-inertia ratio scales the
//! velocity change of a period by one factor per joint, which a few periods of motion reveal:
//! [`GainEstimator`] estimates it, clamped to the plant bounds' stated `1 ± u` (the bounds
//! the stop boxes assume), and [`Adapted`] applies it to every prediction, so that the
//! rollouts, the filter, the re-checks and the monitor all see the corrected model.
//!
//! Every change of the gain changes the model the held plan was certified on, so the estimate
//! must not follow what the arm did not do. The monitor tolerates a velocity sample up to its
//! velocity tolerance off (3 rad/s on Reacher): a sample that far off is no fault, but a least
//! squares estimate with forgetting took its period's ratio at face value and went to a bound
//! in one step. Such a sample enters two periods, as the end of one and the start of the next
//! (whose prediction starts from it), and so two ratios. The estimator holds the ratios of the
//! last [`WINDOW`] periods of evidence per joint and estimates by their mean without the
//! highest and lowest (at least two each side once five are held, [`TRIM`]), so those two
//! ratios are never in it; with fewer than five held it moves only once [`MIN_EVIDENCE`] of
//! them agree within [`AGREEMENT`]; and the gain follows the estimate at most [`RATE`] per
//! period. What one glitch can do: on an arm whose ratio is constant, nothing (within the
//! rounding of the ratios); on one whose ratio varies ±2 % from period to period, shift the
//! estimate by the two ratios it displaced, 0.009 at most in the tests' sweep; among the
//! first periods, delay the first move until five periods are held, without pushing the gain
//! past the arm's. What it cannot do is pin the gain at a bound. Several glitches within one
//! window (more outlying ratios than the trim removes) can move it, by at most [`RATE`] a
//! period. On Reacher's simulated arms 20 % off (`tests/tests/adaptation_glitch.rs`), one
//! glitch moves the gain by 1e-4 at most at armature ×0.8 and ×1.2; at gear ×0.8 and ×1.2,
//! whose ratio varies with the motion (the gear scales the actuation, not the damping or the
//! coupling of the joints: 0.6–1.5 from period to period on the shoulder at ×1.2), 99 % of
//! glitches by less than 0.045 and none by more than 0.11, where the least squares estimate
//! moved by up to 0.46. An arm 20–25 % off is still found, within 0.01, by its fifth period
//! of evidence.
//!
//! A gain of exactly 1 leaves the model's prediction untouched, bit for bit; on an arm that
//! follows the model exactly every ratio is exactly 1 (the measured and the predicted change
//! are the same number), so is their trimmed mean, and the gain stays exactly 1: the
//! recursive-feasibility argument of [`crate::supervisor`] is unchanged.

use crate::arm::{Action, ArmState};
use crate::dynamics::Model;
use crate::mlp::LANES;

/// Per joint, the ratios of the last this many periods of evidence are held: about a third of
/// a 50-period episode. Sixteen trimmed by [`TRIM`] leave the mean of eight, so that on an arm
/// whose ratio varies ±2 % from period to period, the two ratios a glitch displaces move the
/// estimate by 0.009 at most in the tests' sweep (0.012 with twelve trimmed by three, 0.018
/// with eight by two), and on Reacher's simulated arm at gear ×0.8, whose ratio varies with
/// the motion, by 0.019 (0.036 with twelve).
pub const WINDOW: usize = 16;
/// The gain moves once this many periods of evidence are held, and until five are, only if
/// they agree within [`AGREEMENT`]. Three: a glitch enters two periods, so two ratios may both
/// be its own, while three hold at least one of the arm's, which the glitch's agree with only
/// if it is too small to matter; more would find an arm 20–25 % off later than its fifth
/// period.
pub const MIN_EVIDENCE: usize = 3;
/// From five periods of evidence on, the estimate is the mean of the held ratios without the
/// lowest and the highest `min(TRIM, (n − 1) / 2)` of them: at least two either side, so the
/// two ratios one glitch gives (both on one side when the velocity change reverses between
/// its periods) are never in the mean, and four once nine are held, for two glitches in one
/// window.
pub const TRIM: usize = 4;
/// Below five periods of evidence (too few to trim two either side), the gain moves only if
/// the held ratios span at most this, a fifth of Reacher's `u`: their median is then within
/// this of each of them, the arm's own among them, so a glitch it lets through shifts the
/// estimate by less than this, and a larger one delays the first move until five are held.
pub const AGREEMENT: f32 = 0.05;
/// The gain moves by at most this per period of evidence toward the estimate: from 1 to
/// either of Reacher's bounds (`1 ± 0.25`) in three periods, so an arm 20–25 % off is
/// found by its fifth period of evidence, and k periods the estimate should not have trusted
/// (more bad evidence than [`TRIM`] removes) move the gain by at most k times this.
pub const RATE: f32 = 0.1;
/// A period whose predicted velocity change is below this (rad/s) says little about the
/// gain: it is not used (a joint at rest, or coasting).
pub const MIN_DV: f32 = 0.2;
/// A period that starts or ends this close (rad) to joint 2's soft limit is not evidence:
/// the limit's reaction, which a learned model has not seen, is no gain of the motors.
pub const LIMIT_ZONE: f32 = 0.1;
/// A period whose own ratio is outside `[1/OUTLIER, OUTLIER]` is not evidence either (a
/// contact, a bounce, a model far off, a velocity sample off by more than about half the
/// period's predicted change): a gain mismatch within the bounds cannot make it. The band is
/// wider than the bounds' `1 ± u` so that an arm just outside them (within the out-of-bounds
/// rule's margin, which does not stop it) is still corrected up to the bound; the glitches it
/// lets through are the trim's.
pub const OUTLIER: f32 = 1.6;

/// The model with its velocity change scaled by `gain` per joint, and the angle moved by
/// half the extra velocity over the period.
#[derive(Clone, Copy, Debug)]
pub struct Adapted<'a, M: Model + ?Sized> {
    model: &'a M,
    gain: [f32; 2],
    dt: f32,
}

impl<'a, M: Model + ?Sized> Adapted<'a, M> {
    /// `model` corrected by `gain` (1 = unchanged) over periods of `dt` s.
    pub fn new(model: &'a M, gain: [f32; 2], dt: f32) -> Self {
        Self { model, gain, dt }
    }

    #[inline]
    fn correct(&self, s: &ArmState, p: ArmState) -> ArmState {
        let mut out = p;
        for j in 0..2 {
            let (Some(&g), Some(q), Some(v), Some(&v0)) =
                (self.gain.get(j), out.q.get_mut(j), out.qd.get_mut(j), s.qd.get(j))
            else {
                continue;
            };
            if g == 1.0 {
                continue;
            }
            let extra = (g - 1.0) * (*v - v0);
            *v += extra;
            *q += 0.5 * extra * self.dt;
        }
        out
    }
}

impl<M: Model + ?Sized> Model for Adapted<'_, M> {
    #[inline]
    fn predict(&self, s: &ArmState, a: &Action) -> ArmState {
        self.correct(s, self.model.predict(s, a))
    }

    #[inline]
    fn predict_block(&self, s: &[ArmState; LANES], a: &[Action; LANES], out: &mut [ArmState; LANES]) {
        self.model.predict_block(s, a, out);
        for (o, s) in out.iter_mut().zip(s) {
            *o = self.correct(s, *o);
        }
    }

    #[inline]
    fn predict_block_trig(
        &self,
        s: &[ArmState; LANES],
        sc: &[crate::arm::Trig; LANES],
        a: &[Action; LANES],
        out: &mut [ArmState; LANES],
    ) {
        self.model.predict_block_trig(s, sc, a, out);
        for (o, s) in out.iter_mut().zip(s) {
            *o = self.correct(s, *o);
        }
    }

    fn is_valid(&self) -> bool {
        self.model.is_valid() && self.gain.iter().all(|g| g.is_finite() && *g > 0.0)
    }
}

/// A period both estimators may learn from: every state finite, and neither end within
/// [`LIMIT_ZONE`] of joint 2's limit at `q2_limit` (the limit's torque is no actuation).
fn is_evidence(from: &ArmState, predicted: &ArmState, measured: &ArmState, q2_limit: f32) -> bool {
    let near = |s: &ArmState| libm::fabsf(crate::safety::angle_diff(s.q[1], 0.0)) >= q2_limit - LIMIT_ZONE;
    from.is_finite() && predicted.is_finite() && measured.is_finite() && !near(from) && !near(measured)
}

/// The held ratios `row[..n]`, sorted (an insertion sort of at most `W` finite values).
fn sorted<const W: usize>(row: &[f32; W], n: usize) -> [f32; W] {
    let mut v = [0.0f32; W];
    for (d, s) in v.iter_mut().zip(row.iter()).take(n) {
        *d = *s;
    }
    let Some(v_n) = v.get_mut(..n) else { return v };
    for i in 1..v_n.len() {
        let mut k = i;
        while k > 0 {
            let (Some(&a), Some(&b)) = (v_n.get(k - 1), v_n.get(k)) else { break };
            if a <= b {
                break;
            }
            v_n.swap(k - 1, k);
            k -= 1;
        }
    }
    v
}

/// Held ratios from which on the estimate is trimmed: two each side, the two ratios of one
/// glitch, leave one.
const TRIMMED_FROM: usize = 5;

/// What sorted ratios `v` say the gain is: nothing below [`MIN_EVIDENCE`] of them, or below
/// [`TRIMMED_FROM`] that do not agree within [`AGREEMENT`]; their median below that, and from
/// it on their mean without the lowest and highest `min(TRIM, (n − 1) / 2)`.
fn estimate(v: &[f32]) -> Option<f32> {
    let n = v.len();
    if n < MIN_EVIDENCE {
        return None;
    }
    if n < TRIMMED_FROM {
        let (first, last) = (v.first().copied()?, v.last().copied()?);
        if !(last - first <= AGREEMENT) {
            return None;
        }
        let (lo, hi) = (v.get((n - 1) / 2).copied()?, v.get(n / 2).copied()?);
        return Some(0.5 * (lo + hi));
    }
    let t = TRIM.min((n - 1) / 2);
    let kept = v.get(t..n - t)?;
    Some(kept.iter().sum::<f32>() / kept.len() as f32)
}

/// Per joint, the gain between the measured and the model's velocity change of a period,
/// estimated from the last [`WINDOW`] periods of evidence by a trimmed mean of their ratios
/// and followed at most [`RATE`] per period, within `[1 − u, 1 + u]`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct GainEstimator {
    ratios: [[f32; WINDOW]; 2],
    len: [u8; 2],
    next: [u8; 2],
    gain: [f32; 2],
    bound: f32,
    q2_limit: f32,
}

impl GainEstimator {
    /// No evidence yet: gain 1, within `1 ± u`, for an arm whose joint 2 has its soft limit
    /// at `|q2| = q2_limit` (the plant bounds').
    pub const fn new(u: f32, q2_limit: f32) -> Self {
        Self { ratios: [[0.0; WINDOW]; 2], len: [0; 2], next: [0; 2], gain: [1.0; 2], bound: u, q2_limit }
    }

    /// The current gain per joint.
    pub fn gain(&self) -> [f32; 2] {
        self.gain
    }

    /// Periods of evidence held for joint `j` (at most [`WINDOW`]).
    pub fn evidence(&self, j: usize) -> usize {
        self.len.get(j).map_or(0, |n| *n as usize)
    }

    /// Forget the evidence (a new episode: the arm may have changed).
    pub fn reset(&mut self) {
        *self = Self::new(self.bound, self.q2_limit);
    }

    /// One period's evidence: the state it started from, the model's (uncorrected)
    /// prediction of its end, and the measured end.
    pub fn update(&mut self, from: &ArmState, predicted: &ArmState, measured: &ArmState) {
        if !is_evidence(from, predicted, measured, self.q2_limit) {
            return;
        }
        let (lo, hi) = (1.0 - self.bound, 1.0 + self.bound);
        for j in 0..2 {
            let (Some(&v0), Some(&vp), Some(&vm), Some(row), Some(len), Some(next), Some(g)) = (
                from.qd.get(j),
                predicted.qd.get(j),
                measured.qd.get(j),
                self.ratios.get_mut(j),
                self.len.get_mut(j),
                self.next.get_mut(j),
                self.gain.get_mut(j),
            ) else {
                continue;
            };
            let (x, y) = (vp - v0, vm - v0);
            // Also y/x within [1/OUTLIER, OUTLIER] (so of x's sign), without a division.
            let (ax, ay) = (libm::fabsf(x), libm::fabsf(y));
            if ax < MIN_DV || x * y <= 0.0 || ay > OUTLIER * ax || ay * OUTLIER < ax {
                continue;
            }
            let r = y / x;
            if !r.is_finite() {
                continue;
            }
            if let Some(slot) = row.get_mut(*next as usize) {
                *slot = r;
            }
            *next = ((*next as usize + 1) % WINDOW) as u8;
            *len = (*len).saturating_add(1).min(WINDOW as u8);
            let n = *len as usize;
            let v = sorted(row, n);
            let Some(k) = v.get(..n).and_then(estimate) else { continue };
            let target = if !k.is_finite() {
                1.0
            } else if k < lo {
                lo
            } else if k > hi {
                hi
            } else {
                k
            };
            // The target itself once within a step (so a constant ratio is met bit for bit).
            let step = target - *g;
            *g = if libm::fabsf(step) <= RATE {
                target
            } else if step > 0.0 {
                *g + RATE
            } else {
                *g - RATE
            };
        }
    }
}

/// Periods whose ratio [`ResponseEstimator`] keeps per joint (the median of the last ones).
pub const RESPONSE_WINDOW: usize = 8;
/// A period's action must be at least this share of a full action (a velocity change of
/// `T_j·dt·share`, 1 rad/s on Reacher) to count for [`ResponseEstimator`]: the learned
/// model's own error in a period's Δq̇ is a few hundredths of a rad/s, so a ratio taken from a
/// smaller action would be mostly that error (with 0.125, the pipeline's seed-1 model read
/// 1.5 on arms at ±25 %).
pub const RESPONSE_MIN_SHARE: f32 = 0.25;
/// And the action's acceleration `T_j·|a_j|` must be at least this many times the nominal
/// damping's `D_j·|q̇_j|`: the ratio reads the whole prediction error as actuation, so an arm
/// whose damping is 25 % off moves it by at most 0.25 / 4 ≈ 0.06.
pub const RESPONSE_DAMPING_RATIO: f32 = 4.0;

/// How the arm responds to its actions, relative to the model, without the adaptation's
/// clamp: per joint, the median over the last [`RESPONSE_WINDOW`] periods that say something
/// about it of `r = 1 + (v_measured − v_predicted) / (T_j·a_j·dt)`, the prediction's error
/// read as a change of the actuation `T_j·a_j` (the plant bounds' nominal). An arm whose
/// motor is k times the model's gives r = k (a dead motor 0, a reversed one −1), one twice
/// as heavy about ½; periods where the damping is not small beside the action are left out
/// ([`RESPONSE_DAMPING_RATIO`]). The supervisor uses it to see an arm outside the plant
/// bounds (a median outside `1 ± u`, beyond a margin) and to scale the brake that then stops
/// it; it never changes a prediction.
///
/// Every finite ratio is evidence, however far out: a median is what one glitch (a contact,
/// a bad sample) cannot move, a single period's ratio changes it by at most one rank, while
/// an arm far outside the bounds gives such ratios period after period.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ResponseEstimator {
    ratios: [[f32; RESPONSE_WINDOW]; 2],
    len: [u8; 2],
    next: [u8; 2],
    q2_limit: f32,
    torque_accel: [f32; 2],
    damping: [f32; 2],
    dt: f32,
}

impl ResponseEstimator {
    /// No evidence yet, for an arm whose joint 2 has its soft limit at `|q2| = q2_limit`,
    /// whose full action accelerates joint j by `torque_accel[j]` (T_j) against a damping of
    /// `damping[j]` (D_j, per unit inertia), sampled every `dt`.
    pub const fn new(q2_limit: f32, torque_accel: [f32; 2], damping: [f32; 2], dt: f32) -> Self {
        Self {
            ratios: [[0.0; RESPONSE_WINDOW]; 2],
            len: [0; 2],
            next: [0; 2],
            q2_limit,
            torque_accel,
            damping,
            dt,
        }
    }

    /// Forget the evidence.
    pub fn reset(&mut self) {
        self.len = [0; 2];
        self.next = [0; 2];
    }

    /// One period's evidence: the state it started from, the action applied, the model's
    /// prediction of its end and the measured end. Periods near joint 2's limit (the limit's
    /// torque is no actuation), with a small action, or with a damping not small beside it,
    /// are no evidence.
    pub fn update(&mut self, from: &ArmState, action: &Action, predicted: &ArmState, measured: &ArmState) {
        if !is_evidence(from, predicted, measured, self.q2_limit) {
            return;
        }
        for j in 0..2 {
            let (
                Some(&a),
                Some(&v0),
                Some(&vp),
                Some(&vm),
                Some(&t),
                Some(&d),
                Some(row),
                Some(len),
                Some(next),
            ) = (
                action.get(j),
                from.qd.get(j),
                predicted.qd.get(j),
                measured.qd.get(j),
                self.torque_accel.get(j),
                self.damping.get(j),
                self.ratios.get_mut(j),
                self.len.get_mut(j),
                self.next.get_mut(j),
            )
            else {
                continue;
            };
            let acc = t * libm::fabsf(a);
            if !(libm::fabsf(a) >= RESPONSE_MIN_SHARE && acc >= RESPONSE_DAMPING_RATIO * d * libm::fabsf(v0))
            {
                continue;
            }
            let r = 1.0 + (vm - vp) / (t * a * self.dt);
            if !r.is_finite() {
                continue;
            }
            if let Some(slot) = row.get_mut(*next as usize) {
                *slot = r;
            }
            *next = ((*next as usize + 1) % RESPONSE_WINDOW) as u8;
            *len = (*len).saturating_add(1).min(RESPONSE_WINDOW as u8);
        }
    }

    /// Periods of evidence held for joint `j` (at most [`RESPONSE_WINDOW`]).
    pub fn evidence(&self, j: usize) -> usize {
        self.len.get(j).map_or(0, |n| *n as usize)
    }

    /// The median ratio of joint `j` (of an even count, the mean of the middle two); `None`
    /// without evidence.
    pub fn median(&self, j: usize) -> Option<f32> {
        let n = self.evidence(j);
        let row = self.ratios.get(j)?;
        if n == 0 {
            return None;
        }
        let v = sorted(row, n);
        let (lo, hi) = (v.get((n - 1) / 2).copied()?, v.get(n / 2).copied()?);
        Some(0.5 * (lo + hi))
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use std::string::String;
    use std::vec::Vec;
    use std::{format, vec};

    /// A linear arm: the velocity changes by `k·a·dt·T`, the angle by the mean velocity.
    struct Linear(f32);
    impl Model for Linear {
        fn predict(&self, s: &ArmState, a: &Action) -> ArmState {
            let mut o = *s;
            for ((q, v), u) in o.q.iter_mut().zip(o.qd.iter_mut()).zip(a) {
                let dv = self.0 * 200.0 * u * 0.02;
                *q += (*v + 0.5 * dv) * 0.02;
                *v += dv;
            }
            o
        }
    }

    fn episode(est: &mut GainEstimator, model: &Linear, arm: &Linear, steps: usize) -> ArmState {
        let mut s = ArmState::default();
        for t in 0..steps {
            let a = [if t % 4 < 2 { 0.8 } else { -0.6 }, if t % 3 == 0 { -1.0 } else { 0.5 }];
            let next = arm.predict(&s, &a);
            est.update(&s, &model.predict(&s, &a), &next);
            s = next;
        }
        s
    }

    #[test]
    fn the_estimate_finds_the_gain_and_the_adapted_model_predicts_the_arm() {
        let model = Linear(1.0);
        for k in [0.8f32, 0.9, 1.1, 1.2] {
            let arm = Linear(k);
            let mut est = GainEstimator::new(0.25, 3.0);
            let s = episode(&mut est, &model, &arm, 12);
            for g in est.gain() {
                assert!((g - k).abs() < 1e-4, "gain {g} for an arm {k} times the model");
            }
            let a = [0.3, -0.7];
            let adapted = Adapted::new(&model, est.gain(), 0.02).predict(&s, &a);
            let truth = arm.predict(&s, &a);
            for j in 0..2 {
                assert!((adapted.qd[j] - truth.qd[j]).abs() < 1e-3, "{k}: {adapted:?} vs {truth:?}");
                assert!((adapted.q[j] - truth.q[j]).abs() < 1e-4, "{k}: {adapted:?} vs {truth:?}");
            }
        }
    }

    #[test]
    fn an_arm_that_follows_the_model_leaves_it_untouched_bit_for_bit() {
        let model = Linear(1.0);
        let mut est = GainEstimator::new(0.25, 3.0);
        let s = episode(&mut est, &model, &model, 30);
        assert_eq!(est.gain(), [1.0, 1.0]);
        let a = [0.3, -0.7];
        let adapted = Adapted::new(&model, est.gain(), 0.02);
        assert_eq!(adapted.predict(&s, &a), model.predict(&s, &a));
        let (states, actions) = ([s; LANES], [a; LANES]);
        let (mut x, mut y) = ([ArmState::default(); LANES], [ArmState::default(); LANES]);
        adapted.predict_block(&states, &actions, &mut x);
        model.predict_block(&states, &actions, &mut y);
        assert_eq!(x, y);
    }

    /// A xorshift generator of uniform `[0, 1)` floats: the tests' own, so their sweeps are
    /// the same on every machine.
    struct Uniform(u64);
    impl Uniform {
        fn next(&mut self) -> f32 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 40) as f32 / (1u64 << 24) as f32
        }
        fn range(&mut self, lo: f32, hi: f32) -> f32 {
            lo + (hi - lo) * self.next()
        }
    }

    /// The toy model's velocity change of a period: `T·a·dt − D·v·dt`, T = 200, D = 1, dt = 0.02.
    fn toy_dv(v: f32, a: f32) -> f32 {
        200.0 * a * 0.02 - v * 0.02
    }

    fn toy(s: &ArmState, a: &Action) -> ArmState {
        let mut o = *s;
        for ((q, v), u) in o.q.iter_mut().zip(o.qd.iter_mut()).zip(a) {
            let dv = toy_dv(*v, *u);
            *q += (*v + 0.5 * dv) * 0.02;
            *v += dv;
        }
        o
    }

    /// A run of the toy arm whose true gain is `truth` (each period's velocity change
    /// `truth·(1 + ε)` times the model's, ε uniform within ±`noise`), driven by actions whose
    /// predicted velocity change is 0.2–4 rad/s, of random sign but back toward rest beyond
    /// 6 rad/s: the true states `s_0 … s_n` and the actions.
    fn toy_run(truth: f32, noise: f32, periods: usize, seed: u64) -> (Vec<ArmState>, Vec<Action>) {
        let mut rng = Uniform(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
        let mut s = ArmState::default();
        let (mut states, mut actions) = (vec![s], Vec::new());
        for _ in 0..periods {
            let mut a = [0.0f32; 2];
            for (u, &v) in a.iter_mut().zip(&s.qd) {
                let size = rng.range(0.2, 4.0);
                let sign = if v > 6.0 || (v >= -6.0 && rng.next() < 0.5) { -1.0 } else { 1.0 };
                *u = ((sign * size + 0.02 * v) / 4.0).clamp(-1.0, 1.0);
            }
            let mut next = s;
            for ((q, v), u) in next.q.iter_mut().zip(next.qd.iter_mut()).zip(a) {
                let dv = truth * (1.0 + rng.range(-noise, noise)) * toy_dv(*v, u);
                *q += (*v + 0.5 * dv) * 0.02;
                *v += dv;
            }
            states.push(next);
            actions.push(a);
            s = next;
        }
        (states, actions)
    }

    /// The gains after each period of `toy_run`'s run as the estimator sees it, the velocity
    /// of `joints` (a mask) in the sample `s_k` measured `glitch` rad/s off: the period ending
    /// at `s_k` ends there, the next starts there, its prediction the model's from there.
    fn toy_gains(
        states: &[ArmState],
        actions: &[Action],
        glitch: Option<(usize, [bool; 2], f32)>,
    ) -> Vec<[f32; 2]> {
        let measured = |t: usize| {
            let mut s = states[t];
            if let Some((k, joints, e)) = glitch
                && t == k
            {
                for (v, hit) in s.qd.iter_mut().zip(joints) {
                    if hit {
                        *v += e;
                    }
                }
            }
            s
        };
        // No joint limit: the runs wander.
        let mut est = GainEstimator::new(0.25, 100.0);
        let mut gains = Vec::new();
        for (t, a) in actions.iter().enumerate() {
            let from = measured(t);
            est.update(&from, &toy(&from, a), &measured(t + 1));
            gains.push(est.gain());
        }
        gains
    }

    const GLITCHES: [f32; 12] = [0.5, 1.0, 1.5, 2.0, 2.5, 2.9, -0.5, -1.0, -1.5, -2.0, -2.5, -2.9];

    #[test]
    fn one_glitch_within_the_monitors_tolerance_does_not_move_the_gain() {
        for truth in [0.8f32, 1.0, 1.24] {
            for noise in [0.0f32, 0.02] {
                let (mut worst, mut worst_at) = (0.0f32, String::new());
                // The glitch's ratios the outlier band lets through (the trim's to remove).
                let (mut held, mut ratios) = (0u32, 0u32);
                for seed in 1..=60u64 {
                    let (states, actions) = toy_run(truth, noise, 60, seed);
                    let clean = toy_gains(&states, &actions, None);
                    // After 10 to 24 periods of evidence (every period of these runs is).
                    let k = 11 + seed as usize % 15;
                    for e in GLITCHES {
                        for j in 0..2 {
                            let mut m = states[k];
                            m.qd[j] += e;
                            for (from, a, to) in
                                [(states[k - 1], actions[k - 1], m), (m, actions[k], states[k + 1])]
                            {
                                let (x, y) = (toy(&from, &a).qd[j] - from.qd[j], to.qd[j] - from.qd[j]);
                                let r = y / x;
                                held +=
                                    u32::from(x.abs() >= MIN_DV && (1.0 / OUTLIER..=OUTLIER).contains(&r));
                                ratios += 1;
                            }
                        }
                        for joints in [[true, false], [false, true], [true, true]] {
                            let gains = toy_gains(&states, &actions, Some((k, joints, e)));
                            for t in 0..gains.len() {
                                for j in 0..2 {
                                    let d = (gains[t][j] - clean[t][j]).abs();
                                    if noise == 0.0 {
                                        // A constant ratio (up to its rounding): it does not move.
                                        assert!(d < 1e-5, "{truth} {e} {joints:?} t {t}: {d}");
                                        assert!((gains[t][j] - truth).abs() < 1e-5 || t < 10);
                                    }
                                    if d > worst {
                                        (worst, worst_at) =
                                            (d, format!("seed {seed} k {k} e {e} {joints:?} t {t} j {j}"));
                                    }
                                }
                            }
                        }
                    }
                }
                std::eprintln!(
                    "truth {truth}, noise ±{noise}: a glitch moves the gain by at most {worst:.2e} ({worst_at}); \
                     {held} of its {ratios} ratios within the outlier band"
                );
                assert!(worst <= 0.02, "truth {truth} noise {noise}: {worst} at {worst_at}");
                // Not a sweep of glitches the band alone removes.
                assert!(held * 5 > ratios, "{held} of {ratios}");
            }
        }
    }

    #[test]
    fn an_arm_off_the_model_is_found_within_five_periods() {
        for truth in [0.8f32, 0.9, 1.1, 1.24] {
            for seed in 1..=20u64 {
                let (states, actions) = toy_run(truth, 0.0, 30, seed);
                let gains = toy_gains(&states, &actions, None);
                let found = gains.iter().position(|g| g.iter().all(|g| (g - truth).abs() < 0.01));
                // Periods 1-2: too few; from the third on 0.1 a period: 1.24 takes three steps.
                let within = if (truth - 1.0).abs() > 0.2 { 5 } else { 4 };
                assert!(
                    found.is_some_and(|t| t < within),
                    "{truth} seed {seed}: {found:?} {:?}",
                    &gains[..6]
                );
                // And it stays.
                assert!(gains.iter().skip(within).all(|g| g.iter().all(|g| (g - truth).abs() < 1e-5)));
                // Never past the truth on the way (the rate limit only slows it).
                assert!(gains.iter().all(|g| g.iter().all(|g| (g - 1.0) * (truth - g) >= -1e-6)));
            }
        }
        // With ±2 % per period: within 0.01 of the truth, on average over the rest of the run.
        for truth in [0.8f32, 1.24] {
            let (mut sum, mut count) = (0.0f32, 0u32);
            for seed in 1..=20u64 {
                let (states, actions) = toy_run(truth, 0.02, 50, seed);
                for g in toy_gains(&states, &actions, None).iter().skip(8) {
                    for g in g {
                        sum += (g - truth).abs();
                        count += 1;
                    }
                }
            }
            let mean = sum / count as f32;
            std::eprintln!("truth {truth}, noise ±0.02: mean |gain − truth| after 8 periods {mean:.4}");
            assert!(mean < 0.01, "{truth}: {mean}");
        }
    }

    #[test]
    fn the_gain_moves_only_on_agreeing_evidence_and_at_most_rate_a_period() {
        let model = Linear(1.0);
        let s = ArmState::default();
        let a = [1.0, 1.0];
        let period = |k: f32| (model.predict(&s, &a), Linear(k).predict(&s, &a));
        // Two periods are not enough, however they agree.
        let mut est = GainEstimator::new(0.25, 3.0);
        for _ in 0..2 {
            let (p, m) = period(1.2);
            est.update(&s, &p, &m);
        }
        assert_eq!((est.gain(), est.evidence(0)), ([1.0, 1.0], 2));
        // The third moves it by RATE, not to the estimate.
        let (p, m) = period(1.2);
        est.update(&s, &p, &m);
        assert!(est.gain().iter().all(|g| (g - (1.0 + RATE)).abs() < 1e-6), "{:?}", est.gain());
        // Three of four that disagree by more than AGREEMENT: nothing moves until five.
        let mut est = GainEstimator::new(0.25, 3.0);
        for k in [1.2, 1.2, 1.3, 1.2] {
            let (p, m) = period(k);
            est.update(&s, &p, &m);
            assert_eq!(est.gain(), [1.0, 1.0], "ratio {k}");
        }
        let (p, m) = period(1.2);
        est.update(&s, &p, &m);
        assert!(est.gain().iter().all(|g| (g - (1.0 + RATE)).abs() < 1e-6), "{:?}", est.gain());
        // Evidence the trim cannot remove (the whole window at the bound's far side) turns the
        // gain round by at most RATE a period.
        let mut est = GainEstimator::new(0.25, 3.0);
        episode(&mut est, &model, &Linear(1.24), 12);
        let mut before = est.gain();
        for _ in 0..WINDOW {
            let (p, m) = period(0.76);
            est.update(&s, &p, &m);
            for (g, b) in est.gain().iter().zip(before) {
                assert!((g - b).abs() <= RATE + 1e-6, "{g} after {b}");
            }
            before = est.gain();
        }
        assert!(est.gain().iter().all(|g| (g - 0.76).abs() < 1e-5), "{:?}", est.gain());
    }

    #[test]
    fn a_glitch_among_the_first_periods_does_not_push_the_gain_past_the_arm() {
        // The gain on the way from 1 to the truth, never beyond it, wherever among the first
        // periods the glitch falls (fewer than five held: the agreement rule).
        for truth in [0.8f32, 1.0, 1.24] {
            for seed in 1..=30u64 {
                let (states, actions) = toy_run(truth, 0.0, 20, seed);
                for k in 1..6 {
                    for e in GLITCHES {
                        for g in toy_gains(&states, &actions, Some((k, [true, true], e))) {
                            for g in g {
                                let (lo, hi) = (truth.min(1.0) - 1e-6, truth.max(1.0) + 1e-6);
                                assert!(lo <= g && g <= hi, "{truth} seed {seed} k {k} e {e}: {g}");
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn periods_that_say_nothing_about_the_gain_are_not_evidence() {
        let model = Linear(1.0);
        let arm = Linear(1.2);
        // Held for many periods, none of these moves the gain or is held as evidence.
        type Case = (&'static str, ArmState, Action, fn(&ArmState) -> ArmState);
        let cases: [Case; 6] = [
            ("a predicted change below MIN_DV", ArmState::default(), [0.049, -0.049], |m| *m),
            ("a measured change of the other sign", ArmState::default(), [0.5, -0.5], |m| ArmState {
                q: m.q,
                qd: [-m.qd[0], -m.qd[1]],
            }),
            ("no measured change", ArmState { q: [0.0; 2], qd: [1.0, -1.0] }, [0.5, 0.5], |_| ArmState {
                q: [0.0; 2],
                qd: [1.0, -1.0],
            }),
            ("a start near joint 2's limit", ArmState { q: [0.0, -2.95], qd: [0.0; 2] }, [0.5, 0.5], |m| *m),
            ("an end near joint 2's limit", ArmState { q: [0.0, 2.89], qd: [0.0, 0.5] }, [1.0, 1.0], |m| {
                ArmState { q: [m.q[0], 2.91], qd: m.qd }
            }),
            ("a non-finite measurement", ArmState::default(), [0.5, 0.5], |m| ArmState {
                q: m.q,
                qd: [m.qd[0], f32::INFINITY],
            }),
        ];
        for (what, from, a, measure) in cases {
            let mut est = GainEstimator::new(0.25, 3.0);
            for _ in 0..2 * WINDOW {
                est.update(&from, &model.predict(&from, &a), &measure(&arm.predict(&from, &a)));
            }
            assert_eq!((est.gain(), est.evidence(0), est.evidence(1)), ([1.0; 2], 0, 0), "{what}");
        }
        // A non-finite prediction or start neither.
        let mut est = GainEstimator::new(0.25, 3.0);
        let (s, a) = (ArmState::default(), [0.5, 0.5]);
        for _ in 0..WINDOW {
            est.update(&s, &ArmState { q: [0.0; 2], qd: [f32::NAN, 1.0] }, &arm.predict(&s, &a));
            est.update(
                &ArmState { q: [f32::NAN, 0.0], qd: [0.0; 2] },
                &model.predict(&s, &a),
                &arm.predict(&s, &a),
            );
        }
        assert_eq!((est.gain(), est.evidence(0), est.evidence(1)), ([1.0; 2], 0, 0));
        // And an estimate, once made, stays what it was through them.
        let mut est = GainEstimator::new(0.25, 3.0);
        episode(&mut est, &model, &arm, 12);
        let held = est;
        for (_, from, a, measure) in cases {
            est.update(&from, &model.predict(&from, &a), &measure(&Linear(0.5).predict(&from, &a)));
        }
        assert_eq!(est, held);
    }

    #[test]
    fn on_an_arm_that_follows_the_model_the_gain_is_one_bit_for_bit_whatever_the_motion() {
        for seed in 1..=20u64 {
            let (_, actions) = toy_run(1.0, 0.0, 1, seed);
            let mut rng = Uniform(seed);
            let mut est = GainEstimator::new(0.25, 3.0);
            let mut s = ArmState { q: [0.0, 0.5], qd: [0.0; 2] };
            for t in 0..300 {
                // Random actions (any size, so some periods are evidence and some are not).
                let a = if t == 0 { actions[0] } else { [rng.range(-1.0, 1.0), rng.range(-1.0, 1.0)] };
                let next = toy(&s, &a);
                est.update(&s, &toy(&s, &a), &next);
                assert_eq!(est.gain(), [1.0, 1.0], "seed {seed} t {t}");
                s = next;
                s.q[1] = s.q[1].clamp(-2.0, 2.0);
            }
            assert!(est.evidence(0) == WINDOW && est.evidence(1) == WINDOW);
        }
    }

    #[test]
    fn the_response_sees_arms_beyond_the_bounds_and_one_glitch_does_not_move_it() {
        let model = Linear(1.0);
        // Down to a dead or reversed motor, up to one five times the model's.
        for k in [-1.0f32, 0.0, 0.1, 0.5, 0.76, 1.0, 1.24, 2.0, 5.0] {
            let mut est = ResponseEstimator::new(3.0, [200.0; 2], [0.0; 2], 0.02);
            let mut s = ArmState::default();
            for t in 0..12 {
                let a = [if t % 4 < 2 { 0.8 } else { -0.6 }, if t % 3 == 0 { -1.0 } else { 0.5 }];
                let next = Linear(k).predict(&s, &a);
                est.update(&s, &a, &model.predict(&s, &a), &next);
                s = next;
            }
            for j in 0..2 {
                assert_eq!(est.evidence(j), RESPONSE_WINDOW);
                let m = est.median(j).unwrap();
                assert!((m - k).abs() < 1e-4, "joint {j}: median {m} for an arm {k} times the model");
            }
            // One glitch (a velocity sample 2.9 rad/s off) moves the median by one rank at most.
            let a = [0.8, 0.5];
            let mut glitch = Linear(k).predict(&s, &a);
            glitch.qd[0] += 2.9;
            est.update(&s, &a, &model.predict(&s, &a), &glitch);
            assert!((est.median(0).unwrap() - k).abs() < 1e-4);
        }
        // Small changes, periods at the limit and non-finite evidence are not evidence.
        let mut est = ResponseEstimator::new(3.0, [200.0; 2], [0.0; 2], 0.02);
        let s = ArmState::default();
        let small = [0.02, 0.02];
        est.update(&s, &small, &model.predict(&s, &small), &Linear(2.0).predict(&s, &small));
        let at = ArmState { q: [0.0, 2.95], qd: [0.0; 2] };
        est.update(&at, &[1.0; 2], &model.predict(&at, &[1.0; 2]), &Linear(2.0).predict(&at, &[1.0; 2]));
        est.update(&s, &[1.0; 2], &ArmState { q: [0.0; 2], qd: [f32::NAN, 1.0] }, &s);
        assert_eq!((est.evidence(0), est.evidence(1), est.median(0)), (0, 0, None));
        // A period whose damping is not small beside its action says nothing either.
        let mut est = ResponseEstimator::new(3.0, [200.0; 2], [1.0; 2], 0.02);
        let fast = ArmState { q: [0.0; 2], qd: [20.0, 5.0] };
        let a = [0.3, 0.3];
        est.update(&fast, &a, &model.predict(&fast, &a), &Linear(2.0).predict(&fast, &a));
        assert_eq!((est.evidence(0), est.evidence(1)), (0, 1), "60 < 4 x 20, 60 >= 4 x 5");
    }

    #[test]
    fn the_estimate_stays_within_the_stated_bounds_and_ignores_bad_evidence() {
        let model = Linear(1.0);
        let mut est = GainEstimator::new(0.25, 3.0);
        episode(&mut est, &model, &Linear(1.5), 12);
        assert_eq!(est.gain(), [1.25, 1.25]);
        let mut est = GainEstimator::new(0.25, 3.0);
        episode(&mut est, &model, &Linear(0.65), 12);
        assert_eq!(est.gain(), [0.75, 0.75]);
        // Periods no gain within the bounds explains (a contact, a bounce) are not evidence.
        for k in [2.0, 0.3, -1.0] {
            let mut est = GainEstimator::new(0.25, 3.0);
            episode(&mut est, &model, &Linear(k), 12);
            assert_eq!(est.gain(), [1.0, 1.0], "an arm {k} times the model");
        }
        // Nor are periods at joint 2's limit.
        let mut est = GainEstimator::new(0.25, 3.0);
        let at = ArmState { q: [0.0, 2.95], qd: [0.0; 2] };
        est.update(&at, &Linear(1.0).predict(&at, &[1.0, 1.0]), &Linear(1.2).predict(&at, &[1.0, 1.0]));
        assert_eq!(est.gain(), [1.0, 1.0]);
        // Non-finite evidence and periods without motion change nothing.
        let mut est = GainEstimator::new(0.25, 3.0);
        let s = ArmState::default();
        let bad = ArmState { q: [0.0; 2], qd: [f32::NAN, 1.0] };
        est.update(&s, &bad, &s);
        est.update(&s, &s, &bad);
        est.update(&s, &s, &ArmState { q: [0.0; 2], qd: [5.0, 5.0] });
        assert_eq!(est.gain(), [1.0, 1.0]);
        est.reset();
        assert_eq!(est, GainEstimator::new(0.25, 3.0));
        // A non-positive or non-finite gain makes the adapted model invalid.
        assert!(!Adapted::new(&model, [f32::NAN, 1.0], 0.02).is_valid());
        assert!(!Adapted::new(&model, [0.0, 1.0], 0.02).is_valid());
    }
}
