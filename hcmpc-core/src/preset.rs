//! The deployed configurations, each defined once: what the firmware runs, what stage 3's
//! selection judges its iterates by and what `hcmpc-train evaluate --deploy NAME` measures
//! are built from the same `const` [`Preset`], so the mode that is measured is the mode
//! that ships.
//!
//! A preset names every setting of the [`Supervisor`](crate::supervisor::Supervisor): K, H,
//! δ, the deployment Σ, the brake gain, the candidate and check budgets, the sweep, the
//! plant bounds, the monitor (with its out-of-bounds stop), the sensing error, adaptation
//! and rescue, and the arithmetic both networks run in. Fields the deployed mode decides
//! itself are written as it sets them (ρ = 0, lazy evaluation, the resampling rounds the
//! budget pays for), so that the preset reads as what runs.
//!
//! | preset | networks | K | budget | sweep | checks per step | what for |
//! |---|---|---|---|---|---|---|
//! | [`REACHER_F32`] (`reacher-f32`, [`SHIPPED`]) | f32 | 128 | 64 | first order, 32 per candidate | per candidate | the firmware's control loop |
//! | [`REACHER_I16_ROUND`] (`reacher-i16-round`) | int16 | 128 | 128 | second order | 160 shared | one whole round of K per period on a Cortex-M7 |
//!
//! Both adapt the model's gain online and stop the arm out of the plant bounds; neither has
//! the rescue.

use crate::planner::{Evaluation, SafeSamplerConfig};
use crate::plant::{GeometryTolerance, PlantBounds};
use crate::policy::PolicyStd;
use crate::safety::{BoundaryLayer, SweepConfig};
use crate::supervisor::{DeployConfig, MonitorConfig, SensingError};

/// The arithmetic of a preset's networks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Precision {
    /// f32 networks ([`crate::mlp`]).
    F32,
    /// Both networks in int16 fixed point ([`crate::qdynamics`], [`crate::qpolicy`]).
    I16,
}

/// One deployed configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Preset {
    /// Its name (`evaluate --deploy NAME`, the firmware's lines).
    pub name: &'static str,
    /// What the networks run in.
    pub precision: Precision,
    /// Every setting of the deployed mode.
    pub config: DeployConfig,
}

/// δ of the Reacher presets, m.
pub const REACHER_DELTA: f32 = 0.003;
/// The deployment Σ of the Reacher presets: the pipeline's `policy.deploy_std`, what the
/// exported controller carries.
pub const REACHER_STD: [f32; 2] = [0.2, 0.2];

#[allow(clippy::panic)] // evaluated at compile time: a refused value fails the build
const fn checked<T: Copy>(r: Result<T, crate::error::ConfigError>) -> T {
    match r {
        Ok(v) => v,
        Err(_) => panic!("a preset's value is refused"),
    }
}

/// The deployed mode in f32 on MuJoCo's Reacher (the embedded profile's K = 128, H = 10,
/// δ = 3 mm): the policy mean first, then lazy chunks of 32 samples, at most 64 candidates
/// per step, each with at most 32 extra filter checks (first order), the certified backup
/// plan, Reacher's plant bounds with their geometry tolerance (±1 mm links and radius, ±2 mm
/// obstacles: the layer widened by 2 mm) and monitor (with the stop out of the bounds), exact
/// sensing, online gain adaptation, no rescue, the plant-set shield off.
///
/// Adaptation is what keeps most arms inside the bounds clear: on 20 trained runs at the
/// edges of the bounds (`docs/results/2026-12-25-plant-set.md`) it leaves 84 violating steps
/// in 26 000 episodes on four of 26 arm-scenario cells, where without it the slow arms
/// (gear ×0.76) collide instead (38-98 steps per arm). The rescue added nothing measurable
/// and would halve the candidates of a new plan within the 64. The shield (0 violations on
/// every arm within the bounds) costs the trained policies most of their success.
pub const REACHER_F32: Preset = Preset {
    name: "reacher-f32",
    precision: Precision::F32,
    config: DeployConfig {
        sampler: SafeSamplerConfig {
            candidates: 128,
            horizon: 10,
            resample_rounds: 0,
            layer: checked(BoundaryLayer::new(REACHER_DELTA)),
            sweep: SweepConfig::DEPLOYED,
            std: checked(PolicyStd::new(REACHER_STD)),
            rho: 0.0,
            brake_gain: 0.25,
            evaluation: Evaluation::Lazy,
            plant: Some(PlantBounds::REACHER.with_geometry(GeometryTolerance::REACHER)),
            brake_tail: false,
        },
        budget: 64,
        monitor: MonitorConfig::REACHER,
        sensing: SensingError::NONE,
        adapt: true,
        rescue: None,
        check_budget: u32::MAX,
        shield: false,
    },
};

/// The step-wide check budget of [`REACHER_I16_ROUND`]: extra filter checks the step's
/// candidates spend together. Measured on the Cortex-M7 (`examples/firmware`, bin `fixed`):
/// a round of 128 int16 candidates, the probe of the mean and the held plan's re-check
/// included, costs up to about 9.42 M instructions before its filter checks, a check of the
/// bound of second order a few hundred more; with 160 the worst steps of both deployed
/// loops stay within the 9.6 M of a 50 Hz period at 480 MHz.
pub const ROUND_CHECK_BUDGET: u32 = 160;

/// One whole round of K = 128 candidates per step with both networks in int16, as a
/// Cortex-M7 at 480 MHz runs it within a 50 Hz period: [`REACHER_F32`] with a budget of K,
/// the filter's bound of second order and [`ROUND_CHECK_BUDGET`] checks per step.
pub const REACHER_I16_ROUND: Preset = Preset {
    name: "reacher-i16-round",
    precision: Precision::I16,
    config: DeployConfig {
        sampler: SafeSamplerConfig { sweep: SweepConfig::ROUND, ..REACHER_F32.config.sampler },
        budget: 128,
        check_budget: ROUND_CHECK_BUDGET,
        ..REACHER_F32.config
    },
};

/// The preset the firmware's control loop ships.
pub const SHIPPED: Preset = REACHER_F32;

/// Every preset, by name.
pub const PRESETS: [Preset; 2] = [REACHER_F32, REACHER_I16_ROUND];

/// The preset called `name`.
pub fn by_name(name: &str) -> Option<&'static Preset> {
    PRESETS.iter().find(|p| p.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::supervisor::Supervisor;

    #[test]
    fn every_preset_is_accepted_and_runs_as_written() {
        for p in &PRESETS {
            let sup = Supervisor::<10>::with_geometry(p.config, crate::arm::ArmGeometry::REACHER)
                .unwrap_or_else(|e| panic!("{}: {e:?}", p.name));
            assert_eq!(*sup.config(), p.config);
            assert_eq!(by_name(p.name), Some(p));
            // What the deployed mode would set itself, the preset already says.
            assert_eq!(p.config.sampler.rho, 0.0);
            assert_eq!(p.config.sampler.evaluation, Evaluation::Lazy);
            assert!(p.config.sampler.plant.is_some());
        }
        assert_eq!(by_name("reacher"), None);
        assert_eq!(SHIPPED, REACHER_F32);
    }
}
