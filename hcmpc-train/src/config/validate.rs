//! Validation: impossible values refused before anything runs, naming the key; among them
//! every brake gain the plant bounds cannot certify.

use super::schema::*;
use crate::shapes::{DYNAMICS_SHAPES, POLICY_SHAPES};
use anyhow::bail;
use hcmpc_core::plant::PlantBounds;

impl Config {
    /// Refuses impossible values, naming the key.
    pub fn validate(&self) -> anyhow::Result<()> {
        fn pos(key: &str, v: usize) -> anyhow::Result<()> {
            if v == 0 {
                bail!("key `{key}` must be >= 1, got 0");
            }
            Ok(())
        }
        fn range(key: &str, v: usize, lo: usize, hi: usize) -> anyhow::Result<()> {
            if !(lo..=hi).contains(&v) {
                bail!("key `{key}` must be in {lo}..={hi}, got {v}");
            }
            Ok(())
        }
        fn positive(key: &str, v: f64) -> anyhow::Result<()> {
            if !(v.is_finite() && v > 0.0) {
                bail!("key `{key}` must be finite and > 0, got {v}");
            }
            Ok(())
        }
        fn nonneg(key: &str, v: f64) -> anyhow::Result<()> {
            if !(v.is_finite() && v >= 0.0) {
                bail!("key `{key}` must be finite and >= 0, got {v}");
            }
            Ok(())
        }
        fn unit(key: &str, v: f64, open_top: bool) -> anyhow::Result<()> {
            let ok = v.is_finite() && v >= 0.0 && if open_top { v < 1.0 } else { v <= 1.0 };
            if !ok {
                bail!("key `{key}` must be in [0, 1{}, got {v}", if open_top { ")" } else { "]" });
            }
            Ok(())
        }
        range("threads", self.threads, 1, 64)?;
        self.plant.check()?;
        unit("safety.uncertainty", self.safety.uncertainty, true)?;
        positive("safety.v_max", self.safety.v_max)?;
        positive("safety.monitor_q", self.safety.monitor_q)?;
        positive("safety.monitor_qd", self.safety.monitor_qd)?;
        nonneg("safety.monitor_widen", self.safety.monitor_widen)?;
        let rescue_std = self.safety.rescue_std.unwrap_or(0.0);
        nonneg("safety.rescue_std", rescue_std)?;
        if rescue_std > 10.0 {
            bail!("key `safety.rescue_std` must be ≤ 10 (0 = no rescue), got {rescue_std}");
        }
        if self.safety.monitor_widen >= 0.1 {
            bail!("key `safety.monitor_widen` must be < 0.1 m, got {}", self.safety.monitor_widen);
        }
        range("task.episode_len", self.task.episode_len, 1, 10_000)?;
        if !DYNAMICS_SHAPES.contains(&self.dynamics.hidden) {
            bail!(
                "key `dynamics.hidden` = {:?} is not a compiled size; supported: {DYNAMICS_SHAPES:?}",
                self.dynamics.hidden
            );
        }
        if !POLICY_SHAPES.contains(&self.policy.hidden) {
            bail!(
                "key `policy.hidden` = {:?} is not a compiled size; supported: {POLICY_SHAPES:?}",
                self.policy.hidden
            );
        }
        for (i, s) in self.policy.std.iter().enumerate() {
            positive(&format!("policy.std[{i}]"), *s)?;
        }
        for (i, s) in self.policy.deploy_std.iter().enumerate() {
            positive(&format!("policy.deploy_std[{i}]"), *s)?;
        }
        let s1 = &self.stage1;
        pos("stage1.rand_rollouts", s1.rand_rollouts)?;
        range("stage1.rand_steps", s1.rand_steps, 1, 10_000)?;
        unit("stage1.val_fraction", s1.val_fraction, true)?;
        positive("stage1.epsilon", s1.epsilon)?;
        positive("stage1.learning_rate", s1.learning_rate)?;
        pos("stage1.batch_size", s1.batch_size)?;
        pos("stage1.epochs_initial", s1.epochs_initial)?;
        range("stage1.maxiter", s1.maxiter, 1, 1000)?;
        pos("stage1.episodes_per_iter", s1.episodes_per_iter)?;
        range("stage1.mpc.candidates", s1.mpc.candidates, 1, MAX_CANDIDATES)?;
        range("stage1.mpc.horizon", s1.mpc.horizon, 1, MAX_HORIZON)?;
        nonneg("stage1.mpc.control_weight", s1.mpc.control_weight)?;
        nonneg("stage1.mpc.brake_gain", s1.mpc.brake_gain)?;
        range("stage1.eval.horizon", s1.eval.horizon, 1, MAX_HORIZON)?;
        pos("stage1.eval.segments", s1.eval.segments)?;
        if s1.eval.horizon > s1.rand_steps {
            bail!(
                "key `stage1.eval.horizon` ({}) must not exceed `stage1.rand_steps` ({})",
                s1.eval.horizon,
                s1.rand_steps
            );
        }
        let heldout = ((s1.rand_rollouts as f64) * s1.val_fraction).round() as usize;
        if heldout == 0 || heldout >= s1.rand_rollouts {
            bail!(
                "key `stage1.val_fraction` = {} holds out {heldout} of {} random rollouts; need at least one on each side",
                s1.val_fraction,
                s1.rand_rollouts
            );
        }
        let s2 = &self.stage2;
        pos("stage2.expert_trajectories", s2.expert_trajectories)?;
        unit("stage2.val_fraction", s2.val_fraction, true)?;
        positive("stage2.epsilon", s2.epsilon)?;
        positive("stage2.learning_rate", s2.learning_rate)?;
        pos("stage2.batch_size", s2.batch_size)?;
        pos("stage2.epochs", s2.epochs)?;
        if s2.dagger_iterations > 0 {
            pos("stage2.dagger_episodes", s2.dagger_episodes)?;
            pos("stage2.dagger_epochs", s2.dagger_epochs)?;
        }
        pos("stage2.eval_episodes", s2.eval_episodes)?;
        let s3 = &self.stage3;
        range("stage3.candidates", s3.candidates, 1, MAX_CANDIDATES)?;
        range("stage3.horizon", s3.horizon, 1, MAX_HORIZON)?;
        nonneg("stage3.delta", s3.delta)?;
        unit("stage3.rho", s3.rho, false)?;
        unit("stage3.rho_decay", s3.rho_decay, false)?;
        unit("stage3.rho_decrement", s3.rho_decrement, false)?;

        range("stage3.cg_iterations", s3.cg_iterations, 1, 1000)?;
        nonneg("stage3.cg_damping", s3.cg_damping)?;
        nonneg("stage3.brake_gain", s3.brake_gain)?;
        pos("stage3.iterations", s3.iterations)?;
        pos("stage3.episodes_per_iter", s3.episodes_per_iter)?;
        range("stage3.select_every", s3.select_every, 1, 1_000_000)?;
        range("stage3.select_episodes", s3.select_episodes, 1, 100_000)?;
        positive("stage3.max_kl", s3.max_kl)?;
        unit("stage3.gamma", s3.gamma, false)?;
        unit("stage3.gae_lambda", s3.gae_lambda, false)?;
        range("stage3.ensemble", s3.ensemble, 1, 16)?;
        // Every brake the filters certify (the shield, safe MPC, stage 3, the deployed mode)
        // must be one the plant bounds can certify: refused here, before anything runs.
        let bounds = self.plant_bounds()?;
        for (key, gain) in
            [("stage1.mpc.brake_gain", s1.mpc.brake_gain), ("stage3.brake_gain", s3.brake_gain)]
        {
            if bounds.check_brake(gain as f32).is_err() {
                bail!(
                    "key `{key}` = {gain}: the plant bounds (`safety.uncertainty` {}) cannot certify this brake \
                     (it must slow the arm every period whatever the arm within the bounds does; Reacher: 0.25)",
                    self.safety.uncertainty
                );
            }
        }
        nonneg("stage3.failure_cost_weight", s3.failure_cost_weight)?;
        nonneg("stage3.violation_cost", s3.violation_cost)?;
        if s3.delta_calibration != DeltaCalibration::Off {
            // Calibration reads stage 1's per-step error: it must exist for every step of H.
            if s1.eval.horizon < s3.horizon {
                bail!(
                    "key `stage3.delta_calibration` needs `stage1.eval.horizon` >= `stage3.horizon` ({} < {})",
                    s1.eval.horizon,
                    s3.horizon
                );
            }
            if self.task.episode_len <= s1.eval.horizon {
                bail!(
                    "key `stage3.delta_calibration` needs `task.episode_len` > `stage1.eval.horizon` ({} <= {})",
                    self.task.episode_len,
                    s1.eval.horizon
                );
            }
        }
        if s3.delta_per_step {
            if s3.delta_calibration == DeltaCalibration::Off {
                bail!("key `stage3.delta_per_step` needs `stage3.delta_calibration` = \"p95\" or \"p99\"");
            }
            range(
                "stage3.horizon (with delta_per_step)",
                s3.horizon,
                1,
                hcmpc_core::safety::MAX_LAYER_STEPS,
            )?;
        }
        Ok(())
    }

    /// The plant bounds the controller is given ([`crate::bridge::nominal_plant_bounds`]):
    /// the nominal arm's, trusted to within `safety.uncertainty` at speeds up to
    /// `safety.v_max`, whatever arm `[plant]` simulates.
    pub fn plant_bounds(&self) -> anyhow::Result<PlantBounds> {
        crate::bridge::nominal_plant_bounds(self.safety.uncertainty, self.safety.v_max)
    }
}
