//! The filter: its construction and the checks of a trajectory, a stop box and the shields.

use super::*;

impl<'a> SafetyFilter<'a> {
    /// Checked: tolerance finite and > 0.
    pub fn new(
        geometry: ArmGeometry,
        obstacles: &'a [Obstacle],
        layer: BoundaryLayer,
        sweep: SweepConfig,
    ) -> Result<Self, ConfigError> {
        if !(sweep.tolerance.is_finite() && sweep.tolerance > 0.0) {
            return Err(ConfigError::SweepTolerance);
        }
        // Rounding of |p − c| − R − r grows with the magnitudes involved: the arm's reach and
        // the farthest obstacle's centre and radius (the constructors bound them).
        let far = obstacles.iter().fold(0.0f32, |m, o| {
            let c = o.centre();
            let e = libm::fabsf(c[0]) + libm::fabsf(c[1]) + o.radius();
            if e > m { e } else { m }
        });
        let extent = geometry.l1() + geometry.l2() + geometry.radius() + far;
        let slack = FP_SLACK * if extent > 1.0 { extent } else { 1.0 };
        Ok(Self { geometry, obstacles, layer, sweep, slack, margin: 0.0, plant: None, shield: false })
    }

    /// Certifies the real arm under `bounds`, not only the prediction (see the module docs):
    /// each motion is checked along the curve the predicted velocities imply, widened by the
    /// tube that holds the real path, and the last predicted state must have a stop box
    /// (under the brake with `brake_gain`) clear of the layer. Refuses a brake gain the
    /// bounds cannot certify.
    pub fn with_plant(mut self, bounds: PlantBounds, brake_gain: f32) -> Result<Self, ConfigError> {
        bounds.check_brake(brake_gain)?;
        self.plant = Some(Plant { bounds, brake_gain });
        Ok(self)
    }

    /// Asks `margin` metres more of every state, motion and stop box than the layer, while
    /// whether the start is outside the layer is still decided against the layer itself: so
    /// an arm outside the layer stays outside it (the first-motion rule), and a plan certified
    /// with a margin passes a later check without it (the supervisor's re-checks). Checked:
    /// finite, ≥ 0.
    pub fn with_margin(mut self, margin: f32) -> Result<Self, ConfigError> {
        if !(margin.is_finite() && margin >= 0.0) {
            return Err(ConfigError::BoundaryLayer);
        }
        self.margin = margin;
        Ok(self)
    }

    /// Holds the planners' candidates also to the plant-set shield: a plan is certified only
    /// when [`admits_brake_tube`](Self::admits_brake_tube) admits its first action from the
    /// start state (the deployed mode's `DeployConfig::shield`). Needs plant bounds.
    pub fn with_shield(mut self, on: bool) -> Self {
        self.shield = on && self.plant.is_some();
        self
    }

    /// Whether candidates are held to the plant-set shield ([`with_shield`](Self::with_shield)).
    pub fn shielded(&self) -> bool {
        self.shield
    }

    /// The rounding slack added to every requirement: [`FP_SLACK`] × max(1, extent in m).
    pub fn slack(&self) -> f32 {
        self.slack
    }

    /// The motion-check resolution and budget.
    pub fn sweep(&self) -> &SweepConfig {
        &self.sweep
    }

    /// The obstacles it keeps clear of.
    pub fn obstacles(&self) -> &'a [Obstacle] {
        self.obstacles
    }

    /// The boundary layer.
    pub fn layer(&self) -> &BoundaryLayer {
        &self.layer
    }

    /// The plant bounds, when the filter certifies the real arm.
    pub fn plant(&self) -> Option<&PlantBounds> {
        self.plant.as_ref().map(|p| &p.bounds)
    }

    /// δ of the first predicted state (the whole layer's when it is constant).
    pub fn delta(&self) -> f32 {
        self.layer.delta()
    }

    /// Clearance of one configuration.
    #[inline]
    pub fn clearance(&self, q: [f32; 2]) -> f32 {
        self.geometry.clearance(q, self.obstacles)
    }

    /// [`clearance`](Self::clearance) of `q` from `sc = trig(q)`: the same bits.
    #[inline]
    pub fn clearance_from(&self, q: [f32; 2], sc: Trig) -> f32 {
        self.geometry.clearance_from(q, sc, self.obstacles)
    }

    /// g(s) = 0 (true) when the single state keeps δ (of the first predicted state).
    pub fn state_is_safe(&self, s: &ArmState) -> bool {
        s.is_finite() && self.clearance(s.q) >= self.layer.delta() + self.slack
    }

    /// G(τ): `start` is the measured s_t, `predicted` yields ŝ_{t+1} … ŝ_{t+H}.
    pub fn check<'s, I>(&self, start: &ArmState, predicted: I) -> Verdict
    where
        I: IntoIterator<Item = &'s ArmState>,
    {
        self.check_scored(start, predicted.into_iter().map(|s| (s, self.clearance(s.q))))
    }

    /// [`check`](Self::check) with at most `limit` extra checks (see
    /// [`check_scored_within`](Self::check_scored_within)).
    pub(crate) fn check_within<'s, I>(&self, start: &ArmState, predicted: I, limit: u32) -> Verdict
    where
        I: IntoIterator<Item = &'s ArmState>,
    {
        self.check_scored_within(start, predicted.into_iter().map(|s| (s, self.clearance(s.q))), limit)
    }

    /// [`check`](Self::check) of states that come with their clearance, which must be this
    /// filter's [`clearance`](Self::clearance) of the state (bit for bit: the planners'
    /// rollouts compute it with [`clearance_from`](Self::clearance_from) from the trig they
    /// hold). Crate-private: a wrong clearance would certify anything.
    pub(crate) fn check_scored<'s, I>(&self, start: &ArmState, predicted: I) -> Verdict
    where
        I: IntoIterator<Item = (&'s ArmState, f32)>,
    {
        self.check_from(start, predicted, 0)
    }

    /// [`check_scored`](Self::check_scored) with at most `limit` extra checks, if that is
    /// fewer than the sweep's `max_checks`: what a step's shared check budget has left.
    /// Fewer checks only refuse more; what is certified is certified by the same bound.
    pub(crate) fn check_scored_within<'s, I>(&self, start: &ArmState, predicted: I, limit: u32) -> Verdict
    where
        I: IntoIterator<Item = (&'s ArmState, f32)>,
    {
        // The count starts where only `limit` checks are left before the sweep's budget.
        let head = self.sweep.max_checks.saturating_sub(limit);
        let mut v = self.check_from(start, predicted, head);
        v.sweep_checks = v.sweep_checks.saturating_sub(head);
        v
    }

    /// The check, its count of extra checks starting at `head`.
    #[inline(always)]
    pub(super) fn check_from<'s, I>(&self, start: &ArmState, predicted: I, head: u32) -> Verdict
    where
        I: IntoIterator<Item = (&'s ArmState, f32)>,
    {
        let mut v = Verdict {
            safe: false,
            min_clearance: f32::INFINITY,
            sweep_checks: head,
            stop: StopBox { centre: [0.0; 2], half: [f32::INFINITY; 2] },
            passed: 0,
        };
        if !start.is_finite() {
            v.min_clearance = f32::NAN;
            return v;
        }
        let c0 = self.clearance(start.q);
        let tol = self.sweep.tolerance;
        let d0 = self.layer.at(0);
        // An arm outside the layer is held to it from the first instant; one that mismatch
        // pushed inside may only leave: its first motion keeps c ≥ c(s_t) − tol (and ≥ 0),
        // and its first predicted state must be outside (checked below like every state).
        let m = self.margin;
        let first_req = if c0 >= d0 + self.slack {
            d0 + m
        } else {
            let r = c0 - tol;
            if r > 0.0 { r } else { 0.0 }
        };
        let mut prev = *start;
        let mut ca = c0;
        let mut last_delta = d0;
        let mut any = false;
        for (i, (s, cb)) in predicted.into_iter().enumerate() {
            any = true;
            if !s.is_finite() {
                v.min_clearance = f32::NAN;
                return v;
            }
            let delta = self.layer.at(i);
            v.min_clearance = min_nan(v.min_clearance, cb);
            // Negated comparison: NaN fails.
            if !(cb >= delta + m + self.slack) {
                return v;
            }
            // The first motion holds one requirement throughout; later ones run from the
            // layer of the state they leave to that of the state they reach.
            let (ra, rb) =
                if i == 0 { (first_req, first_req) } else { (self.layer.at(i - 1) + m, delta + m) };
            let Some(motion) = self.motion(&prev, s) else { return v };
            if !self.certify(&motion, ca, ra + self.slack, cb, rb + self.slack, &mut v.sweep_checks) {
                return v;
            }
            (prev, ca, last_delta) = (*s, cb, delta);
            v.passed = v.passed.saturating_add(1);
        }
        if !any {
            return v;
        }
        match self.plant {
            None => v.stop = StopBox { centre: prev.q, half: [0.0; 2] },
            Some(p) => {
                let b = stop_box(&p.bounds, p.brake_gain, &prev);
                let cc = self.clearance(b.centre);
                if !self.certify_box(b.centre, cc, b.half, last_delta + m + self.slack, &mut v.sweep_checks) {
                    return v;
                }
                v.stop = b;
            }
        }
        v.safe = true;
        v
    }

    /// The model-free shield: true when applying `a` for one period from `s` provably keeps
    /// the arm clear of the layer δ_1 during the period and leaves it in a state from which
    /// the brake stops it clear of the layer, whatever the arm within the plant bounds does
    /// (no learned model is involved). The joint box that holds the period's path
    /// ([`PlantBounds::one_period`]), widened by the stop length from the end speed bound,
    /// must be clear. False without plant bounds, or when `s` is not finite.
    ///
    /// Applied every step with the brake as the alternative, it keeps an arm that starts
    /// clear and at rest clear forever: the brake from any state the previous check
    /// admitted stays inside the box that check certified.
    pub fn admits(&self, s: &ArmState, a: &crate::arm::Action, checks: &mut u32) -> bool {
        self.admitted(s, a, checks).is_some()
    }

    /// [`admits`](Self::admits) with the certified box: the joint box that holds the arm's
    /// whole path over the period and under the brake after it, for every arm within the
    /// plant bounds (angles in `s`'s frame). The stop box of any state the period can end
    /// in lies inside it (the stop length is monotone in the speeds; see
    /// [`PlantBounds::stop_length`]), which is what lets the brake that follows be certified
    /// by containment. `None` when the box is not certified clear of the layer δ_1.
    pub fn admitted(&self, s: &ArmState, a: &crate::arm::Action, checks: &mut u32) -> Option<StopBox> {
        let p = self.plant?;
        if !(s.is_finite() && a[0].is_finite() && a[1].is_finite()) {
            return None;
        }
        let (span, vend) = p.bounds.one_period(s.q[1], s.qd, *a);
        // Joint 2 ends somewhere in [q2 + span lo, q2 + span hi], at speeds up to vend;
        // the brake from there, as `stop_box` treats it.
        let (back, fwd) =
            limit_aware_stop(&p.bounds, p.brake_gain, s.q[1] + span[1][0], s.q[1] + span[1][1], vend);
        let mut centre = s.q;
        let mut half = [0.0f32; 2];
        for j in 0..2 {
            let (Some(sp), Some(b), Some(f), Some(c), Some(h)) =
                (span.get(j), back.get(j), fwd.get(j), centre.get_mut(j), half.get_mut(j))
            else {
                return None;
            };
            let (lo, hi) = (sp[0] - b, sp[1] + f);
            *c += 0.5 * (lo + hi);
            *h = 0.5 * (hi - lo);
        }
        let cc = self.clearance(centre);
        self.certify_box(centre, cc, half, self.layer.at(0) + self.margin + self.slack, checks)
            .then_some(StopBox { centre, half })
    }

    /// The plant-set shield: true when `law` for one period from `s` (an action held, or
    /// the brake), followed by the brake `clip(−gain·q̇)` every period until rest, provably
    /// keeps the arm clear of the layer δ_1, whatever the arm within the plant bounds does
    /// (no learned model is involved).
    ///
    /// The reach of the arm is followed period by period as a box of joint angles and one
    /// of speeds ([`PlantBounds::period`]), the boxes that hold each period's path certified
    /// clear like a stop box, until every speed is below [`crate::plant::REST_SPEED`] (the
    /// rest closed by the brake's contraction, as in [`PlantBounds::stop_length`]). A brake
    /// path is a thin strip along the motion, where [`admits`](Self::admits)' one box is as
    /// wide as the stop length in every joint and direction. Where a box reaches joint 2's
    /// soft limit the rest is bounded as [`stop_box`] bounds it (for the held first period,
    /// as `admits` does). The certificate is about what the arm does after `s` under the
    /// brake, so it stays true while the brake is applied: a step that applies the brake
    /// after an admitted action is certified by that action's check.
    ///
    /// Each box is certified with a check budget of its own, the sweep's `max_checks` (the
    /// count `checks` comes in with is not held against it; every check is added to it):
    /// fewer checks would only refuse more.
    pub fn admits_brake_tube(&self, s: &ArmState, law: Law, checks: &mut u32) -> bool {
        let Some(p) = self.plant else { return false };
        if !s.is_finite() {
            return false;
        }
        if let Law::Held(a) = law
            && !(a[0].is_finite() && a[1].is_finite())
        {
            return false;
        }
        let (b, gain) = (&p.bounds, p.brake_gain);
        let req = self.layer.at(0) + self.margin + self.slack;
        // Each box of the tube is certified with a budget of its own, the sweep's
        // `max_checks`, as one stop box is: the tube's boxes are a dozen where a plan has
        // one, and a count shared with the caller's (a whole round of candidates) would
        // leave the boxes near the obstacle, the ones that need splitting, none. The
        // budget decides only how much is refused; what is admitted is certified by the
        // same bound. Every check is added to the caller's count.
        let clear = |lo: [f32; 2], hi: [f32; 2], checks: &mut u32| {
            let centre = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
            let half = [0.5 * (hi[0] - lo[0]), 0.5 * (hi[1] - lo[1])];
            let cc = self.clearance(centre);
            let mut used = 0u32;
            let ok = self.certify_box(centre, cc, half, req, &mut used);
            *checks = checks.saturating_add(used);
            ok
        };
        let rho = b.brake_contraction(gain);
        if !(rho < 1.0) {
            return false;
        }
        let lim = b.q2_limit();
        let (mut qlo, mut qhi) = (s.q, s.q);
        let mut v = [[s.qd[0]; 2], [s.qd[1]; 2]];
        let mut law = law;
        for _ in 0..=crate::plant::MAX_BRAKE_STEPS {
            let u = [max_abs(v[0]), max_abs(v[1])];
            if !(u[0] <= b.v_max() && u[1] <= b.v_max()) {
                return false;
            }
            if matches!(law, Law::Brake(_))
                && u[0] <= crate::plant::REST_SPEED
                && u[1] <= crate::plant::REST_SPEED
            {
                let tail = b.dt() / (1.0 - rho);
                let lo = [qlo[0] - u[0] * tail, qlo[1] - u[1] * tail];
                let hi = [qhi[0] + u[0] * tail, qhi[1] + u[1] * tail];
                if !(libm::fabsf(lo[1]) < lim && libm::fabsf(hi[1]) < lim) {
                    break;
                }
                return clear(lo, hi, checks);
            }
            let per = b.period(v, law);
            let lo = [qlo[0] + per.span[0][0], qlo[1] + per.span[1][0]];
            let hi = [qhi[0] + per.span[0][1], qhi[1] + per.span[1][1]];
            if !(libm::fabsf(lo[1]) < lim && libm::fabsf(hi[1]) < lim) {
                // The limit's reaction is not in `period`: bounded as the stop box does.
                let Law::Brake(_) = law else {
                    return match law {
                        Law::Held(a) => {
                            let mut used = 0u32;
                            let ok = self.admits(s, &a, &mut used);
                            *checks = checks.saturating_add(used);
                            ok
                        }
                        Law::Brake(_) => false,
                    };
                };
                let (back, fwd) = limit_aware_stop(b, gain, qlo[1], qhi[1], u);
                return clear(
                    [qlo[0] - back[0], qlo[1] - back[1]],
                    [qhi[0] + fwd[0], qhi[1] + fwd[1]],
                    checks,
                );
            }
            if !clear(lo, hi, checks) {
                return false;
            }
            qlo = [qlo[0] + per.end[0][0], qlo[1] + per.end[1][0]];
            qhi = [qhi[0] + per.end[0][1], qhi[1] + per.end[1][1]];
            v = per.v;
            law = Law::Brake(gain);
        }
        // At the limit in the rest tail, or no rest within MAX_BRAKE_STEPS periods: the
        // stop box of the interval, when the brake is what moves the arm.
        let u = [max_abs(v[0]), max_abs(v[1])];
        let (back, fwd) = limit_aware_stop(b, gain, qlo[1], qhi[1], u);
        clear([qlo[0] - back[0], qlo[1] - back[1]], [qhi[0] + fwd[0], qhi[1] + fwd[1]], checks)
    }

    /// True when every configuration of the box keeps the layer δ_1 (+ slack): the
    /// brake-phase check of a stop box.
    pub fn box_is_clear(&self, b: &StopBox, checks: &mut u32) -> bool {
        let c = self.clearance(b.centre);
        self.certify_box(b.centre, c, b.half, self.layer.at(0) + self.margin + self.slack, checks)
    }

    /// The reference curve and tube of the motion from `a` to `b`: a straight joint-space
    /// line without plant bounds (the prediction only); with them, the parabola through
    /// both ends whose curvature is the mean acceleration the predicted velocities imply,
    /// and the clearance cost of the tube that holds the real path around it. `None` when
    /// the tube is not finite (speeds outside the bounds): nothing can be certified.
    pub(super) fn motion(&self, a: &ArmState, b: &ArmState) -> Option<Motion> {
        // The curve starts at the reduced pose: its points `qa + u·Δq` are then computed at
        // the size of a small angle (Δq of two nearby angles is exact in f32, Sterbenz).
        let dq = [b.q[0] - a.q[0], b.q[1] - a.q[1]];
        let qa = reduced_pose(a.q);
        let Some(p) = self.plant else {
            return Some(Motion { qa, dq, kappa: [0.0; 2], margin: 0.0 });
        };
        let dt = p.bounds.dt();
        // r(u) = chord + u(u−1)·ā·dt²/2 with ā = (v_b − v_a)/dt.
        let kappa = [0.5 * dt * (b.qd[0] - a.qd[0]), 0.5 * dt * (b.qd[1] - a.qd[1])];
        let vmax = p.bounds.v_max();
        if !(libm::fabsf(a.qd[0]) <= vmax
            && libm::fabsf(a.qd[1]) <= vmax
            && libm::fabsf(b.qd[0]) <= vmax
            && libm::fabsf(b.qd[1]) <= vmax)
        {
            return None;
        }
        // The largest |q2| the real path may reach: the curve's, plus the tube (first
        // estimated away from the limit; if that reaches the limit, joint 2's tube is the
        // near-limit one).
        let curve_reach = max_f(libm::fabsf(a.q[1]), libm::fabsf(b.q[1])) + 0.25 * libm::fabsf(kappa[1]);
        let far = p.bounds.tube(a.qd, b.qd, f32::NEG_INFINITY);
        let reach = curve_reach + far[1];
        let tube = if reach >= p.bounds.q2_limit() { p.bounds.tube(a.qd, b.qd, reach) } else { far };
        let margin = self.geometry.sweep_bound(tube);
        if !margin.is_finite() {
            return None;
        }
        Some(Motion { qa, dq, kappa, margin })
    }

    /// Certifies that the motion keeps clearance ≥ the requirement, which runs linearly
    /// from `ra` at its start to `rb` at its end (constant when equal), plus the tube's cost:
    /// on a piece, every configuration is within path length L of both ends, so
    /// c ≥ (c_a + c_b − B(L))/2 ≥ max(r_a, r_b) + tube suffices; bisection halves B and
    /// |r_b − r_a|.
    pub(super) fn certify(&self, m: &Motion, ca: f32, ra: f32, cb: f32, rb: f32, checks: &mut u32) -> bool {
        let root = Interval { ua: 0.0, ca, ra, ub: 1.0, cb, rb, depth: 0 };
        if self.jets() {
            return self.certify_jets(m, root, checks);
        }
        // Most motions are settled whole: the root is decided before the bisection stack is
        // set up (filling its slots cost more than the test, a tenth of a full-K step).
        let Some((upper, lower)) = (match self.piece(m, &root, checks) {
            Piece::Certified => return true,
            Piece::Rejected => return false,
            Piece::Split(halves) => halves,
        }) else {
            return false;
        };
        // Depth-first: at most one pending sibling per level, so MAX_DEPTH + 2 slots do.
        let mut stack = [lower; MAX_DEPTH + 2];
        if let Some(slot) = stack.first_mut() {
            *slot = upper;
        }
        let mut n = 2usize;
        while n > 0 {
            n -= 1;
            let Some(&iv) = stack.get(n) else { return false };
            let (upper, lower) = match self.piece(m, &iv, checks) {
                Piece::Certified => continue,
                Piece::Rejected | Piece::Split(None) => return false,
                Piece::Split(Some(halves)) => halves,
            };
            match stack.get_mut(n) {
                Some(slot) => *slot = upper,
                None => return false,
            }
            match stack.get_mut(n + 1) {
                Some(slot) => *slot = lower,
                None => return false,
            }
            n += 2;
        }
        true
    }

    /// One piece of [`certify`](Self::certify)'s bisection: certified by its bound, rejected,
    /// or split at its midpoint (one clearance check, counted; `Split(None)` when the
    /// midpoint itself fails) into its upper and lower halves.
    #[inline(always)]
    pub(super) fn piece(&self, m: &Motion, iv: &Interval, checks: &mut u32) -> Piece {
        let b = self.geometry.sweep_bound(m.length(iv.ua, iv.ub));
        let lower = min_nan(min_nan(iv.ca, iv.cb), 0.5 * (iv.ca + iv.cb - b));
        let req = if iv.ra > iv.rb { iv.ra } else { iv.rb };
        if lower >= req + m.margin_on(iv.ua, iv.ub) {
            return Piece::Certified;
        }
        // Each end only to its own requirement (a thin layer near, a thick one far).
        if !(lower.is_finite() && iv.ca >= iv.ra + m.margin_at(iv.ua) && iv.cb >= iv.rb + m.margin_at(iv.ub))
        {
            return Piece::Rejected;
        }
        if 0.5 * b <= self.sweep.tolerance
            || iv.depth as usize >= MAX_DEPTH
            || *checks >= self.sweep.max_checks
        {
            return Piece::Rejected;
        }
        let um = 0.5 * (iv.ua + iv.ub);
        let qm = m.at(um);
        // Exactly the requirement itself when it is constant (0.5 · (r + r) = r).
        let rm = 0.5 * (iv.ra + iv.rb);
        let cm = self.clearance(qm);
        *checks = checks.saturating_add(1);
        if !(cm >= rm + m.margin_at(um)) {
            return Piece::Split(None);
        }
        let d = iv.depth + 1;
        Piece::Split(Some((
            Interval { ua: um, ca: cm, ra: rm, depth: d, ..*iv },
            Interval { ub: um, cb: cm, rb: rm, depth: d, ..*iv },
        )))
    }

    /// Certifies that every configuration of the joint box `centre ± half` keeps clearance ≥
    /// `req`: on a box, c ≥ c(centre) − B(half); a box short of it is split in two across
    /// the joint that moves the arm more, until certified, or B ≤ tol, or out of budget.
    pub(super) fn certify_box(
        &self,
        centre: [f32; 2],
        c_centre: f32,
        half: [f32; 2],
        req: f32,
        checks: &mut u32,
    ) -> bool {
        #[derive(Clone, Copy)]
        struct Cell {
            q: [f32; 2],
            c: f32,
            half: [f32; 2],
            depth: u8,
        }
        // A box of negative (or NaN) half-widths is malformed: refused, not mirrored (the
        // bound of second order reads the half-widths with their sign).
        if !(half[0].is_finite() && half[1].is_finite() && half[0] >= 0.0 && half[1] >= 0.0) {
            return false;
        }
        // The whole box first, as the loop's first pass decides it, before the stack is set
        // up (see `certify`).
        if !(c_centre >= req) {
            return false;
        }
        if c_centre - self.geometry.sweep_bound(half) >= req {
            return true;
        }
        if self.jets() {
            return self.certify_box_jets(centre, c_centre, half, req, checks);
        }
        // Cells around the reduced pose: their centres keep their low bits (see `motion`).
        let centre = reduced_pose(centre);
        let mut stack = [Cell { q: centre, c: c_centre, half, depth: 0 }; MAX_BOX_DEPTH + 2];
        let mut n = 1usize;
        while n > 0 {
            n -= 1;
            let Some(&cell) = stack.get(n) else { return false };
            let b = self.geometry.sweep_bound(cell.half);
            if !(cell.c >= req) {
                return false;
            }
            if cell.c - b >= req {
                continue;
            }
            if b <= self.sweep.tolerance
                || cell.depth as usize >= MAX_BOX_DEPTH
                || self.sweep.max_checks.saturating_sub(*checks) < 2
            {
                return false;
            }
            let Some((qa, qb, h)) = self.split_cell(cell.q, cell.half) else { return false };
            let (ca, cb) = (self.clearance(qa), self.clearance(qb));
            *checks = checks.saturating_add(2);
            let d = cell.depth + 1;
            match stack.get_mut(n) {
                Some(slot) => *slot = Cell { q: qa, c: ca, half: h, depth: d },
                None => return false,
            }
            match stack.get_mut(n + 1) {
                Some(slot) => *slot = Cell { q: qb, c: cb, half: h, depth: d },
                None => return false,
            }
            n += 2;
        }
        true
    }
}
