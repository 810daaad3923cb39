//! What the safety argument assumes of the physical arm (the "plant"), stated once.
//!
//! The filter certifies the model's prediction; these bounds carry that certificate over to
//! the real arm between the predicted samples (the motion in one control period is curved,
//! and how far it can leave a reference curve depends on how fast the acceleration can
//! change), and after the plan (how far the brake may let the arm travel before it is at
//! rest). Each bound holds for an arm whose torque-to-inertia ratio and damping are within a
//! stated factor `1 ± u` of the nominal ones, at joint speeds up to `v_max`.
//!
//! # The arm these bounds describe
//! Per joint, with the action `a` held constant over a control period (zero-order hold):
//!
//! ```text
//! q̈_j = T_j·a_j − D_j·q̇_j + e_j,   |e_j| ≤ 3·C·v² + X·T_max·|a|_max,   v = max |q̇|
//! ```
//!
//! `T` is the peak acceleration of a full action (torque limit over inertia), `D` damping over
//! inertia, `C` the Coriolis coefficient over inertia (`b/M` of the two-link mass matrix),
//! `X` the share of one joint's torque that the off-diagonal inertia passes to the other.
//! Joint 2 may have a soft limit at `|q2| = q2_limit`; beyond it a reaction of up to
//! `B·|q̇2| + K·(|q2| − q2_limit)` (per unit inertia) pushes it back.
//!
//! # Reacher ([`PlantBounds::REACHER`])
//! MuJoCo's Reacher: torque `200·a` N·m (gear 200, |a| ≤ 1), mass matrix
//! `M = [[1 + a + 2b cos q2, d + b cos q2], [d + b cos q2, 1 + d]]` with armature 1 on the
//! diagonal, `a = 7.05e-4`, `b = 2.24e-4`, `d = 1.79e-4`, damping 1 N·m·s/rad. The armature
//! is 99.9 % of the inertia, so `T = 200 rad/s²`, `D = 1 /s`, `C = b = 2.24e-4`,
//! `X = (d + b)/1 = 4.1e-4`. The joint-2 limit is MuJoCo's soft constraint with time
//! constant 0.02 s, damping ratio 1 and `dmax = 0.95`: reference acceleration
//! `−(2/(dmax·tc))·q̇2 − (1/(dmax·tc)²)·imp·r`, i.e. `B = 105 /s` and `K = 2 770 /s²` (times
//! `imp ≤ 0.95`, kept at 1 here). Near `|q2| = 3` that is of order `100·|q̇2|` rad/s², two
//! orders above the motors': it is treated apart (see [`PlantBounds::accel_spread`]).
//! `u = 0.25` covers a gear or an armature each 20 % off (a ratio within ×0.8 … ×1.25).
//! `v_max = 100 rad/s`: under full torque and damping 1 the terminal speed is 200 rad/s,
//! but the task never comes near 100; a measured speed above it is out of the bounds.

use crate::error::ConfigError;

/// Brake iterations of [`PlantBounds::stop_length`] before it gives up (∞).
pub const MAX_BRAKE_STEPS: usize = 96;
/// Speed (rad/s) below which the brake's remaining path is closed by the contraction bound.
pub const REST_SPEED: f32 = 1e-4;

/// Bounds on the real arm's motion; see the module docs for the model they bound.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(C)]
pub struct PlantBounds {
    dt: f32,
    torque_accel: [f32; 2],
    damping: [f32; 2],
    coriolis: f32,
    coupling: f32,
    uncertainty: f32,
    v_max: f32,
    q2_limit: f32,
    limit_damping: f32,
    limit_stiffness: f32,
    geometry: GeometryTolerance,
}

/// How far the real arm's geometry may be from the one the controller is told: each link's
/// length and the links' capsule radius within `±link` and `±radius`, every obstacle's
/// centre within `±obstacle` (and its radius within the same), in metres.
///
/// A point of link 1 moves by at most `link` when its length is off by that much, a point of
/// link 2 by at most `2·link` (its base is link 1's end), and the distance from a point to a
/// segment moves by no more than the segment's ends do; so the real clearance is at least the
/// computed one less [`clearance_bound`](Self::clearance_bound) = `2·link + radius +
/// obstacle`. The deployed mode widens its layer by it ([`crate::supervisor`]), so that the
/// real arm keeps the layer δ it certified.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(C)]
pub struct GeometryTolerance {
    /// Each link length's error bound, m.
    pub link: f32,
    /// The capsule radius' error bound, m.
    pub radius: f32,
    /// Each obstacle's position (and radius) error bound, m.
    pub obstacle: f32,
}

impl GeometryTolerance {
    /// The geometry is exact.
    pub const EXACT: Self = Self { link: 0.0, radius: 0.0, obstacle: 0.0 };
    /// ±1 mm on link lengths and radius, ±2 mm on obstacle positions: what a measured arm
    /// and a calibrated camera give.
    pub const REACHER: Self = Self { link: 0.001, radius: 0.001, obstacle: 0.002 };

    /// Checked: every bound finite, ≥ 0 and below 0.1 m.
    pub const fn new(link: f32, radius: f32, obstacle: f32) -> Result<Self, ConfigError> {
        const fn ok(v: f32) -> bool {
            v.is_finite() && v >= 0.0 && v < 0.1
        }
        if ok(link) && ok(radius) && ok(obstacle) {
            Ok(Self { link, radius, obstacle })
        } else {
            Err(ConfigError::PlantBounds)
        }
    }

    /// How much lower than the computed clearance the real one can be: `2·link + radius +
    /// obstacle`.
    pub fn clearance_bound(&self) -> f32 {
        2.0 * self.link + self.radius + self.obstacle
    }

    /// How far the real fingertip can be from the computed one: `2·link`.
    pub fn tip_bound(&self) -> f32 {
        2.0 * self.link
    }
}

impl PlantBounds {
    /// MuJoCo's Reacher-v5 arm, ±25 % on torque/inertia and damping (derivation: module docs).
    #[allow(clippy::panic)] // evaluated at compile time: a refused value fails the build
    pub const REACHER: Self =
        match Self::new(0.02, [200.0, 200.0], [1.0, 1.0], 2.25e-4, 4.1e-4, 0.25, 100.0, 3.0, 105.3, 2770.0) {
            Ok(b) => b,
            Err(_) => panic!("Reacher's plant bounds are refused"),
        };

    /// Checked: every value finite; `dt`, `torque_accel`, `v_max` > 0; the others ≥ 0;
    /// `uncertainty` in [0, 1). `q2_limit = ∞` (or any value ≥ 100) means no joint limit.
    #[allow(clippy::too_many_arguments)]
    pub const fn new(
        dt: f32,
        torque_accel: [f32; 2],
        damping: [f32; 2],
        coriolis: f32,
        coupling: f32,
        uncertainty: f32,
        v_max: f32,
        q2_limit: f32,
        limit_damping: f32,
        limit_stiffness: f32,
    ) -> Result<Self, ConfigError> {
        const fn pos(v: f32) -> bool {
            v.is_finite() && v > 0.0 && v < 1e6
        }
        const fn nonneg(v: f32) -> bool {
            v.is_finite() && v >= 0.0 && v < 1e6
        }
        let ok = pos(dt)
            && dt < 10.0
            && pos(torque_accel[0])
            && pos(torque_accel[1])
            && nonneg(damping[0])
            && nonneg(damping[1])
            && nonneg(coriolis)
            && nonneg(coupling)
            && coupling < 1.0
            && uncertainty.is_finite()
            && uncertainty >= 0.0
            && uncertainty < 1.0
            && pos(v_max)
            && (q2_limit == f32::INFINITY || pos(q2_limit))
            && nonneg(limit_damping)
            && nonneg(limit_stiffness);
        if ok {
            Ok(Self {
                dt,
                torque_accel,
                damping,
                coriolis,
                coupling,
                uncertainty,
                v_max,
                q2_limit,
                limit_damping,
                limit_stiffness,
                geometry: GeometryTolerance::EXACT,
            })
        } else {
            Err(ConfigError::PlantBounds)
        }
    }

    /// These bounds with the geometry known within `tolerance` (exact by default).
    pub const fn with_geometry(mut self, tolerance: GeometryTolerance) -> Self {
        self.geometry = tolerance;
        self
    }

    /// The geometry tolerance ([`GeometryTolerance::EXACT`] unless set).
    pub fn geometry(&self) -> GeometryTolerance {
        self.geometry
    }

    /// Control period, s: one model step.
    pub fn dt(&self) -> f32 {
        self.dt
    }
    /// Speed (rad/s) up to which the bounds are stated.
    pub fn v_max(&self) -> f32 {
        self.v_max
    }
    /// Joint 2's limit, rad (∞ without one).
    pub fn q2_limit(&self) -> f32 {
        self.q2_limit
    }
    /// The stated factor u: real ratios within ×(1 − u) … ×(1 + u) of nominal.
    pub fn uncertainty(&self) -> f32 {
        self.uncertainty
    }

    /// Upper bound of the limit's stiffness (per unit inertia, 1/s²).
    pub fn limit_stiffness_bound(&self) -> f32 {
        self.hi() * self.limit_stiffness
    }
    /// The nominal arm's acceleration per unit action, per joint, rad/s² (T).
    pub fn torque_accel(&self) -> [f32; 2] {
        self.torque_accel
    }

    /// The nominal arm's damping per unit inertia, per joint, 1/s (D).
    pub fn damping(&self) -> [f32; 2] {
        self.damping
    }

    /// Upper bound of either joint's full-action acceleration, rad/s².
    pub fn torque_accel_bound(&self) -> f32 {
        self.hi() * self.t_max()
    }

    #[inline]
    fn hi(&self) -> f32 {
        1.0 + self.uncertainty
    }
    #[inline]
    fn lo(&self) -> f32 {
        1.0 - self.uncertainty
    }
    #[inline]
    fn t_max(&self) -> f32 {
        if self.torque_accel[0] > self.torque_accel[1] { self.torque_accel[0] } else { self.torque_accel[1] }
    }

    /// Disturbance bound on either joint at speed `v` with action magnitude `m` on the other.
    #[inline]
    fn disturbance(&self, v: f32, m: f32) -> f32 {
        self.hi() * (3.0 * self.coriolis * v * v + self.coupling * self.t_max() * m)
    }

    /// Upper bound on |q̈_j| away from the joint limit, at speeds up to `v`.
    #[inline]
    pub fn accel_max(&self, v: f32) -> [f32; 2] {
        let e = self.disturbance(v, 1.0);
        core::array::from_fn(|j| {
            let (t, d) = (
                self.torque_accel.get(j).copied().unwrap_or(f32::INFINITY),
                self.damping.get(j).copied().unwrap_or(f32::INFINITY),
            );
            self.hi() * (t + d * v) + e
        })
    }

    /// W_j: how far q̈_j can be from its mean over one control period that starts at speeds
    /// `va` and ends at `vb` (rad/s²). With the action held, q̈ changes only through the
    /// velocity (damping), the Coriolis terms and the configuration (inertia), so it is
    /// Lipschitz in time with a rate J and spans at most J·dt. Near the joint limit
    /// (`q2_reach`: the largest |q2| the period may reach) joint 2's reaction is no longer
    /// smooth (it switches on at the limit): there W_2 is twice the largest |q̈_2|.
    pub fn accel_spread(&self, va: [f32; 2], vb: [f32; 2], q2_reach: f32) -> [f32; 2] {
        let ends = max4(fabs(va[0]), fabs(va[1]), fabs(vb[0]), fabs(vb[1]));
        // Within the period the speed can exceed both ends by at most A·dt/2.
        let a_end = self.accel_max(ends);
        let v = ends + 0.5 * self.dt * max2(a_end[0], a_end[1]);
        let a = self.accel_max(v);
        let (hi, c) = (self.hi(), self.coriolis);
        let mut w: [f32; 2] = core::array::from_fn(|j| {
            let aj = a.get(j).copied().unwrap_or(f32::INFINITY);
            let d = self.damping.get(j).copied().unwrap_or(f32::INFINITY);
            // d/dt of D q̇, of the Coriolis terms b·sin q2·(q̇²) and of M⁻¹ (through cos q2).
            let jerk = hi * (d * aj + c * (3.0 * v * v * v + 8.0 * v * aj));
            jerk * self.dt
        });
        let pen = q2_reach - self.q2_limit;
        if pen >= 0.0 || pen.is_nan() {
            let pen = if pen > 0.0 { pen } else { 0.0 };
            let reaction = hi * (self.limit_damping * v + self.limit_stiffness * pen);
            w[1] = 2.0 * (a[1] + reaction);
        }
        w
    }

    /// Half-width, per joint, of the tube around the reference curve that holds the real
    /// path over one period: |q(t) − r(t)| ≤ W·dt²/8 when r is the parabola through both ends
    /// with the period's mean acceleration (the error vanishes at both ends and its second
    /// derivative is q̈ − mean, at most W).
    pub fn tube(&self, va: [f32; 2], vb: [f32; 2], q2_reach: f32) -> [f32; 2] {
        let w = self.accel_spread(va, vb, q2_reach);
        let k = 0.125 * self.dt * self.dt;
        [w[0] * k, w[1] * k]
    }

    /// What one control period under the held action `a` can do, from speeds `qd`, without
    /// any model: per joint, the interval `[lo, hi]` (rad, relative to the start) that holds
    /// the whole period's path, and the speed bound at its end. The acceleration lies in
    /// `T·a·(1 ± u) − D·q̇·(1 ± u) ± e` with q̇ within `A·dt` of its start; the path is
    /// `v0·t + q̈·t²/2` at its extremes. Near joint 2's limit its reaction (up to
    /// `B·v + K·p`) may push joint 2 back: that side of its interval is widened by it.
    pub fn one_period(&self, q2: f32, qd: [f32; 2], a: [f32; 2]) -> ([[f32; 2]; 2], [f32; 2]) {
        let (dt, hi, lo) = (self.dt, self.hi(), self.lo());
        let v0max = max2(fabs(qd[0]), fabs(qd[1]));
        let a0 = self.accel_max(v0max);
        let vb = v0max + dt * max2(a0[0], a0[1]);
        let e = self.disturbance(vb, 1.0);
        let mut span = [[0.0f32; 2]; 2];
        let mut vend = [0.0f32; 2];
        for j in 0..2 {
            let (Some(&v0), Some(&aj), Some(&t), Some(&d)) =
                (qd.get(j), a.get(j), self.torque_accel.get(j), self.damping.get(j))
            else {
                return ([[f32::NEG_INFINITY, f32::INFINITY]; 2], [f32::INFINITY; 2]);
            };
            let aj = if aj > 1.0 {
                1.0
            } else if aj < -1.0 {
                -1.0
            } else if aj.is_nan() {
                0.0
            } else {
                aj
            };
            let torque = [t * aj * lo, t * aj * hi];
            let (tq_lo, tq_hi) = (min2(torque[0], torque[1]), max2(torque[0], torque[1]));
            let dv = dt * max2(a0[0], a0[1]);
            let damp = [-d * (v0 - dv) * lo, -d * (v0 - dv) * hi, -d * (v0 + dv) * lo, -d * (v0 + dv) * hi];
            let dm_lo = min2(min2(damp[0], damp[1]), min2(damp[2], damp[3]));
            let dm_hi = max4(damp[0], damp[1], damp[2], damp[3]);
            let (acc_lo, acc_hi) = (tq_lo + dm_lo - e, tq_hi + dm_hi + e);
            // Extremes of v0·t + acc·t²/2 over t in [0, dt]: the ends and the vertex.
            let path = |acc: f32| {
                let end = v0 * dt + 0.5 * acc * dt * dt;
                let tv = if acc != 0.0 { -v0 / acc } else { -1.0 };
                let vertex = if tv > 0.0 && tv < dt { v0 * tv + 0.5 * acc * tv * tv } else { end };
                (min2(0.0, min2(end, vertex)), max2(0.0, max2(end, vertex)))
            };
            let (l1, h1) = path(acc_lo);
            let (l2, h2) = path(acc_hi);
            let mut lo_j = min2(l1, l2);
            let mut hi_j = max2(h1, h2);
            if j == 1 {
                let reach = max2(fabs(q2 + lo_j), fabs(q2 + hi_j));
                let pen = reach - self.q2_limit;
                if pen >= 0.0 || pen.is_nan() {
                    let push = hi
                        * (self.limit_damping * vb + self.limit_stiffness * max2(pen, 0.0))
                        * 0.5
                        * dt
                        * dt;
                    if q2 + hi_j >= self.q2_limit {
                        lo_j -= push;
                    }
                    if q2 + lo_j <= -self.q2_limit {
                        hi_j += push;
                    }
                }
            }
            if let (Some(sp), Some(ve)) = (span.get_mut(j), vend.get_mut(j)) {
                *sp = [lo_j, hi_j];
                *ve = max2(fabs(v0 + acc_lo * dt), fabs(v0 + acc_hi * dt));
            }
        }
        (span, vend)
    }

    /// One control period from speeds anywhere in `v` (per joint `[lo, hi]`, rad/s) under
    /// `law`, for every arm within the bounds, away from joint 2's limit (the caller keeps
    /// the period's joint-2 interval short of it): per joint, the interval that holds the
    /// whole period's path and the one that holds its end (rad, relative to the start),
    /// and the interval of the end speed.
    ///
    /// Per start speed v0 the acceleration lies in `T·a(v0)·(1 ± u) − D·q̇·(1 ± u) ± e` with
    /// q̇ within `A·dt` of v0. Its lower end is a minimum of functions linear in v0 (concave),
    /// its upper end a maximum (convex), on each piece where `a(v0)` is linear; so every
    /// bound below is attained at the ends of `v` or at the brake's kinks (v0 = ±1/gain),
    /// which are the only start speeds evaluated.
    pub fn period(&self, v: [[f32; 2]; 2], law: Law) -> Period {
        let dt = self.dt;
        let (hi, lo) = (self.hi(), self.lo());
        let vmax = max4(fabs(v[0][0]), fabs(v[0][1]), fabs(v[1][0]), fabs(v[1][1]));
        // The action's magnitude over the period (the brake's is read at its start).
        let m = match law {
            Law::Held(a) => min2(1.0, max2(fabs(a[0]), fabs(a[1]))),
            Law::Brake(g) => min2(1.0, g * vmax),
        };
        // |q̈| ≤ A(v) = (1 + u)·(T·m + D·v) + e(v) at speeds up to v; |q̇(t) − v0| ≤ dv needs
        // dv ≥ dt·A(vmax + dv): the bound at twice the first guess covers it (A grows with
        // the speed only through damping and Coriolis). Under the brake at a low speed m is
        // small, so the spread the damping's uncertainty adds shrinks with the speed.
        let accel = |v: f32| {
            let e = self.disturbance(v, m);
            let dmax = max2(self.damping[0], self.damping[1]);
            hi * (self.t_max() * m + dmax * v) + e
        };
        let guess = dt * accel(vmax);
        let dv = dt * accel(vmax + 2.0 * guess);
        let e = self.disturbance(vmax + dv, m);
        let unbounded = Period {
            span: [[f32::NEG_INFINITY, f32::INFINITY]; 2],
            end: [[f32::NEG_INFINITY, f32::INFINITY]; 2],
            v: [[f32::NEG_INFINITY, f32::INFINITY]; 2],
        };
        let mut out = Period {
            span: [[0.0; 2]; 2],
            end: [[f32::INFINITY, f32::NEG_INFINITY]; 2],
            v: [[f32::INFINITY, f32::NEG_INFINITY]; 2],
        };
        for j in 0..2 {
            let (Some(&[vlo, vhi]), Some(&t), Some(&d)) =
                (v.get(j), self.torque_accel.get(j), self.damping.get(j))
            else {
                return unbounded;
            };
            if !(vlo <= vhi) {
                return unbounded;
            }
            let knee = match law {
                Law::Brake(g) if g > 0.0 => 1.0 / g,
                _ => f32::INFINITY,
            };
            let starts = [vlo, vhi, clamp(-knee, vlo, vhi), clamp(knee, vlo, vhi)];
            let (mut sp, mut en, mut ve) =
                ([0.0f32, 0.0], [f32::INFINITY, f32::NEG_INFINITY], [f32::INFINITY, f32::NEG_INFINITY]);
            for &v0 in &starts {
                let aj = match law {
                    Law::Held(a) => a.get(j).copied().unwrap_or(f32::NAN),
                    Law::Brake(g) => -g * v0,
                };
                let aj = if aj.is_nan() { return unbounded } else { clamp(aj, -1.0, 1.0) };
                let torque = [t * aj * lo, t * aj * hi];
                let damp =
                    [-d * (v0 - dv) * lo, -d * (v0 - dv) * hi, -d * (v0 + dv) * lo, -d * (v0 + dv) * hi];
                let acc_lo =
                    min2(torque[0], torque[1]) + min2(min2(damp[0], damp[1]), min2(damp[2], damp[3])) - e;
                let acc_hi = max2(torque[0], torque[1]) + max4(damp[0], damp[1], damp[2], damp[3]) + e;
                for acc in [acc_lo, acc_hi] {
                    let end = v0 * dt + 0.5 * acc * dt * dt;
                    let tv = if acc != 0.0 { -v0 / acc } else { -1.0 };
                    let vertex = if tv > 0.0 && tv < dt { v0 * tv + 0.5 * acc * tv * tv } else { end };
                    sp = [min2(sp[0], min2(end, vertex)), max2(sp[1], max2(end, vertex))];
                    en = [min2(en[0], end), max2(en[1], end)];
                    let vend = v0 + acc * dt;
                    ve = [min2(ve[0], vend), max2(ve[1], vend)];
                }
            }
            if let (Some(a), Some(b), Some(c)) = (out.span.get_mut(j), out.end.get_mut(j), out.v.get_mut(j)) {
                *a = sp;
                *b = en;
                *c = ve;
            }
        }
        out
    }

    /// The small-speed contraction factor of the brake `a = clip(−gain·q̇)` under the
    /// bounds (its speed shrinks by at least this factor each period): < 1, or the brake is
    /// not certifiable ([`ConfigError::BrakeGain`] from [`check_brake`](Self::check_brake)).
    pub fn brake_contraction(&self, gain: f32) -> f32 {
        let mut worst = 0.0f32;
        for j in 0..2 {
            let t = self.torque_accel.get(j).copied().unwrap_or(f32::INFINITY);
            let d = self.damping.get(j).copied().unwrap_or(f32::INFINITY);
            // Per unit speed: the other joint's torque (X·T·gain) and nothing of C (v² → 0).
            let x = self.hi() * self.coupling * self.t_max() * gain;
            let slow = 1.0 - self.dt * (self.lo() * (t * gain + d) - x) * (1.0 - self.hi() * d * self.dt);
            let fast = self.dt * (self.hi() * (t * gain + d) + x) - 1.0;
            worst = max2(worst, max2(slow, fast));
        }
        worst
    }

    /// Refuses a brake gain whose braking the bounds cannot certify (a gain of 0, or one so
    /// high that, held for a period, the strongest arm reverses faster than it stopped).
    pub fn check_brake(&self, gain: f32) -> Result<(), ConfigError> {
        let r = self.brake_contraction(gain);
        if gain.is_finite() && gain > 0.0 && r < 0.95 { Ok(()) } else { Err(ConfigError::BrakeGain) }
    }

    /// Upper bound, per joint, on the joint-space path length of the arm from speeds `qd`
    /// until rest under the brake `a = clip(−gain·q̇)` applied every period (∞ when the
    /// bounds cannot certify it: speeds above `v_max`, a NaN, or no convergence within
    /// [`MAX_BRAKE_STEPS`] periods).
    ///
    /// Per period, per joint, the speed bound u obeys `u' = sup over w ≤ u of max(w −
    /// dt·dec_lo(w), dt·dec_hi(w) − w)` (slowing by the weakest arm's deceleration, or
    /// overshooting through zero with the strongest, from any speed up to u), and the path
    /// grows by at most `dt·max(u, u')` (the speed is monotone in a period under a held
    /// action). Below [`REST_SPEED`] the rest is bounded by the contraction factor ρ:
    /// `dt·u/(1 − ρ)`. The bound is monotone in `qd` (per joint, up to the rounding of
    /// the rest bound, far below [`crate::supervisor::CONTAIN_TOL`]): a state that is slower
    /// has a path bound no longer.
    pub fn stop_length(&self, qd: [f32; 2], gain: f32) -> [f32; 2] {
        let mut u = [fabs(qd[0]), fabs(qd[1])];
        if !(u[0] <= self.v_max && u[1] <= self.v_max && gain > 0.0) {
            return [f32::INFINITY; 2];
        }
        let rho = self.brake_contraction(gain);
        if !(rho < 1.0) {
            return [f32::INFINITY; 2];
        }
        let (dt, hi, lo) = (self.dt, self.hi(), self.lo());
        let mut len = [0.0f32; 2];
        for _ in 0..MAX_BRAKE_STEPS {
            if u[0] <= REST_SPEED && u[1] <= REST_SPEED {
                let tail = dt / (1.0 - rho);
                return [len[0] + u[0] * tail, len[1] + u[1] * tail];
            }
            let v = max2(u[0], u[1]);
            let m_other = min2(1.0, gain * v);
            let e = self.disturbance(v, m_other);
            let mut next = [0.0f32; 2];
            for j in 0..2 {
                let (Some(&uj), Some(&t), Some(&d)) =
                    (u.get(j), self.torque_accel.get(j), self.damping.get(j))
                else {
                    return [f32::INFINITY; 2];
                };
                // The next speed bound is the supremum over every speed w ≤ u_j, not the
                // value at u_j alone: the overshoot `dt·dec_hi(w) − w` falls as w grows
                // past the brake's saturation, so a slower arm may overshoot more. Taken
                // over w ≤ u_j, the bound (and the path length) is monotone in the speeds,
                // which is what makes the stop box of any slower state lie inside this
                // one's. Both terms are piecewise linear in w (kinks where the brake
                // saturates and where the weakest deceleration meets the disturbance), so
                // their supremum is their largest value at the ends and the kinks.
                let k = 1.0 - hi * d * dt;
                let slowed = |w: f32| w - dt * max2(0.0, lo * (t * min2(1.0, gain * w) + d * w) - e) * k;
                let over = |w: f32| dt * (hi * (t * min2(1.0, gain * w) + d * w) + e) - w;
                let knee = min2(uj, 1.0 / gain);
                let mut n = max2(slowed(uj), max2(over(0.0), max2(over(knee), over(uj))));
                // `slowed` rises with slope 1 up to w* (where lo·(T·min(1, g·w) + D·w) = e),
                // then with slope 1 − dt·k·lo·(T·g + D) up to the knee, then 1 − dt·k·lo·D.
                if dt * k * lo * (t * gain + d) > 1.0 {
                    let slope = lo * (t * gain + d);
                    let w_star = if slope > 0.0 { e / slope } else { uj };
                    n = max2(n, max2(slowed(min2(uj, w_star)), slowed(knee)));
                }
                if dt * k * lo * d > 1.0 || k < 0.0 {
                    n = max2(n, slowed(knee));
                }
                let n = max2(0.0, n);
                if let (Some(l), Some(nx)) = (len.get_mut(j), next.get_mut(j)) {
                    *l += dt * max2(uj, n);
                    *nx = n;
                }
            }
            u = next;
        }
        [f32::INFINITY; 2]
    }
}

/// What the arm does during a period of [`PlantBounds::period`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Law {
    /// The action held over the period.
    Held([f32; 2]),
    /// The brake `clip(−gain·q̇)`, q̇ read at the period's start.
    Brake(f32),
}

/// One period's reach, per joint `[lo, hi]`: see [`PlantBounds::period`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Period {
    /// Holds the whole period's path, relative to the start (rad).
    pub span: [[f32; 2]; 2],
    /// Holds the period's end position, relative to the start (rad).
    pub end: [[f32; 2]; 2],
    /// Holds the end speed (rad/s).
    pub v: [[f32; 2]; 2],
}

#[inline]
fn clamp(x: f32, lo: f32, hi: f32) -> f32 {
    if x < lo {
        lo
    } else if x > hi {
        hi
    } else {
        x
    }
}

#[inline]
fn fabs(x: f32) -> f32 {
    libm::fabsf(x)
}
/// max that propagates NaN as +∞ (a bound that is NaN must not look small).
#[inline]
fn max2(a: f32, b: f32) -> f32 {
    if a.is_nan() || b.is_nan() {
        f32::INFINITY
    } else if a > b {
        a
    } else {
        b
    }
}
#[inline]
fn min2(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}
#[inline]
fn max4(a: f32, b: f32, c: f32, d: f32) -> f32 {
    max2(max2(a, b), max2(c, d))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reacher_numbers() {
        let p = PlantBounds::REACHER;
        // At rest: (1 + u)·200 plus a little disturbance.
        let a = p.accel_max(0.0);
        assert!(a[0] > 250.0 && a[0] < 251.0, "{a:?}");
        // Away from the limit the spread over a period is a few rad/s² (tube ≪ δ).
        let t = p.tube([10.0, 10.0], [12.0, 8.0], 1.0);
        assert!(t[0] > 0.0 && t[0] < 1e-3 && t[1] < 1e-3, "{t:?}");
        // Near the limit joint 2's tube is two orders larger.
        let tl = p.tube([10.0, 10.0], [12.0, 8.0], 3.05);
        assert!(tl[1] > 50.0 * t[1], "{tl:?} vs {t:?}");
        assert_eq!(tl[0], t[0]);
        // The default brake gain is certifiable; a zero or huge one is not.
        assert!(p.check_brake(0.25).is_ok());
        assert!(p.check_brake(0.0).is_err());
        assert!(p.check_brake(2.0).is_err());
    }

    #[test]
    fn stop_length_is_monotone_and_bounded() {
        let p = PlantBounds::REACHER;
        let mut last = 0.0;
        for v in [0.0f32, 0.01, 0.5, 1.0, 4.0, 10.0, 30.0, 100.0] {
            let l = p.stop_length([v, v], 0.25);
            assert!(l[0].is_finite() && l[0] >= last, "{v}: {l:?}");
            // Never less than the ideal v²/(2·T_max) of the strongest arm.
            assert!(l[0] >= v * v / (2.0 * 250.0 + 1.0) - 1e-6);
            last = l[0];
        }
        assert_eq!(p.stop_length([0.0, 0.0], 0.25), [0.0, 0.0]);
        assert!(p.stop_length([100.5, 0.0], 0.25)[0].is_infinite());
        assert!(p.stop_length([f32::NAN, 0.0], 0.25)[1].is_infinite());
    }

    /// Dense: a slower state (either joint, or both) never gets a longer path bound, also
    /// around the brake's saturation (|q̇| = 1/gain), where the overshoot of a slower arm is
    /// the larger one, and for strong and weak brakes on other arms.
    #[test]
    fn stop_length_is_monotone_in_each_speed_on_a_dense_grid() {
        let toy =
            PlantBounds::new(0.01, [60.0, 30.0], [0.5, 2.0], 0.01, 0.05, 0.2, 40.0, f32::INFINITY, 0.0, 0.0)
                .unwrap();
        for (p, gain) in [(PlantBounds::REACHER, 0.25), (PlantBounds::REACHER, 0.1), (toy, 1.0), (toy, 2.5)] {
            let vmax = p.v_max();
            for other in [0.0f32, 0.3, 3.0, 12.0] {
                let mut last = [0.0f32; 2];
                let mut v = 0.0f32;
                while v <= vmax {
                    for (j, prev) in last.iter_mut().enumerate() {
                        let qd = if j == 0 { [v, other] } else { [other, v] };
                        let l = p.stop_length(qd, gain)[j];
                        if l.is_infinite() {
                            continue;
                        }
                        assert!(
                            l + crate::supervisor::CONTAIN_TOL >= *prev,
                            "{gain} {other} {v} {j}: {l} < {prev}"
                        );
                        *prev = if l > *prev { l } else { *prev };
                    }
                    v += 0.01;
                }
            }
        }
    }

    #[test]
    fn refuses_bad_values() {
        let ok = |dt: f32, u: f32, v: f32| {
            PlantBounds::new(dt, [200.0; 2], [1.0; 2], 0.0, 0.0, u, v, 3.0, 0.0, 0.0)
        };
        assert!(ok(0.02, 0.25, 100.0).is_ok());
        assert!(ok(0.0, 0.25, 100.0).is_err());
        assert!(ok(f32::NAN, 0.25, 100.0).is_err());
        assert!(ok(0.02, 1.0, 100.0).is_err());
        assert!(ok(0.02, -0.1, 100.0).is_err());
        assert!(ok(0.02, 0.25, 0.0).is_err());
        assert!(
            PlantBounds::new(0.02, [200.0; 2], [1.0; 2], 0.0, 0.0, 0.2, 1.0, f32::INFINITY, 0.0, 0.0).is_ok()
        );
        assert!(
            PlantBounds::new(0.02, [200.0; 2], [1.0; 2], 0.0, 0.0, 0.2, 1.0, f32::NAN, 0.0, 0.0).is_err()
        );
    }
}
