//! The Gaussian policy π_φ(a|s) = N(μ_φ(o(s)), Σ) of eq. 2.9 with a hand-set diagonal Σ.
//!
//! The observation `o(s)` is built from an (imagined or measured) state, the goal and the
//! obstacles, in one of the [`ObservationKind`] layouts shared with the simulator.

use crate::arm::{ACTION, Action};
use crate::arm::{ArmGeometry, ArmState, Obstacle, Point, Trig, trig};
use crate::error::ConfigError;
use crate::mlp::{Block, LANES, Mlp, from_block};
use crate::norm::Normalizer;
use crate::rng::{Rng, normal_pair};
use crate::zeroable::Zeroable;

/// What the policy sees. The first ten values are Reacher-v5's observation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(u8)]
pub enum ObservationKind {
    /// `[cos q1, cos q2, sin q1, sin q2, goal_x, goal_y, qd1, qd2, tip_x − goal_x,
    /// tip_y − goal_y]` (Reacher-v5).
    Reacher10 = 0,
    /// Reacher10 followed by `[tip_x − obs_x, tip_y − obs_y, obs_radius]` of the first
    /// obstacle (zeros without one).
    Reacher13 = 1,
}

impl ObservationKind {
    /// Values in the observation.
    pub const fn dim(self) -> usize {
        match self {
            ObservationKind::Reacher10 => 10,
            ObservationKind::Reacher13 => 13,
        }
    }
    /// The layout with this wire code.
    pub const fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(ObservationKind::Reacher10),
            1 => Some(ObservationKind::Reacher13),
            _ => None,
        }
    }

    /// Writes the observation into `out` (values past the layout's size are set to 0).
    pub fn observe(
        self,
        geometry: &ArmGeometry,
        s: &ArmState,
        goal: Point,
        obstacles: &[Obstacle],
        out: &mut [f32],
    ) {
        self.observe_from(geometry, s, trig(s.q), goal, obstacles, out)
    }

    /// [`observe`](Self::observe) from the state's [`Trig`] `sc = trig(s.q)`.
    pub fn observe_from(
        self,
        geometry: &ArmGeometry,
        s: &ArmState,
        sc: Trig,
        goal: Point,
        obstacles: &[Obstacle],
        out: &mut [f32],
    ) {
        let [s1, c1, s2, c2] = sc;
        // One sincos per joint serves the observation and the fingertip.
        let tip = geometry.kinematics_from(sc).1;
        let mut v = [0.0f32; 13];
        v[..10].copy_from_slice(&[
            c1,
            c2,
            s1,
            s2,
            goal[0],
            goal[1],
            s.qd[0],
            s.qd[1],
            tip[0] - goal[0],
            tip[1] - goal[1],
        ]);
        if let (ObservationKind::Reacher13, Some(o)) = (self, obstacles.first()) {
            let c = o.centre();
            v[10..].copy_from_slice(&[tip[0] - c[0], tip[1] - c[1], o.radius()]);
        }
        out.iter_mut().for_each(|x| *x = 0.0);
        for (o, x) in out.iter_mut().zip(v.iter().take(self.dim())) {
            *o = *x;
        }
    }

    /// [`observe_from`](Self::observe_from) of one state, normalized by `norm` (the single-state
    /// twin of [`observe_block`](Self::observe_block)).
    pub fn observe_normalized<const O: usize>(
        self,
        geometry: &ArmGeometry,
        s: &ArmState,
        sc: Trig,
        task: &Task<'_>,
        norm: &Normalizer<O>,
    ) -> [f32; O] {
        let mut o = [0.0; O];
        self.observe_from(geometry, s, sc, task.goal, task.obstacles, &mut o);
        norm.normalize(&o)
    }

    /// The normalized observations of a block of states, feature-major: row i, lane l is
    /// `norm.normalize_one(i, v)` of value i of [`observe_from`](Self::observe_from) for
    /// state l, bit for bit. Built row by row over the lanes (no per-state arrays to
    /// transpose), as the block kernels read it.
    pub fn observe_block<const O: usize>(
        self,
        geometry: &ArmGeometry,
        s: &[ArmState; LANES],
        sc: &[Trig; LANES],
        task: &Task<'_>,
        norm: &Normalizer<O>,
        out: &mut Block<O>,
    ) {
        let (goal, obstacles) = (task.goal, task.obstacles);
        let tip: [Point; LANES] =
            core::array::from_fn(|l| sc.get(l).map_or([f32::NAN; 2], |sc| geometry.kinematics_from(*sc).1));
        let obstacle = match (self, obstacles.first()) {
            (ObservationKind::Reacher13, Some(o)) => Some((o.centre(), o.radius())),
            _ => None,
        };
        let dim = self.dim();
        // Feature by feature, a plain loop over the lanes (one branch per feature, not per
        // value): the same values as `observe`, vectorised.
        #[inline(always)]
        fn fill<const O: usize>(
            norm: &Normalizer<O>,
            i: usize,
            row: &mut [f32; LANES],
            f: impl Fn(usize) -> f32,
        ) {
            for (l, x) in row.iter_mut().enumerate() {
                *x = norm.normalize_one(i, f(l));
            }
        }
        for (i, row) in out.iter_mut().enumerate() {
            let sc = |l: usize, k: usize| sc.get(l).and_then(|v| v.get(k)).copied().unwrap_or(0.0);
            let tip = |l: usize, k: usize| tip.get(l).and_then(|v| v.get(k)).copied().unwrap_or(0.0);
            let qd = |l: usize, k: usize| s.get(l).and_then(|v| v.qd.get(k)).copied().unwrap_or(0.0);
            match (i, obstacle) {
                _ if i >= dim => fill(norm, i, row, |_| 0.0),
                (0, _) => fill(norm, i, row, |l| sc(l, 1)),
                (1, _) => fill(norm, i, row, |l| sc(l, 3)),
                (2, _) => fill(norm, i, row, |l| sc(l, 0)),
                (3, _) => fill(norm, i, row, |l| sc(l, 2)),
                (4, _) => fill(norm, i, row, |_| goal[0]),
                (5, _) => fill(norm, i, row, |_| goal[1]),
                (6, _) => fill(norm, i, row, |l| qd(l, 0)),
                (7, _) => fill(norm, i, row, |l| qd(l, 1)),
                (8, _) => fill(norm, i, row, |l| tip(l, 0) - goal[0]),
                (9, _) => fill(norm, i, row, |l| tip(l, 1) - goal[1]),
                (10, Some((c, _))) => fill(norm, i, row, |l| tip(l, 0) - c[0]),
                (11, Some((c, _))) => fill(norm, i, row, |l| tip(l, 1) - c[1]),
                (12, Some((_, r))) => fill(norm, i, row, |_| r),
                _ => fill(norm, i, row, |_| 0.0),
            }
        }
    }
}

pub use crate::arm::{ActionBounds, Task};

/// π_φ: mean network over `O` observation values with hidden sizes `P1`, `P2`.
#[derive(Clone, Debug, PartialEq)]
#[repr(C)]
pub struct GaussianPolicy<const O: usize, const P1: usize, const P2: usize> {
    /// μ_φ, `O -> P1 -> P2 -> 2`, in action units.
    pub mean: Mlp<O, P1, P2, ACTION>,
    /// Statistics of the observation.
    pub obs_norm: Normalizer<O>,
    /// Layout of the observation; its `dim()` must be `O`.
    pub obs: ObservationKind,
}

// SAFETY: every field is Zeroable; ObservationKind's discriminant 0 exists.
unsafe impl<const O: usize, const P1: usize, const P2: usize> Zeroable for GaussianPolicy<O, P1, P2> {}

/// The per-dimension standard deviation of Σ (the thesis tunes it by hand, 0.5 to 3.0).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct PolicyStd([f32; ACTION]);

impl PolicyStd {
    /// Checked: finite and > 0 (a `const fn`, like the other checked constructors).
    pub const fn new(std: [f32; ACTION]) -> Result<Self, ConfigError> {
        let mut i = 0;
        while i < ACTION {
            #[allow(clippy::indexing_slicing)] // i < ACTION: the loop bound is the array's length.
            let s = std[i];
            if !(s.is_finite() && s > 0.0) {
                return Err(ConfigError::PolicyStd);
            }
            i += 1;
        }
        Ok(Self(std))
    }
    /// The values.
    pub fn get(&self) -> [f32; ACTION] {
        self.0
    }
}

impl<const O: usize, const P1: usize, const P2: usize> GaussianPolicy<O, P1, P2> {
    /// Zero network, identity statistics.
    pub const ZERO: Self =
        Self { mean: Mlp::ZERO, obs_norm: Normalizer::IDENTITY, obs: ObservationKind::Reacher10 };

    /// Multiply-accumulates of one mean evaluation.
    pub const MACS: usize = Mlp::<O, P1, P2, ACTION>::MACS;

    /// Checks that the observation layout has `O` values.
    pub fn check(&self) -> Result<(), ConfigError> {
        if self.obs.dim() != O {
            return Err(ConfigError::ObservationSize);
        }
        if !self.mean.is_finite() {
            return Err(ConfigError::Weights);
        }
        Ok(())
    }

    /// Normalized observation of one state.
    pub fn observation(&self, g: &ArmGeometry, s: &ArmState, task: &Task<'_>) -> [f32; O] {
        self.observation_from(g, s, trig(s.q), task)
    }

    /// [`observation`](Self::observation) from the state's [`Trig`] `sc = trig(s.q)`.
    pub fn observation_from(&self, g: &ArmGeometry, s: &ArmState, sc: Trig, task: &Task<'_>) -> [f32; O] {
        self.obs.observe_normalized(g, s, sc, task, &self.obs_norm)
    }

    /// μ_φ(o(s)).
    pub fn mean_action(&self, g: &ArmGeometry, s: &ArmState, task: &Task<'_>) -> Action {
        self.mean.forward(&self.observation(g, s, task))
    }

    /// μ_φ for a block of [`LANES`] states; bit-identical to [`mean_action`](Self::mean_action).
    pub fn mean_block(
        &self,
        g: &ArmGeometry,
        s: &[ArmState; LANES],
        task: &Task<'_>,
        out: &mut [Action; LANES],
    ) {
        let sc: [Trig; LANES] = crate::arm::trig_block(s);
        self.mean_block_trig(g, s, &sc, task, out)
    }

    /// [`mean_block`](Self::mean_block) given `sc[l] = trig(s[l].q)`.
    pub fn mean_block_trig(
        &self,
        g: &ArmGeometry,
        s: &[ArmState; LANES],
        sc: &[Trig; LANES],
        task: &Task<'_>,
        out: &mut [Action; LANES],
    ) {
        let mut x: Block<O> = [[0.0; LANES]; O];
        self.obs.observe_block(g, s, sc, task, &self.obs_norm, &mut x);
        let mut y: Block<ACTION> = [[0.0; LANES]; ACTION];
        self.mean.forward_block(&x, &mut y);
        from_block(&y, out);
    }
}

/// A policy mean the planners draw their candidates around: f32 μ_φ ([`GaussianPolicy`]) or
/// μ_φ in int16 ([`crate::qpolicy::QuantizedPolicy`]). `mean_block` must equal `mean_action`
/// lane by lane, bit for bit (the lazy and full rounds then agree).
pub trait MeanPolicy {
    /// μ(o(s)).
    fn mean_action(&self, g: &ArmGeometry, s: &ArmState, task: &Task<'_>) -> Action;
    /// μ for a block of [`LANES`] states.
    fn mean_block(&self, g: &ArmGeometry, s: &[ArmState; LANES], task: &Task<'_>, out: &mut [Action; LANES]);
    /// [`mean_block`](Self::mean_block) given `sc[l] = trig(s[l].q)` (the planners'
    /// rollouts compute it once per state); the same bits. Override it only where the
    /// policy reads `s.q` solely through `sc` (as [`crate::dynamics::Model::predict_block_trig`]).
    fn mean_block_trig(
        &self,
        g: &ArmGeometry,
        s: &[ArmState; LANES],
        sc: &[Trig; LANES],
        task: &Task<'_>,
        out: &mut [Action; LANES],
    ) {
        let _ = sc;
        self.mean_block(g, s, task, out)
    }
}

impl<const O: usize, const P1: usize, const P2: usize> MeanPolicy for GaussianPolicy<O, P1, P2> {
    #[inline]
    fn mean_action(&self, g: &ArmGeometry, s: &ArmState, task: &Task<'_>) -> Action {
        GaussianPolicy::mean_action(self, g, s, task)
    }
    #[inline]
    fn mean_block(&self, g: &ArmGeometry, s: &[ArmState; LANES], task: &Task<'_>, out: &mut [Action; LANES]) {
        GaussianPolicy::mean_block(self, g, s, task, out)
    }
    #[inline]
    fn mean_block_trig(
        &self,
        g: &ArmGeometry,
        s: &[ArmState; LANES],
        sc: &[Trig; LANES],
        task: &Task<'_>,
        out: &mut [Action; LANES],
    ) {
        GaussianPolicy::mean_block_trig(self, g, s, sc, task, out)
    }
}

/// One draw `a = clip(μ + σ ⊙ ξ)`, ξ ~ N(0, I); also returns the unclipped sample
/// `μ + σ ⊙ ξ`, whose density the trainer's likelihood ratio needs.
#[inline]
pub fn sample_gaussian<R: Rng + ?Sized>(
    rng: &mut R,
    mean: Action,
    std: &PolicyStd,
    bounds: &ActionBounds,
) -> (Action, Action) {
    gaussian_from(normal_pair(rng), mean, std, bounds)
}

/// [`sample_gaussian`] from its standard normal pair `xi` (drawn for a block of candidates
/// at once by [`crate::rng::normal_pairs`]).
#[inline]
pub fn gaussian_from(xi: [f32; 2], mean: Action, std: &PolicyStd, bounds: &ActionBounds) -> (Action, Action) {
    let s = std.get();
    let raw = [mean[0] + s[0] * xi[0], mean[1] + s[1] * xi[1]];
    (bounds.clip(raw), raw)
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::dynamics::LearnedDynamics;
    use crate::mlp::Activation;
    use crate::rng::{ControlRng, SeedableRng};
    use crate::zeroable::boxed;

    fn u(rng: &mut ControlRng, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * ((rng.next_u32() >> 8) as f32 / 16_777_216.0)
    }

    fn block_of_states(rng: &mut ControlRng) -> [ArmState; LANES] {
        let mut s: [ArmState; LANES] = core::array::from_fn(|l| {
            // Angles of every size: the trig is of the unreduced angle.
            let r = if l % 3 == 0 { 1e4 } else { 3.0 };
            ArmState { q: [u(rng, -r, r), u(rng, -2.6, 2.6)], qd: [u(rng, -5.0, 5.0), u(rng, -5.0, 5.0)] }
        });
        s[1] = ArmState { q: [f32::NAN, 0.0], qd: [0.0; 2] };
        s
    }

    /// The block observation, features, policy mean and prediction are the single-state
    /// ones, bit for bit, for both layouts, with and without an obstacle, NaN lanes included.
    #[test]
    fn block_paths_equal_single_paths() {
        let g = ArmGeometry::new(0.1, 0.11, 0.01).unwrap();
        let mut rng = ControlRng::seed_from_u64(3);
        let fill =
            |w: &mut [f32], s: f32, rng: &mut ControlRng| w.iter_mut().for_each(|w| *w = u(rng, -s, s));
        let mut p13 = boxed::<GaussianPolicy<13, 16, 16>>();
        let mut p10 = boxed::<GaussianPolicy<10, 16, 16>>();
        let mut f = boxed::<LearnedDynamics<16, 16>>();
        p13.obs = ObservationKind::Reacher13;
        p13.obs_norm = Normalizer::new(core::array::from_fn(|i| 0.01 * i as f32), [0.7; 13], 1e-8).unwrap();
        p10.obs_norm =
            Normalizer::new([0.1; 10], core::array::from_fn(|i| 0.5 + 0.1 * i as f32), 1e-8).unwrap();
        f.input = Normalizer::new([0.05; 8], [1.3; 8], 1e-8).unwrap();
        p13.mean.l1.weight.iter_mut().for_each(|r| fill(r, 0.5, &mut rng));
        p13.mean.l2.weight.iter_mut().for_each(|r| fill(r, 0.5, &mut rng));
        p13.mean.l3.weight.iter_mut().for_each(|r| fill(r, 0.5, &mut rng));
        p10.mean.l1.weight.iter_mut().for_each(|r| fill(r, 0.5, &mut rng));
        p10.mean.l2.weight.iter_mut().for_each(|r| fill(r, 0.5, &mut rng));
        p10.mean.l3.weight.iter_mut().for_each(|r| fill(r, 0.5, &mut rng));
        f.net.l1.weight.iter_mut().for_each(|r| fill(r, 0.5, &mut rng));
        f.net.l2.weight.iter_mut().for_each(|r| fill(r, 0.5, &mut rng));
        f.net.l3.weight.iter_mut().for_each(|r| fill(r, 0.1, &mut rng));
        (p13.mean.hidden, p13.mean.output, p10.mean.hidden) =
            (Activation::Tanh, Activation::Tanh, Activation::Relu);
        let obstacles = [Obstacle::new([0.1, -0.05], 0.03).unwrap()];
        for case in 0..40 {
            let s = block_of_states(&mut rng);
            let a: [Action; LANES] =
                core::array::from_fn(|_| [u(&mut rng, -1.0, 1.0), u(&mut rng, -1.0, 1.0)]);
            let task = Task {
                goal: [u(&mut rng, -0.2, 0.2), 0.1],
                obstacles: if case % 2 == 0 { &obstacles } else { &[] },
            };
            let sc = crate::arm::trig_block(&s);
            let mut ob: Block<13> = [[0.0; LANES]; 13];
            p13.obs.observe_block(&g, &s, &sc, &task, &p13.obs_norm, &mut ob);
            let (mut m13, mut m10, mut next) =
                ([[0.0; 2]; LANES], [[0.0; 2]; LANES], [ArmState::default(); LANES]);
            p13.mean_block(&g, &s, &task, &mut m13);
            p10.mean_block(&g, &s, &task, &mut m10);
            f.predict_block(&s, &a, &mut next);
            for l in 0..LANES {
                let o = p13.observation(&g, &s[l], &task);
                for i in 0..13 {
                    assert_eq!(ob[i][l].to_bits(), o[i].to_bits(), "case {case} lane {l} value {i}");
                }
                let bits = |a: Action| a.map(f32::to_bits);
                assert_eq!(bits(m13[l]), bits(p13.mean_action(&g, &s[l], &task)), "case {case} lane {l}");
                assert_eq!(bits(m10[l]), bits(p10.mean_action(&g, &s[l], &task)), "case {case} lane {l}");
                let one = f.predict(&s[l], &a[l]);
                assert_eq!(
                    next[l].to_array().map(f32::to_bits),
                    one.to_array().map(f32::to_bits),
                    "case {case} lane {l}"
                );
            }
        }
    }
}
