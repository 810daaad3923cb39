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
//!   `E⁺ <= c`; `E⁻ <= −x + |v| T + a_B T²/2 + (2 a_B T)²/(2 a_S) < −c + k + 1.5 a_B T² +
//!   2 (a_B T)²/a_S <= −c + 2 c_min <= c`, and `x(t) >= x − |v| T − a_B T²/2 > −c`. ∎
//!
//! The shield evaluates exactly these boxes in f64, its inputs f64 too (an f32 sensor's value
//! converts exactly). The tightest strict inequality above leaves `10⁻³ a_b T²/2`, which
//! [`Rail::new`] requires to exceed f64's rounding at the rail's scale a thousandfold. So
//! from a state in `S` the shield always finds a certified action: by induction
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
    pub force: [f64; 2],
    /// The bound `W` of every other force on the cart, N.
    pub disturbance: f64,
    /// The effective mass, lowest and highest, kg.
    pub mass: [f64; 2],
}

/// Settings of a [`Rail`], in f64: the certificate's arithmetic is f64 throughout (a few dozen
/// operations per period), so that a period, a position or a bound is never rounded to f32
/// on its way in (a 10 ms period as f32 is 0.2 ns short, and its box is not the period's).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct RailConfig {
    /// Half the rail's travel `L` (the cart's position is kept within `±(L − δ)`), m.
    pub half_length: f64,
    /// The boundary layer δ kept from each end, m.
    pub layer: f64,
    /// The control period `T`, s.
    pub period: f64,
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
    pub margin: f64,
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

/// How many f64 roundings of the rail's scale the proof's room must hold.
const ROUNDING_MARGIN: f64 = 1024.0;

impl Rail {
    /// Checked: finite positive period, half length and masses (`lo <= hi`), finite forces
    /// `0 < lo <= hi`, a finite disturbance `>= 0`, an action range `lo < 0 < hi` (else
    /// [`ConfigError::PlantBounds`] or [`ConfigError::ActionBounds`]); a layer finite and
    /// `>= 0` ([`ConfigError::BoundaryLayer`]); brakes that are sure to decelerate the cart
    /// (`a_b > 0`: the force beats the disturbance, else `PlantBounds`), a kept half length
    /// `L − δ >= c_min`, and room in the proof a thousandfold f64's rounding at the rail's
    /// scale (`10⁻³ a_b T²/2 >= 1024 ε (c + a_B T² + (a_B T)²/a_S)`; a very short period on a
    /// very long rail fails it) ([`ConfigError::Rail`]).
    pub fn new(config: RailConfig) -> Result<Self, ConfigError> {
        let RailConfig { half_length, layer, period, action, plant } = config;
        let pos = |x: f64| x.is_finite() && x > 0.0;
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
        let (t, w) = (period, plant.disturbance);
        let brake = (f_lo * f64::from(u_hi.min(-u_lo)) - w) / m_hi;
        if !(brake > 0.0 && brake.is_finite()) {
            return Err(ConfigError::PlantBounds);
        }
        let max_accel = (f_hi * f64::from(u_hi.max(-u_lo)) + w) / m_lo;
        let set_decel = brake / (1.0 + SET_SLACK);
        let keep = half_length - layer;
        let c_min = min_keep(max_accel, set_decel, t);
        if !(half_length.is_finite() && keep.is_finite() && keep >= c_min && max_accel.is_finite()) {
            return Err(ConfigError::Rail);
        }
        // The proof's room, `SET_SLACK · a_b T²/2` at the tightest, must dwarf f64's rounding
        // of positions of the rail's size (a very short period on a long rail would not).
        let room = SET_SLACK * set_decel * t * t / 2.0;
        let scale = keep + max_accel * t * t + (max_accel * t) * (max_accel * t) / set_decel;
        if !(room >= ROUNDING_MARGIN * f64::EPSILON * scale) {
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
        min_keep(self.max_accel, self.set_decel, self.config.period)
    }

    /// The largest speed inside the set, `sqrt(4 a_S c)` (a cart at one end braking to the
    /// other), m/s: what a disturbance bound may assume of `|ẋ|`.
    pub fn max_speed(&self) -> f64 {
        libm::sqrt(4.0 * self.set_decel * self.keep)
    }

    /// The set's margin at `(x, v)`, `c − max(E⁺, E⁻)`, m: `>= 0` inside (NaN for a NaN state).
    pub fn margin(&self, x: f64, v: f64) -> f64 {
        let stop = v * v / (2.0 * self.set_decel);
        let (up, down) = if v > 0.0 { (x + stop, -x) } else { (x, -x + stop) };
        // NaN propagates (a NaN state has no margin).
        let e = if up > down || up.is_nan() { up } else { down };
        self.keep - e
    }

    /// The acceleration bounds `[a_lo(u), a_hi(u)]` of an action, m/s².
    pub fn accel(&self, u: f32) -> [f64; 2] {
        let RailPlant { force: [f_lo, f_hi], disturbance: w, mass: [m_lo, m_hi] } = self.config.plant;
        let u = f64::from(u);
        let (n_lo, n_hi) = if u >= 0.0 { (f_lo * u - w, f_hi * u + w) } else { (f_hi * u - w, f_lo * u + w) };
        let lo = if n_lo >= 0.0 { n_lo / m_hi } else { n_lo / m_lo };
        let hi = if n_hi >= 0.0 { n_hi / m_lo } else { n_hi / m_hi };
        [lo, hi]
    }

    /// The worst margin over one period of `u` from `(x, v)`: of the set at the box of states
    /// the period can end in, and of the rail's kept part over the period's motion, m. `>= 0`
    /// certifies `u` (while the plant is within its bounds). NaN for a NaN input.
    pub fn reach_margin(&self, x: f64, v: f64, u: f32) -> f64 {
        let t = self.config.period;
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
    /// The measured state is f64 (an f32 sensor's value converts exactly).
    pub fn shield(&self, x: f64, v: f64, proposed: f32, within_bounds: bool) -> RailDecision {
        let [lo, hi] = self.config.action;
        let in_range = proposed >= lo && proposed <= hi;
        if within_bounds && in_range {
            let m = self.reach_margin(x, v, proposed);
            if m >= 0.0 {
                return RailDecision { action: proposed, status: RailStatus::Proposed, margin: m };
            }
        }
        let (m_lo, m_hi) = (self.reach_margin(x, v, lo), self.reach_margin(x, v, hi));
        // NaN margins (a NaN state) pick `lo`, uncertified.
        let (action, m) = if m_hi > m_lo { (hi, m_hi) } else { (lo, m_lo) };
        let status = if within_bounds && m >= 0.0 { RailStatus::Brake } else { RailStatus::Uncertified };
        RailDecision { action, status, margin: m }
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
            // `x + v ts + a ts²/2` at `ts = −v/a`, in the form the set's margin takes.
            let mid = x - v * v / (2.0 * a);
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
    /// The set's margin, rounded toward −∞ to f32 (a state the planner keeps is in the set).
    fn margin(&self, s: &[f32; S]) -> f32 {
        match (s.get(self.position), s.get(self.velocity)) {
            (Some(&x), Some(&v)) => down(self.rail.margin(f64::from(x), f64::from(v))),
            _ => f32::NAN,
        }
    }
}

/// The largest f32 at most `x` (NaN stays NaN).
fn down(x: f64) -> f32 {
    let y = x as f32;
    if f64::from(y) > x {
        if y == 0.0 {
            -f32::from_bits(1)
        } else if y > 0.0 {
            f32::from_bits(y.to_bits() - 1)
        } else {
            f32::from_bits(y.to_bits() + 1)
        }
    } else {
        y
    }
}
