//! One deployed step as its sequence: admit the measured state and the scene; monitor the
//! arm against the last prediction and the plant bounds; refuse (the stop, or the brake)
//! when the monitor says so; propose a new plan; otherwise follow the held plan, its
//! remainder re-checked from the measured state or its brake phase, with the rescue (a plan
//! cut short, then the brake) and the brake behind each; the caller records what was
//! returned.

use super::*;
use crate::safety::SweepConfig;

/// What one step works from once the measured state is admitted.
struct Step<'a, M: ?Sized> {
    model: &'a M,
    bounds: ActionBounds,
    /// The admitted measured state.
    state: ArmState,
    plant: PlantBounds,
    /// The brake's gain.
    gain: f32,
    obstacles: &'a [Obstacle],
}

/// What the monitor made of the measured state.
#[derive(Clone, Copy)]
struct Watch {
    error_q: f32,
    error_qd: f32,
    /// Speeds within `v_max`, joint 2 within [`Q2_PRESS`] of its limit.
    in_bounds: bool,
    /// Off the prediction, out of the bounds, or stopping.
    degraded: bool,
}

/// The filters of one step, all on the step's layer and plant bounds.
struct Filters<'o> {
    /// The layer as it is: the brake's stop boxes and the shield.
    check: SafetyFilter<'o>,
    /// A new plan's: (H + 1)·[`RECHECK_MARGIN`] deeper, with the shield when configured.
    plan: SafetyFilter<'o>,
    geometry: ArmGeometry,
    layer: BoundaryLayer,
    sweep: SweepConfig,
    h: usize,
}

/// An action and why; the step adds what the monitor saw and the telemetry.
type Outcome = (Action, Mode);

impl<const H: usize> Supervisor<H> {
    /// The step around a proposer of new plans.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn step_inner<const K: usize, M: Model + ?Sized>(
        &mut self,
        model: &M,
        geometry: ArmGeometry,
        bounds: ActionBounds,
        state: &ArmState,
        task: &Task<'_>,
        ws: &mut Rollouts<K, H>,
        propose: &mut Propose<'_, K, H>,
    ) -> Result<Supervised, StepError> {
        let s = self.admit::<K, M>(model, geometry, bounds, state, task)?;
        let watch = self.monitor(geometry, &s);
        let gain = self.estimator.gain();
        let mut telemetry = Telemetry::default();
        let (action, mode) = self.decide(&s, geometry, &watch, ws, propose, &mut telemetry)?;
        let Watch { error_q, error_qd, degraded, .. } = watch;
        Ok(Supervised { action, mode, degraded, error_q, error_qd, telemetry, gain })
    }

    /// The decision, in the order its cases are tried.
    fn decide<const K: usize, M: Model + ?Sized>(
        &mut self,
        s: &Step<'_, M>,
        geometry: ArmGeometry,
        watch: &Watch,
        ws: &mut Rollouts<K, H>,
        propose: &mut Propose<'_, K, H>,
        tel: &mut Telemetry,
    ) -> Result<Outcome, StepError> {
        if let Some(o) = self.refuse(s, watch) {
            return Ok(o);
        }
        let f = self.filters(s, geometry, watch)?;
        // A new plan, unless the monitor says to trust none.
        let trust_new =
            !(watch.degraded && self.config.monitor.response == Response::KeepBackup && self.has_plan());
        if trust_new && let Some(o) = self.propose_plan(s, &f, ws, propose, tel) {
            return Ok(o);
        }
        // The backup. Without a plan, the brake itself is the backup when the state's stop
        // box is clear (an arm at rest away from the obstacle, say): its brake phase starts.
        if !self.has_plan() && !self.brake_starts(s, &f, tel) {
            return Ok(match self.rescue_plan(trust_new, s, &f, ws, propose, tel) {
                Some(o) => o,
                None => (self.brake(s.model, &s.bounds, &s.state, s.gain), Mode::Brake),
            });
        }
        if self.next < self.plan_len {
            return self.follow_remainder(trust_new, s, &f, ws, propose, tel);
        }
        // The plan's brake phase, unless a cut plan is certified from here.
        Ok(match self.rescue_plan(trust_new, s, &f, ws, propose, tel) {
            Some(o) => o,
            None => self.brake_phase(s, &f, tel),
        })
    }

    /// The measured state and scene admitted (finite, within range, the controller's
    /// geometry), with the plant bounds the certificate needs; counts the step.
    fn admit<'a, const K: usize, M: Model + ?Sized>(
        &mut self,
        model: &'a M,
        geometry: ArmGeometry,
        bounds: ActionBounds,
        state: &ArmState,
        task: &Task<'a>,
    ) -> Result<Step<'a, M>, StepError> {
        if geometry != self.geometry {
            return Err(StepError::Config(ConfigError::GeometryMismatch));
        }
        let none: &[&crate::dynamics::LearnedDynamics<1, 1>] = &[];
        let state = self.sampler.admit::<K, H, _>(model, none, state, task)?;
        let Some(plant) = self.sampler.config().plant else {
            return Err(StepError::Config(DeployError::NoPlantBounds.into()));
        };
        let gain = self.sampler.config().brake_gain;
        self.counts.steps = self.counts.steps.saturating_add(1);
        Ok(Step { model, bounds, state, plant, gain, obstacles: task.obstacles })
    }

    /// The monitor: the measured state against the last prediction, the plant bounds and
    /// the end-effector measurement; starts the stop when the arm is out of the bounds.
    fn monitor<M: ?Sized>(&mut self, geometry: ArmGeometry, s: &Step<'_, M>) -> Watch {
        let (state, plant, cfg) = (&s.state, &s.plant, self.config);
        let (mut error_q, mut error_qd) = (0.0f32, 0.0f32);
        if let Some(e) = self.expected {
            for j in 0..2 {
                let (Some(q), Some(eq), Some(v), Some(ev)) =
                    (state.q.get(j), e.q.get(j), state.qd.get(j), e.qd.get(j))
                else {
                    continue;
                };
                // A prediction that is not a number is off by everything: degraded, never
                // quiet (`max_f` alone would pass over the NaN).
                let nan_inf = |x: f32| if x.is_nan() { f32::INFINITY } else { x };
                error_q = max_f(error_q, nan_inf(libm::fabsf(angle_diff(*q, *eq))));
                error_qd = max_f(error_qd, nan_inf(libm::fabsf(v - ev)));
            }
        }
        let vmax = plant.v_max();
        // Joint 2 pressed farther than Q2_PRESS past its soft limit cannot be (an impact at
        // 36 rad/s presses Reacher's by 0.25 rad): a sensor fault, out of the bounds like a
        // speed above v_max.
        let in_bounds = libm::fabsf(state.qd[0]) <= vmax
            && libm::fabsf(state.qd[1]) <= vmax
            && libm::fabsf(state.q[1]) < plant.q2_limit() + Q2_PRESS;
        // The end-effector measurement: a fingertip off by more than its error and the
        // geometry tolerance is a geometry the certificate does not cover: stop.
        let tip_off = match (cfg.sensing.tip, self.tip.take()) {
            (Some(e), Some(p)) => {
                let k = geometry.fingertip(state.q);
                let d = libm::hypotf(p[0] - k[0], p[1] - k[1]);
                !(d <= e + plant.geometry().tip_bound())
            }
            _ => false,
        };
        if tip_off {
            self.stopping = true;
            self.counts.tip = self.counts.tip.saturating_add(1);
        }
        let monitored = tip_off
            || !(in_bounds && error_q <= cfg.monitor.max_error_q && error_qd <= cfg.monitor.max_error_qd);
        if self.out_of_bounds(monitored, plant.uncertainty()) {
            self.stopping = true;
        }
        let degraded = monitored || self.stopping;
        if degraded {
            self.counts.degraded = self.counts.degraded.saturating_add(1);
        }
        Watch { error_q, error_qd, in_bounds, degraded }
    }

    /// The stop while the arm is out of the bounds; the brake when this state is out of
    /// them or the monitor's response to a degraded step is `Stop`. Either drops the plan.
    fn refuse<M: Model + ?Sized>(&mut self, s: &Step<'_, M>, watch: &Watch) -> Option<Outcome> {
        if self.stopping {
            self.drop_plan();
            let at_rest = libm::fabsf(s.state.qd[0]) < REST_SPEED && libm::fabsf(s.state.qd[1]) < REST_SPEED;
            let action = self.stop_brake(s.model, &s.bounds, &s.state, s.gain);
            return Some((action, Mode::Stop { at_rest }));
        }
        if !watch.in_bounds || (watch.degraded && self.config.monitor.response == Response::Stop) {
            self.drop_plan();
            return Some((self.brake(s.model, &s.bounds, &s.state, s.gain), Mode::Brake));
        }
        None
    }

    /// The step's filters: the layer, widened on a degraded step when the monitor says so.
    fn filters<'o, M: ?Sized>(
        &self,
        s: &Step<'o, M>,
        geometry: ArmGeometry,
        watch: &Watch,
    ) -> Result<Filters<'o>, StepError> {
        let layer = match (watch.degraded, self.config.monitor.response) {
            (true, Response::WidenLayer(w)) => widened(&self.layer, w)?,
            _ => self.layer,
        };
        let sweep = self.sampler.config().sweep;
        let check = SafetyFilter::new(geometry, s.obstacles, layer, sweep)?.with_plant(s.plant, s.gain)?;
        let h = self.sampler.config().horizon;
        // A new plan is certified (H + 1)·RECHECK_MARGIN deeper than the layer and the
        // re-check of its remainder k steps later (H + 1 − k)·RECHECK_MARGIN deeper: each
        // re-check then asks a little less than the check before it, so a state whose last
        // bits differ from the prediction (an angle reduced, a sum rounded another way) does
        // not fail it.
        let plan = SafetyFilter::new(geometry, s.obstacles, layer, sweep)?
            .with_plant(s.plant, s.gain)?
            .with_margin(RECHECK_MARGIN * (h as f32 + 1.0))?
            .with_shield(self.config.shield);
        Ok(Filters { check, plan, geometry, layer, sweep, h })
    }

    /// A new plan from the proposer, held when it is certified (and, with the shield, its
    /// first action admitted).
    fn propose_plan<const K: usize, M: ?Sized>(
        &mut self,
        s: &Step<'_, M>,
        f: &Filters<'_>,
        ws: &mut Rollouts<K, H>,
        propose: &mut Propose<'_, K, H>,
        tel: &mut Telemetry,
    ) -> Option<Outcome> {
        let (t, found) = propose(&f.plan, &s.state, ws, None);
        *tel = t;
        if tel.budget_spent {
            self.counts.deadline = self.counts.deadline.saturating_add(1);
        }
        let (action, chosen, j) = found?;
        let action = s.bounds.clip(action);
        let admitted = self.shield(&f.check, &s.state, &action, &mut tel.sweep_checks);
        if admitted != Some(false) && self.take_plan(ws, j, f.h, s.obstacles) {
            return Some((action, Mode::NewPlan(chosen)));
        }
        if admitted == Some(false) {
            self.counts.shielded = self.counts.shielded.saturating_add(1);
        }
        None
    }

    /// Without a plan: when the brake holds from here, its brake phase starts (a plan of no
    /// actions left, the state's own stop box certified against this scene).
    fn brake_starts<M: ?Sized>(&mut self, s: &Step<'_, M>, f: &Filters<'_>, tel: &mut Telemetry) -> bool {
        let now = stop_box(&s.plant, s.gain, &s.state);
        if !self.brake_holds(&f.check, &s.state, &now, s.obstacles, &mut tel.sweep_checks) {
            return false;
        }
        self.plan_len = 1;
        self.next = 1;
        self.stop = now;
        self.scene = Scene::of(s.obstacles);
        true
    }

    /// The held plan's next action, corrected toward the last prediction and re-checked
    /// from the measured state with the rest of the remainder; when the re-check fails, the
    /// brake (when it holds from here), else the rescue, else the remainder uncertified.
    fn follow_remainder<const K: usize, M: Model + ?Sized>(
        &mut self,
        trust_new: bool,
        s: &Step<'_, M>,
        f: &Filters<'_>,
        ws: &mut Rollouts<K, H>,
        propose: &mut Propose<'_, K, H>,
        tel: &mut Telemetry,
    ) -> Result<Outcome, StepError> {
        let (model, bounds, state, plant, gain) = (s.model, s.bounds, s.state, s.plant, s.gain);
        let (next, len) = (self.next as usize, self.plan_len as usize);
        // The remainder's next action, corrected toward the state the last step predicted
        // (the ancillary feedback of tube MPC): the velocity error cancelled and the angle
        // error steered back over one period, through the nominal T times the adapted
        // gain (1 without adaptation). Zero when the arm followed the prediction, so under
        // plant = model this is the plan's own action, bit for bit.
        let mut first = self.plan.get(next).copied().unwrap_or([0.0; 2]);
        if let Some(e) = self.expected.filter(|e| e.q != state.q || e.qd != state.qd) {
            let (t, dt, g) = (plant.torque_accel(), plant.dt(), self.estimator.gain());
            for j in 0..2 {
                let (Some(a), Some(&tj), Some(&gj), Some(&q), Some(&eq), Some(&v), Some(&ev)) = (
                    first.get_mut(j),
                    t.get(j),
                    g.get(j),
                    state.q.get(j),
                    e.q.get(j),
                    state.qd.get(j),
                    e.qd.get(j),
                ) else {
                    continue;
                };
                *a -= (angle_diff(q, eq) / dt + (v - ev)) / (gj * tj * dt);
            }
            first = bounds.clip(first);
        }
        // Re-check the shifted remainder from the measured state.
        let mut states = [ArmState::default(); H];
        let mut cur = state;
        let n = len - next;
        let acts = core::iter::once(&first).chain(self.plan.iter().skip(next + 1));
        for (dst, a) in states.iter_mut().zip(acts).take(n) {
            cur = model.predict(&cur, a);
            *dst = cur;
        }
        let recheck = SafetyFilter::new(f.geometry, s.obstacles, f.layer, f.sweep)?
            .with_plant(plant, gain)?
            .with_margin(RECHECK_MARGIN * (f.h + 1 - next) as f32)?;
        let mut v = recheck.check(&state, states.iter().take(n));
        tel.sweep_checks = tel.sweep_checks.saturating_add(v.sweep_checks);
        let first = bounds.clip(first);
        if v.safe && self.shield(&f.check, &state, &first, &mut tel.sweep_checks) == Some(false) {
            self.counts.shielded = self.counts.shielded.saturating_add(1);
            v.safe = false;
        }
        if !v.safe {
            // The remainder no longer holds (the arm left the plan: a mismatch, a joint
            // limit the model did not foresee), or its next action is not admitted for
            // every arm within the bounds. The brake is the certified choice when the
            // measured state's own stop box is clear (with the shield: when the brake is
            // covered by the last certified step's check, or admitted itself): its brake
            // phase starts now.
            let now = stop_box(&plant, gain, &state);
            if self.brake_holds(&f.check, &state, &now, s.obstacles, &mut tel.sweep_checks) {
                self.next = self.plan_len;
                self.stop = now;
                self.scene = Scene::of(s.obstacles);
                self.counts.backup = self.counts.backup.saturating_add(1);
                let action = brake(&state, gain, &bounds);
                self.expected = Some(model.predict(&state, &action));
                return Ok((action, Mode::Backup { remaining: 0, braking: true, certified: true }));
            }
            // Neither: a plan cut short with the brake after it, certified from here,
            // before the uncertified remainder.
            if let Some(o) = self.rescue_plan(trust_new, s, f, ws, propose, tel) {
                return Ok(o);
            }
        }
        let action = first;
        self.next += 1;
        self.expected = states.first().copied();
        if v.safe {
            self.stop = v.stop;
            self.scene = Scene::of(s.obstacles);
            self.counts.backup = self.counts.backup.saturating_add(1);
        } else {
            self.counts.backup_uncertified = self.counts.backup_uncertified.saturating_add(1);
        }
        let mode = Mode::Backup { remaining: (len - next - 1) as u8, braking: false, certified: v.safe };
        Ok((action, mode))
    }

    /// The held plan's brake phase: certified while the measured state's stop box is inside
    /// the certified one against the same obstacles, or clear itself.
    fn brake_phase<M: Model + ?Sized>(
        &mut self,
        s: &Step<'_, M>,
        f: &Filters<'_>,
        tel: &mut Telemetry,
    ) -> Outcome {
        let (model, bounds, state, plant, gain) = (s.model, s.bounds, s.state, s.plant, s.gain);
        let now = stop_box(&plant, gain, &state);
        // Inside the certified box: that box's certificate still covers the brake (it is
        // kept, not replaced, so the rounding allowance does not accumulate), as long as the
        // obstacles are those it was certified against. Otherwise the state's own box,
        // certified afresh against the current obstacles, replaces it.
        let same_scene = self.scene.matches(s.obstacles);
        let certified = if self.config.shield {
            self.brake_holds(&f.check, &state, &now, s.obstacles, &mut tel.sweep_checks)
        } else {
            (same_scene && now.inside(&self.stop, CONTAIN_TOL)) || {
                let fresh = f.check.box_is_clear(&now, &mut tel.sweep_checks);
                if fresh {
                    self.stop = now;
                    self.scene = Scene::of(s.obstacles);
                }
                fresh
            }
        };
        if certified {
            self.counts.backup = self.counts.backup.saturating_add(1);
        } else {
            self.counts.backup_uncertified = self.counts.backup_uncertified.saturating_add(1);
        }
        let action = brake(&state, gain, &bounds);
        self.expected = Some(model.predict(&state, &action));
        (action, Mode::Backup { remaining: 0, braking: true, certified })
    }

    /// The rescue (`DeployConfig::rescue`), when new plans are trusted: a round of plans that
    /// may be cut short, held as the plan when one is certified.
    fn rescue_plan<const K: usize, M: ?Sized>(
        &mut self,
        trust_new: bool,
        s: &Step<'_, M>,
        f: &Filters<'_>,
        ws: &mut Rollouts<K, H>,
        propose: &mut Propose<'_, K, H>,
        tel: &mut Telemetry,
    ) -> Option<Outcome> {
        // What the step's budget has left (at least the half `plan_budget` kept back).
        let left = self.config.budget.saturating_sub(tel.candidates) / LAZY_CHUNK as u32 * LAZY_CHUNK as u32;
        if !trust_new || self.rescue.is_none() || left == 0 {
            return None;
        }
        let (t, found) = propose(&f.plan, &s.state, ws, Some(left));
        tel.candidates = tel.candidates.saturating_add(t.candidates);
        tel.rejected = tel.rejected.saturating_add(t.rejected);
        tel.rounds = tel.rounds.saturating_add(t.rounds);
        tel.sweep_checks = tel.sweep_checks.saturating_add(t.sweep_checks);
        tel.best_min_clearance = max_f(tel.best_min_clearance, t.best_min_clearance);
        if t.budget_spent {
            tel.budget_spent = true;
            self.counts.deadline = self.counts.deadline.saturating_add(1);
        }
        let (action, chosen, j) = found?;
        let action = s.bounds.clip(action);
        let admitted = self.shield(&f.plan, &s.state, &action, &mut tel.sweep_checks);
        if admitted == Some(false) {
            self.counts.shielded = self.counts.shielded.saturating_add(1);
            return None;
        }
        if !self.take_plan(ws, j, f.h, f.plan.obstacles()) {
            return None;
        }
        self.counts.rescued = self.counts.rescued.saturating_add(1);
        Some((action, Mode::NewPlan(chosen)))
    }

    /// Holds candidate `j` of `ws` as the plan (its actions, length, stop box and first
    /// predicted state); false when the workspace has no such certified candidate.
    fn take_plan<const K: usize>(
        &mut self,
        ws: &Rollouts<K, H>,
        j: usize,
        h: usize,
        obstacles: &[Obstacle],
    ) -> bool {
        // H, or with the brake tail the certified prefix (then the brake).
        let len = ws.len.get(j).map_or(0, |l| (*l as usize).min(h));
        let first = ws.states.first().and_then(|row| row.get(j)).copied();
        let stop = ws.stop.get(j).copied();
        let (true, Some(first), Some(stop)) = (len >= 1, first, stop) else { return false };
        for (t, dst) in self.plan.iter_mut().enumerate().take(h) {
            *dst = ws.actions.get(t).and_then(|row| row.get(j)).copied().unwrap_or([0.0; 2]);
        }
        self.plan_len = len as u8;
        self.next = 1;
        self.stop = stop;
        self.scene = Scene::of(obstacles);
        self.expected = Some(first);
        self.counts.new_plan = self.counts.new_plan.saturating_add(1);
        true
    }

    /// The plant-set shield's verdict on `action` from `state` (`DeployConfig::shield`):
    /// `None` when the shield is off.
    fn shield(
        &self,
        filter: &SafetyFilter<'_>,
        state: &ArmState,
        action: &Action,
        checks: &mut u32,
    ) -> Option<bool> {
        self.config.shield.then(|| filter.admits_brake_tube(state, Law::Held(*action), checks))
    }

    /// Whether the brake from `state` is certified. Without the shield: its stop box `now`
    /// is clear of the layer (the model's certificate). With it: the last step returned a
    /// certified action against these obstacles, whose check covered the brake after it
    /// for every arm within the bounds (the brake has been applied since, or this is the
    /// step after it), or the brake is admitted from here.
    fn brake_holds(
        &mut self,
        filter: &SafetyFilter<'_>,
        state: &ArmState,
        now: &StopBox,
        obstacles: &[Obstacle],
        checks: &mut u32,
    ) -> bool {
        if !self.config.shield {
            return filter.box_is_clear(now, checks);
        }
        let gain = self.sampler.config().brake_gain;
        (self.chain && self.scene.matches(obstacles))
            || filter.admits_brake_tube(state, Law::Brake(gain), checks)
    }

    fn brake<M: Model + ?Sized>(
        &mut self,
        model: &M,
        bounds: &ActionBounds,
        state: &ArmState,
        gain: f32,
    ) -> Action {
        self.counts.brake = self.counts.brake.saturating_add(1);
        let action = brake(state, gain, bounds);
        self.expected = Some(model.predict(state, &action));
        action
    }
}
