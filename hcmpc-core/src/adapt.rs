//! Online gain adaptation: the learned model corrected, per joint, by how much faster or
//! slower the real arm accelerates than the model predicts.
//!
//! The filter certifies the model's prediction. An arm whose gear or armature is 20 % off
//! accelerates 1.2–1.25 times what the model fitted to the nominal arm predicts, so from
//! rest a plan's full-torque first action already leaves the arm off its plan by the next
//! sample, and at speed near the obstacle no plan can be certified from where it is
//! (README, "Where it still fails"). A mismatch of the torque-to-inertia ratio scales the
//! velocity change of a period by one factor per joint, which two samples of motion reveal:
//! [`GainEstimator`] estimates it by recursive least squares with forgetting, clamped to
//! the plant bounds' stated `1 ± u` (the bounds the stop boxes assume), and [`Adapted`]
//! applies it to every prediction, so that the rollouts, the filter, the re-checks and the
//! monitor all see the corrected model.
//!
//! A gain of exactly 1 leaves the model's prediction untouched, bit for bit; on an arm that
//! follows the model exactly the estimate is exactly 1 (numerator and denominator are the
//! same sums), so the recursive-feasibility argument of [`crate::supervisor`] is unchanged.

use crate::arm::{Action, ArmState};
use crate::dynamics::Model;
use crate::mlp::LANES;

/// Forgetting factor of the estimate: about the last ten periods count.
pub const FORGET: f32 = 0.9;
/// A period whose predicted velocity change is below this (rad/s) says little about the
/// gain: it is not used (a joint at rest, or coasting).
pub const MIN_DV: f32 = 0.2;
/// A period that starts or ends this close (rad) to joint 2's soft limit is not evidence:
/// the limit's reaction, which a learned model has not seen, is no gain of the motors.
pub const LIMIT_ZONE: f32 = 0.1;
/// A period whose own ratio is outside `[1/OUTLIER, OUTLIER]` is not evidence either (a
/// contact, a bounce, a model far off): a gain mismatch within the bounds cannot make it.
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

/// Recursive least squares of the per-joint gain between the measured and the model's
/// velocity change, clamped to `[1 − u, 1 + u]`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct GainEstimator {
    num: [f32; 2],
    den: [f32; 2],
    gain: [f32; 2],
    bound: f32,
    q2_limit: f32,
}

impl GainEstimator {
    /// No evidence yet: gain 1, within `1 ± u`, for an arm whose joint 2 has its soft limit
    /// at `|q2| = q2_limit` (the plant bounds').
    pub const fn new(u: f32, q2_limit: f32) -> Self {
        Self { num: [0.0; 2], den: [0.0; 2], gain: [1.0; 2], bound: u, q2_limit }
    }

    /// The current gain per joint.
    pub fn gain(&self) -> [f32; 2] {
        self.gain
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
        for j in 0..2 {
            let (Some(&v0), Some(&vp), Some(&vm), Some(n), Some(d), Some(g)) = (
                from.qd.get(j),
                predicted.qd.get(j),
                measured.qd.get(j),
                self.num.get_mut(j),
                self.den.get_mut(j),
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
            *n = FORGET * *n + x * y;
            *d = FORGET * *d + x * x;
            let k = *n / *d;
            let (lo, hi) = (1.0 - self.bound, 1.0 + self.bound);
            *g = if !k.is_finite() {
                1.0
            } else if k < lo {
                lo
            } else if k > hi {
                hi
            } else {
                k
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
        let mut v = [0.0f32; RESPONSE_WINDOW];
        for (d, s) in v.iter_mut().zip(row.iter()).take(n) {
            *d = *s;
        }
        let v = v.get_mut(..n)?;
        // Insertion sort of at most eight finite values.
        for i in 1..v.len() {
            let mut k = i;
            while k > 0 {
                let (Some(&a), Some(&b)) = (v.get(k - 1), v.get(k)) else { break };
                if a <= b {
                    break;
                }
                v.swap(k - 1, k);
                k -= 1;
            }
        }
        let (lo, hi) = (v.get((n - 1) / 2).copied()?, v.get(n / 2).copied()?);
        Some(0.5 * (lo + hi))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
