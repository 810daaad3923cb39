//! A cart on a rail kept within its travel whatever the plan proposes: a robust control
//! invariant set of the cart's position and velocity, the one-period reachable box of any
//! action under plant bounds, and a shield that applies the proposal only when its box stays
//! in the set, else a full-force brake that provably does.
//!
//! # The plant bounds
//! The cart's acceleration is `ẍ = (f u − w) / D`: `u` the action, `f` the force per unit
//! action within `[f_lo, f_hi]` (the actuator's gain and its band), `D` the effective mass
//! within `[D_lo, D_hi]` (for a cart-pole `M + m − m² l² cos²θ / J`), `w` everything else
//! within `±W` (the pole's reaction `m l θ̇² sin θ` and its gravity torque through the
//! coupling, the joints' damping: bounded while `|θ̇| <= ω_max`). So under an action `u` held
//! over a period, `ẍ(t) ∈ [a_lo(u), a_hi(u)]` at every instant, and the state after the
//! period lies in the box `v' ∈ v + [a_lo, a_hi] T`, `x' ∈ x + v T + [a_lo, a_hi] T²/2`, with
//! `x(t) <= x + v t + a_hi t²/2` in between (and the same below with `a_lo`).
//!
//! # The invariant set
//! With `a_b = (f_lo ū − W) / D_hi > 0` the deceleration that a full-force brake `ū` is sure
//! of, `a_B = (f_hi ū_max + W) / D_lo` the largest acceleration any action can give, and
//! `a_S = a_b / (1 + 10⁻³)` slightly below `a_b`, the set is
//! `S = { E⁺ = x + max(v, 0)² / (2 a_S) <= c  and  E⁻ = −x + max(−v, 0)² / (2 a_S) <= c }`,
//! `c = L − δ` the half length less the boundary layer: wherever the cart is, braking at
//! `a_S` stops it within the rail's part that is kept.
//!
//! **Theorem.** If `c >= c_min = 2 (a_B T² + (a_B T)² / a_S)`, then for every state in `S`
//! one of the two full-force actions `{lo, hi}` keeps the whole period's motion within
//! `|x(t)| <= c` and its box within `S`.
//!
//! *Proof* (for `x >= 0`; `x < 0` is its mirror, the bounds being symmetric).
//! * `v >= 0`, brake `lo` (`ẍ ∈ [−a_B, −a_b]`): the box's `E⁺` is at its corner
//!   `(x + vT − a_b T²/2, v − a_b T)`. For `v >= a_b T` it differs from `E⁺` by
//!   `(1 − a_b/a_S)(vT − a_b T²/2) < 0`; for `v < a_b T` the velocity ends at most 0 and
//!   `x + vT − a_b T²/2 <= x + v²/(2 a_b) <= E⁺`. In between `x(t) <= x + v t − a_b t²/2
//!   <= x + v²/(2 a_b) <= c`. The other side: `−x' <= a_B T²/2` and `max(−v', 0) <= a_B T`,
//!   so `E⁻ <= a_B T²/2 + (a_B T)²/(2 a_S) <= c`.
//! * `v < 0`, `|v| >= a_B T`, brake `hi`: the mirror of the first case for `E⁻`; `v'` stays
//!   `<= 0` and `x(t) <= x` over the period, so `E⁺ <= x <= c`.
//! * `v < 0`, `|v| < a_B T`, `x <= c − k`, `k = a_B T²/2 + (a_B T)²/(2 a_S)`, brake `hi`:
//!   `E⁻` as before; `x' <= x + a_B T²/2` and `max(v', 0) <= a_B T`, so `E⁺ <= x + k <= c`.
//! * `v < 0`, `|v| < a_B T`, `x > c − k`, push `lo`: `v'` stays `< 0` and `x(t) < x`, so
//!   `E⁺ <= c`; `E⁻ <= −x + |v| T + a_B T²/2 + (2 a_B T)²/(2 a_S) < −c + c_min <= c`, and
//!   `x(t) >= x − |v| T − a_B T²/2 > −c`. ∎
//!
//! The shield evaluates exactly these boxes (in f64; the strict inequalities above leave room
//! for its rounding), so from a state in `S` it always finds a certified action: by induction
//! the cart never leaves `|x| <= c` while the plant stays within its bounds (the masses, the
//! actuator's band, and whatever the disturbance bound assumes, for a cart-pole `|θ̇| <=
//! ω_max` over the whole period; the caller monitors that and says so in `within_bounds`).

use super::Constraint;
use crate::error::ConfigError;

/// What the shield assumes of the cart (see the module's documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct RailPlant {
    /// Force per unit action, lowest and highest, N.
    pub force: [f32; 2],
    /// The bound `W` of every other force on the cart, N.
    pub disturbance: f32,
    /// The effective mass, lowest and highest, kg.
    pub mass: [f32; 2],
}

/// Settings of a [`Rail`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct RailConfig {
    /// Half the rail's travel `L` (the cart's position is kept within `±(L − δ)`), m.
    pub half_length: f32,
    /// The boundary layer δ kept from each end, m.
    pub layer: f32,
    /// The control period `T`, s.
    pub period: f32,
    /// The action's range: the brakes are its ends.
    pub action: [f32; 2],
    /// The plant bounds.
    pub plant: RailPlant,
}

/// Which action the shield applied.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum RailStatus {
    /// The proposal: its period stays in the invariant set.
    Proposed,
    /// A brake, certified, in place of a proposal that was not.
    Brake,
    /// The state is outside the invariant set or the plant outside its bounds: the brake
    /// with the largest margin, which nothing certifies.
    Uncertified,
}

/// The shield's output.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct RailDecision {
    /// The action to apply.
    pub action: f32,
    /// Which one it is.
    pub status: RailStatus,
    /// Its reach margin ([`Rail::reach_margin`]), m.
    pub margin: f32,
}

/// The rail's invariant set and shield, checked once; see the module's documentation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rail {
    config: RailConfig,
    keep: f64,
    brake: f64,
    set_decel: f64,
    max_accel: f64,
}

/// How much weaker than the sure deceleration the set assumes: the room the proof leaves for
/// rounding.
const SET_SLACK: f64 = 1e-3;

impl Rail {
    /// Checked: finite positive period, half length and masses (`lo <= hi`), finite forces
    /// `0 < lo <= hi`, a finite disturbance `>= 0`, an action range `lo < 0 < hi` (else
    /// [`ConfigError::PlantBounds`] or [`ConfigError::ActionBounds`]); a layer finite and
    /// `>= 0` ([`ConfigError::BoundaryLayer`]); brakes that are sure to decelerate the cart
    /// (`a_b > 0`: the force beats the disturbance, else `PlantBounds`), and a kept half
    /// length `L − δ >= c_min` ([`ConfigError::Rail`]).
    pub fn new(config: RailConfig) -> Result<Self, ConfigError> {
        let RailConfig { half_length, layer, period, action, plant } = config;
        let pos = |x: f32| x.is_finite() && x > 0.0;
        let [f_lo, f_hi] = plant.force;
        let [m_lo, m_hi] = plant.mass;
        if !(pos(period) && pos(f_lo) && f_lo <= f_hi && f_hi.is_finite() && pos(m_lo) && m_lo <= m_hi)
            || !(m_hi.is_finite() && plant.disturbance.is_finite() && plant.disturbance >= 0.0)
        {
            return Err(ConfigError::PlantBounds);
        }
        let [u_lo, u_hi] = action;
        if !(u_lo.is_finite() && u_hi.is_finite() && u_lo < 0.0 && u_hi > 0.0) {
            return Err(ConfigError::ActionBounds);
        }
        if !(layer.is_finite() && layer >= 0.0) {
            return Err(ConfigError::BoundaryLayer);
        }
        let (t, w) = (f64::from(period), f64::from(plant.disturbance));
        let brake = (f64::from(f_lo) * f64::from(u_hi.min(-u_lo)) - w) / f64::from(m_hi);
        if !(brake > 0.0 && brake.is_finite()) {
            return Err(ConfigError::PlantBounds);
        }
        let max_accel = (f64::from(f_hi) * f64::from(u_hi.max(-u_lo)) + w) / f64::from(m_lo);
        let set_decel = brake / (1.0 + SET_SLACK);
        let keep = f64::from(half_length) - f64::from(layer);
        let c_min = min_keep(max_accel, set_decel, t);
        if !(half_length.is_finite() && keep.is_finite() && keep >= c_min && max_accel.is_finite()) {
            return Err(ConfigError::Rail);
        }
        Ok(Self { config, keep, brake, set_decel, max_accel })
    }

    /// The settings.
    pub fn config(&self) -> &RailConfig {
        &self.config
    }

    /// The sure deceleration of a brake `a_b`, m/s².
    pub fn brake_decel(&self) -> f64 {
        self.brake
    }

    /// The largest acceleration of any action `a_B`, m/s².
    pub fn max_accel(&self) -> f64 {
        self.max_accel
    }

    /// The smallest kept half length `c_min` these bounds allow, m.
    pub fn min_keep(&self) -> f64 {
        min_keep(self.max_accel, self.set_decel, f64::from(self.config.period))
    }

    /// The largest speed inside the set, `sqrt(4 a_S c)` (a cart at one end braking to the
    /// other), m/s: what a disturbance bound may assume of `|ẋ|`.
    pub fn max_speed(&self) -> f64 {
        libm::sqrt(4.0 * self.set_decel * self.keep)
    }

    /// The set's margin at `(x, v)`, `c − max(E⁺, E⁻)`, m: `>= 0` inside (NaN for a NaN state).
    pub fn margin(&self, x: f32, v: f32) -> f32 {
        self.margin64(f64::from(x), f64::from(v)) as f32
    }

    fn margin64(&self, x: f64, v: f64) -> f64 {
        let stop = v * v / (2.0 * self.set_decel);
        let (up, down) = if v > 0.0 { (x + stop, -x) } else { (x, -x + stop) };
        // NaN propagates (a NaN state has no margin).
        let e = if up > down || up.is_nan() { up } else { down };
        self.keep - e
    }

    /// The acceleration bounds `[a_lo(u), a_hi(u)]` of an action, m/s².
    pub fn accel(&self, u: f32) -> [f64; 2] {
        let RailPlant { force: [f_lo, f_hi], disturbance, mass: [m_lo, m_hi] } = self.config.plant;
        let u = f64::from(u);
        let (f_lo, f_hi, w) = (f64::from(f_lo), f64::from(f_hi), f64::from(disturbance));
        let (n_lo, n_hi) = if u >= 0.0 { (f_lo * u - w, f_hi * u + w) } else { (f_hi * u - w, f_lo * u + w) };
        let (m_lo, m_hi) = (f64::from(m_lo), f64::from(m_hi));
        let lo = if n_lo >= 0.0 { n_lo / m_hi } else { n_lo / m_lo };
        let hi = if n_hi >= 0.0 { n_hi / m_lo } else { n_hi / m_hi };
        [lo, hi]
    }

    /// The worst margin over one period of `u` from `(x, v)`: of the set at the box of states
    /// the period can end in, and of the rail's kept part over the period's motion, m. `>= 0`
    /// certifies `u` (while the plant is within its bounds). NaN for a NaN input.
    pub fn reach_margin(&self, x: f32, v: f32, u: f32) -> f32 {
        self.reach64(f64::from(x), f64::from(v), u) as f32
    }

    fn reach64(&self, x: f64, v: f64, u: f32) -> f64 {
        let t = f64::from(self.config.period);
        let [a_lo, a_hi] = self.accel(u);
        let (x_lo, x_hi) = (x + v * t + a_lo * t * t / 2.0, x + v * t + a_hi * t * t / 2.0);
        let (v_lo, v_hi) = (v + a_lo * t, v + a_hi * t);
        // E⁺ grows with x and with v, E⁻ shrinks: each is worst at one corner of the box.
        let up = x_hi + if v_hi > 0.0 { v_hi * v_hi / (2.0 * self.set_decel) } else { 0.0 };
        let down = -x_lo + if v_lo < 0.0 { v_lo * v_lo / (2.0 * self.set_decel) } else { 0.0 };
        let x_max = extreme(x, v, a_hi, t, 1.0);
        let x_min = extreme(x, v, a_lo, t, -1.0);
        let m = [self.keep - up, self.keep - down, self.keep - x_max, self.keep + x_min];
        m.iter().fold(f64::INFINITY, |acc, &e| if e < acc || e.is_nan() { e } else { acc })
    }

    /// The shield: `proposed` when its period is certified and `within_bounds` (the caller's
    /// check of what the disturbance bound assumes) holds, else the certified brake with the
    /// larger margin; [`RailStatus::Uncertified`] when neither brake certifies (the state
    /// outside the set) or the plant is out of its bounds. A NaN proposal is never applied.
    pub fn shield(&self, x: f32, v: f32, proposed: f32, within_bounds: bool) -> RailDecision {
        let (x64, v64) = (f64::from(x), f64::from(v));
        let [lo, hi] = self.config.action;
        let in_range = proposed >= lo && proposed <= hi;
        if within_bounds && in_range {
            let m = self.reach64(x64, v64, proposed);
            if m >= 0.0 {
                return RailDecision { action: proposed, status: RailStatus::Proposed, margin: m as f32 };
            }
        }
        let (m_lo, m_hi) = (self.reach64(x64, v64, lo), self.reach64(x64, v64, hi));
        // NaN margins (a NaN state) pick `lo`, uncertified.
        let (action, m) = if m_hi > m_lo { (hi, m_hi) } else { (lo, m_lo) };
        let status = if within_bounds && m >= 0.0 { RailStatus::Brake } else { RailStatus::Uncertified };
        RailDecision { action, status, margin: m as f32 }
    }
}

/// The theorem's `c_min = 2 (a_B T² + (a_B T)² / a_S)`.
fn min_keep(max_accel: f64, set_decel: f64, t: f64) -> f64 {
    2.0 * (max_accel * t * t + (max_accel * t) * (max_accel * t) / set_decel)
}

/// The largest (`sign` 1) or smallest (`sign` −1) of `x + v t + a t²/2` over `t ∈ [0, T]`.
fn extreme(x: f64, v: f64, a: f64, t: f64, sign: f64) -> f64 {
    let end = x + v * t + a * t * t / 2.0;
    let mut best = if sign * end > sign * x { end } else { x };
    // An interior extremum where the velocity `v + a t` changes sign the right way.
    if sign * a < 0.0 {
        let ts = -v / a;
        if ts > 0.0 && ts < t {
            let mid = x + v * ts + a * ts * ts / 2.0;
            if sign * mid > sign * best {
                best = mid;
            }
        }
    }
    best
}

/// The rail's set as a [`Constraint`] on a system's predicted states: the planner keeps the
/// plans whose states stay in it (the shield then certifies the first action).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RailConstraint {
    /// The rail.
    pub rail: Rail,
    /// The state component that is the cart's position.
    pub position: usize,
    /// The state component that is its velocity.
    pub velocity: usize,
}

impl<const S: usize> Constraint<S> for RailConstraint {
    fn margin(&self, s: &[f32; S]) -> f32 {
        match (s.get(self.position), s.get(self.velocity)) {
            (Some(&x), Some(&v)) => self.rail.margin(x, v),
            _ => f32::NAN,
        }
    }
}
