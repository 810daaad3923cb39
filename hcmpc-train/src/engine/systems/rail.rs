//! The constrained cart-pole: the cart kept within `±(L − δ)` of the rail's middle by the
//! core's rail shield ([`hcmpc_core::system::Rail`]), with the plant bounds derived from the
//! compiled model.
//!
//! The cart's acceleration is `ẍ = (g u − w) / D` (the cart-pole's equations of motion solved
//! for `ẍ`): `g` the motor's gear, `D = M + m + a_x − m² l² cos²θ / J` within
//! `[M + m + a_x − m² l² / J, M + m + a_x]`, and
//! `w = b_x ẋ − m l θ̇² sin θ + (m l cos θ / J)(m g₀ l sin θ − b_θ θ̇)`, bounded by
//! `W = m l ω² + m² l² g₀ / (2 J) + b_x v + m l b_θ ω / J` while `|θ̇| <= ω` and `|ẋ| <= v`
//! (`M`, `m` the cart's and the pole's masses, `l` the pole's centre of mass from the hinge,
//! `J` its inertia about the hinge with the hinge's armature, `a_x` the slide's armature,
//! `b_x`, `b_θ` the joints' damping, `g₀` gravity). The band `±β` on the force per unit action
//! stands for an actuator that is not exactly its gear.
//!
//! The hypothesis `|θ̇| <= ω` must hold over each whole period: the pole's angular
//! acceleration is at most `α = (m g₀ l + m l a_B + b_θ ω) / J`, so a period that starts with
//! `|θ̇| <= ω − α T` keeps it ([`CartPoleRail::within_bounds`]). `|ẋ| <= v` holds inside the
//! invariant set and its periods whenever `v >= Rail::max_speed + a_B T`, which
//! [`CartPoleRail::new`] checks. The pole's `m l` and `J` are taken as those of a hinge at the
//! pole body's origin, its axis across the pole (the cart-pole's shape; exact for this model:
//! `J` is MuJoCo's mass matrix entry of the hinge).

use super::{System, SystemError};
use hcmpc_core::system::{Constraint, Rail, RailConfig, RailConstraint, RailDecision, RailPlant};

/// The rail's settings and what the bounds assume.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RailSettings {
    /// `L`: half the rail's travel, m.
    pub half_length: f64,
    /// `δ`: the boundary layer kept from each end, m.
    pub layer: f64,
    /// `ω`: the largest pole rate the disturbance bound covers, rad/s.
    pub omega_max: f64,
    /// `β`: the relative band on the force per unit action.
    pub force_band: f64,
    /// `v`: the largest cart speed the damping's share of the bound covers, m/s.
    pub speed_max: f64,
}

impl RailSettings {
    /// A 2 cm layer, `|θ̇| <= 10 rad/s` (a swing-up passes the bottom at about 7.7 rad/s), a
    /// ±5 % force band and 10 m/s, on a rail of half length `half_length`.
    pub const fn new(half_length: f64) -> Self {
        Self { half_length, layer: 0.02, omega_max: 10.0, force_band: 0.05, speed_max: 10.0 }
    }
}

/// The cart-pole's rail shield.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CartPoleRail {
    rail: Rail,
    settings: RailSettings,
    omega_admit: f64,
}

impl CartPoleRail {
    /// The bounds of a cart-pole `system` (a cart on a slide joint, dof 0, body 1, driven by
    /// actuator 0; a pole on a hinge, dof 1, body 2), checked by the core ([`Rail::new`]);
    /// refused with [`SystemError::Rail`] when the settings or the bounds do not give a rail
    /// the theorem covers, or with `Model` when the system is not a cart-pole of that shape.
    pub fn new(system: &System, settings: RailSettings) -> Result<Self, SystemError> {
        let model = system.model()?;
        let shape = |what: &'static str, expected: usize, got: usize| SystemError::Model {
            system: system.name,
            what,
            expected,
            got,
        };
        if model.nbody() != 3 || system.nv != 2 || system.nu != 1 {
            return Err(shape("nbody (world, cart, pole)", 3, model.nbody()));
        }
        let (Some(cart), Some(pole), Some(gear)) =
            (model.body_inertial(1), model.body_inertial(2), model.actuator_gear(0))
        else {
            return Err(shape("nbody (world, cart, pole)", 3, model.nbody()));
        };
        let (damp, arm) = (model.dof_damping(), model.dof_armature());
        let (b_x, b_th, a_x, a_th) = (damp[0], damp[1], arm[0], arm[1]);
        let m = pole.mass;
        let l = pole.com.iter().map(|c| c * c).sum::<f64>().sqrt();
        // A slender pole: the two moments across its axis are equal and the largest.
        let across = pole.inertia.iter().copied().fold(0.0, f64::max);
        let j = across + m * l * l + a_th;
        let total = cart.mass + m + a_x;
        let g0 = model.gravity()[2].abs();
        let RailSettings { half_length, layer, omega_max: w_max, force_band, speed_max } = settings;
        let disturbance = m * l * w_max * w_max
            + m * m * l * l * g0 / (2.0 * j)
            + b_x * speed_max
            + m * l * b_th * w_max / j;
        let plant = RailPlant {
            force: [gear * (1.0 - force_band), gear * (1.0 + force_band)],
            disturbance,
            mass: [total - m * m * l * l / j, total],
        };
        let period = model.timestep() * system.frame_skip as f64;
        let action = [system.action_low[0] as f32, system.action_high[0] as f32];
        let valid =
            force_band.is_finite() && (0.0..1.0).contains(&force_band) && w_max.is_finite() && w_max > 0.0;
        if !valid {
            return Err(SystemError::Rail(hcmpc_core::error::ConfigError::PlantBounds));
        }
        let config = RailConfig { half_length, layer, period, action, plant };
        let rail = Rail::new(config).map_err(SystemError::Rail)?;
        // Within a period the speed may exceed the set's by one period's acceleration.
        let fastest = rail.max_speed() + rail.max_accel() * period;
        if fastest.is_nan() || fastest > speed_max {
            return Err(SystemError::Rail(hcmpc_core::error::ConfigError::PlantBounds));
        }
        let alpha = (m * g0 * l + m * l * rail.max_accel() + b_th * w_max) / j;
        let omega_admit = w_max - alpha * period;
        if omega_admit.is_nan() || omega_admit <= 0.0 {
            return Err(SystemError::Rail(hcmpc_core::error::ConfigError::PlantBounds));
        }
        Ok(Self { rail, settings, omega_admit })
    }

    /// The core's rail.
    pub fn rail(&self) -> &Rail {
        &self.rail
    }

    /// The settings.
    pub fn settings(&self) -> &RailSettings {
        &self.settings
    }

    /// The largest pole rate at the start of a period that keeps `|θ̇| <= ω` through it, rad/s.
    pub fn omega_admit(&self) -> f64 {
        self.omega_admit
    }

    /// Whether the bounds cover the period that starts at `qvel`.
    pub fn within_bounds(&self, qvel: &[f64]) -> bool {
        qvel.get(1).is_some_and(|w| w.abs() <= self.omega_admit)
    }

    /// The shield at the state `(qpos, qvel)` for the proposed action.
    /// The state as the engine has it (f64, not rounded on the way in); the proposal is an
    /// f32 action.
    pub fn shield(&self, qpos: &[f64], qvel: &[f64], proposed: f32) -> RailDecision {
        let x = qpos.first().copied().unwrap_or(f64::NAN);
        let v = qvel.first().copied().unwrap_or(f64::NAN);
        self.rail.shield(x, v, proposed, self.within_bounds(qvel))
    }

    /// The planner's constraint on a predicted state (the cart's position, velocity and the
    /// pole's rate at the given components): in the rail's set, and the pole's rate within
    /// what the bounds admit, so that the plans the planner keeps are ones the shield can
    /// certify. On predictions only: the shield decides on the measured state.
    pub fn constraint(&self, position: usize, velocity: usize, rate: usize) -> PlanConstraint {
        PlanConstraint {
            rail: RailConstraint { rail: self.rail, position, velocity },
            rate,
            omega: self.omega_admit as f32,
        }
    }

    /// `|x| − (L − δ)`: above 0 when the cart is outside the kept part of the rail, m.
    pub fn excess(&self, x: f64) -> f64 {
        x.abs() - (self.settings.half_length - self.settings.layer)
    }
}

/// [`CartPoleRail::constraint`]: the rail's set and the pole's admitted rate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanConstraint {
    rail: RailConstraint,
    rate: usize,
    omega: f32,
}

impl<const S: usize> Constraint<S> for PlanConstraint {
    /// The rail's margin (m), or, when the pole turns faster than admitted, the excess rate
    /// negated (rad/s): only the sign is compared.
    fn margin(&self, s: &[f32; S]) -> f32 {
        let rail = <RailConstraint as Constraint<S>>::margin(&self.rail, s);
        match s.get(self.rate) {
            Some(w) if w.abs() <= self.omega => rail,
            Some(w) if w.is_finite() => rail.min(self.omega - w.abs()),
            _ => f32::NAN,
        }
    }
}
