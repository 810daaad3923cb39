//! Each system's model layout, as data: the state the model predicts, the features it reads.

use crate::engine::systems::{
    CartPoleRail, RailSettings, System, cartpole_swingup, half_cheetah, inverted_pendulum,
};
use hcmpc_core::system::{Feature, FeatureMap};

/// A system with its model's layout: `S = nq + nv` states (`[qpos, qvel]` in f32), `A = nu`
/// actions, `F` input features.
#[derive(Clone, Debug)]
pub struct Spec<const S: usize, const A: usize, const F: usize> {
    /// The system.
    pub system: System,
    /// The model's input features.
    pub features: FeatureMap<F>,
    /// The rail every action applied to the system passes through, for a cart kept on one
    /// (`docs/rail.md`): the shield on the env's actions, its set as the planner's constraint.
    pub rail: Option<CartPoleRail>,
}

impl<const S: usize, const A: usize, const F: usize> Spec<S, A, F> {
    /// Checked: the system's sizes are `S` and `A`, and the features fit them.
    pub fn new(system: System, features: [Feature; F]) -> anyhow::Result<Self> {
        if system.nq + system.nv != S || system.nu != A {
            anyhow::bail!(
                "{}: nq + nv = {}, nu = {}, but the layout is for {S} states and {A} actions",
                system.name,
                system.nq + system.nv,
                system.nu
            );
        }
        let features = FeatureMap::new(features, S, A)
            .map_err(|e| anyhow::anyhow!("{}: feature layout refused: {e:?}", system.name))?;
        Ok(Self { system, features, rail: None })
    }

    /// The model's state of `(qpos, qvel)`: both, rounded once to f32.
    pub fn state(&self, qpos: &[f64], qvel: &[f64]) -> [f32; S] {
        let mut s = [0.0f32; S];
        for (x, v) in s.iter_mut().zip(qpos.iter().chain(qvel)) {
            *x = *v as f32;
        }
        s
    }

    /// The action range as the planner takes it.
    pub fn bounds(&self) -> ([f32; A], [f32; A]) {
        let get = |v: &[f64], i: usize| v.get(i).copied().unwrap_or(0.0) as f32;
        (
            core::array::from_fn(|i| get(&self.system.action_low, i)),
            core::array::from_fn(|i| get(&self.system.action_high, i)),
        )
    }
}

/// A cart and a pole, state `(x, θ, ẋ, θ̇)`: the pole's angle as its cosine and sine, so that
/// the swing-up's model does not see the angle's winding (for the inverted pendulum, which
/// ends at |θ| > 0.2, the two are nearly `1` and `θ`: no harm).
const CART_POLE: [Feature; 6] = [
    Feature::State(0),
    Feature::Cos(1),
    Feature::Sin(1),
    Feature::State(2),
    Feature::State(3),
    Feature::Action(0),
];

/// gymnasium's InvertedPendulum-v5, the thesis' "cart-pole" (fig. A.1).
pub fn pendulum() -> anyhow::Result<Spec<4, 1, 6>> {
    Spec::new(inverted_pendulum(), CART_POLE)
}

/// dm_control's cart-pole swing-up.
pub fn swingup() -> anyhow::Result<Spec<4, 1, 6>> {
    Spec::new(cartpole_swingup(), CART_POLE)
}

/// The constrained swing-up's rail half length, m. Every unconstrained swing-up episode of
/// Alg. 1 runs the cart past 1.87 m (docs/results/2026-12-25-alg1-systems.md), so a 1 m rail
/// binds in all of them.
pub const SWINGUP_RAIL: f64 = 1.0;

/// The swing-up with the cart kept within `±(SWINGUP_RAIL − δ)` by the rail shield, its bounds
/// derived from the model ([`CartPoleRail`], the defaults of [`RailSettings::new`]).
pub fn swingup_rail() -> anyhow::Result<Spec<4, 1, 6>> {
    let mut spec = swingup()?;
    let rail = CartPoleRail::new(&spec.system, RailSettings::new(SWINGUP_RAIL))
        .map_err(|e| anyhow::anyhow!("{}: {e}", spec.system.name))?;
    spec.rail = Some(rail);
    Ok(spec)
}

/// Input features of the half-cheetah: 24.
pub const CHEETAH_FEATURES: usize = 24;

/// gymnasium's HalfCheetah-v5 (fig. A.2). State `[qpos (rootx, rootz, rooty, 6 joints), qvel
/// (9)]`, 18. The features leave rootx out (the dynamics do not depend on where the cheetah
/// is; it is still predicted, for the reward's forward speed). The torso's pitch rooty is an
/// unlimited hinge that random actions can flip past ±π, so it enters as cosine and sine; the
/// six joints are limited to about ±1.2 rad and enter as they are. Then the 9 rates and the 6
/// actions.
pub fn cheetah() -> anyhow::Result<Spec<18, 6, CHEETAH_FEATURES>> {
    let mut f = [Feature::State(0); CHEETAH_FEATURES];
    f[0] = Feature::State(1);
    f[1] = Feature::Cos(2);
    f[2] = Feature::Sin(2);
    for j in 0..6u16 {
        f[3 + j as usize] = Feature::State(3 + j);
    }
    for v in 0..9u16 {
        f[9 + v as usize] = Feature::State(9 + v);
    }
    for a in 0..6u16 {
        f[18 + a as usize] = Feature::Action(a);
    }
    Spec::new(half_cheetah(), f)
}
