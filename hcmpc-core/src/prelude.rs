//! What firmware needs for the deployed mode, in one `use`:
//!
//! ```
//! use hcmpc_core::prelude::*;
//! # fn main() -> Result<(), Error> {
//! # let mut controller = Box::new(EmbeddedController::ZERO);
//! # controller.geometry = ArmGeometry::REACHER;
//! # controller.dt = 0.02;
//! # controller.policy.obs = hcmpc_core::policy::ObservationKind::Reacher13;
//! let mut supervisor = Supervisor::<10>::new(SHIPPED.config, &controller, 1)?;  // once
//! let mut workspace = Box::new(Rollouts::<128, 10>::ZERO);
//! let obstacles = [Obstacle::new([0.1, 0.1], 0.02)?];
//! let task = Task { goal: [0.0, 0.18], obstacles: &obstacles };
//! let state = ArmState::from_array([-1.0, 0.5, 0.0, 0.0]);
//! let decided = supervisor.step(&controller, &state, &task, &mut workspace)?;  // every period
//! assert!(decided.action.iter().all(|a| (-1.0..=1.0).contains(a)));
//! supervisor.reset();                                                           // new episode
//! # Ok(())
//! # }
//! ```

pub use crate::arm::{Action, ActionBounds, ArmGeometry, ArmState, Obstacle, Task};
pub use crate::blob::{BlobError, BlobView};
pub use crate::controller::{Controller, EmbeddedController};
pub use crate::error::{ConfigError, DeployError, Error, StepError};
pub use crate::planner::{Rollouts, brake};
pub use crate::plant::PlantBounds;
pub use crate::policy::PolicyStd;
pub use crate::preset::{Preset, SHIPPED};
pub use crate::safety::BoundaryLayer;
pub use crate::supervisor::{DeployConfig, Mode, Supervised, Supervisor, actuation_state};

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::ObservationKind;
    use crate::zeroable::boxed;

    /// A controller as a loaded blob leaves it: Reacher's arm and period, zero weights.
    fn loaded() -> alloc::boxed::Box<EmbeddedController> {
        let mut c = boxed::<EmbeddedController>();
        c.geometry = ArmGeometry::REACHER;
        c.dt = 0.02;
        c.policy.obs = ObservationKind::Reacher13;
        c.policy_std = [1.0; 2];
        c.bounds = ActionBounds::UNIT;
        c
    }

    fn refused(config: DeployConfig, c: &EmbeddedController) -> Option<ConfigError> {
        Supervisor::<10>::new(config, c, 1).err()
    }

    #[test]
    fn new_says_which_condition_failed() {
        let c = loaded();
        assert_eq!(refused(SHIPPED.config, &c), None);
        let mut other_period = loaded();
        other_period.dt = 0.01;
        assert_eq!(refused(SHIPPED.config, &other_period), Some(DeployError::Period.into()));
        let mut no_arm = loaded();
        no_arm.geometry = boxed::<EmbeddedController>().geometry;
        assert_eq!(refused(SHIPPED.config, &no_arm), Some(ConfigError::Geometry));
        let mut cfg = SHIPPED.config;
        cfg.sampler.plant = None;
        assert_eq!(refused(cfg, &c), Some(DeployError::NoPlantBounds.into()));
        for (rho, rounds, evaluation) in [
            (0.1, 0, crate::planner::Evaluation::Lazy),
            (0.0, 2, crate::planner::Evaluation::Lazy),
            (0.0, 0, crate::planner::Evaluation::Full),
        ] {
            let mut cfg = SHIPPED.config;
            cfg.sampler.rho = rho;
            cfg.sampler.resample_rounds = rounds;
            cfg.sampler.evaluation = evaluation;
            assert_eq!(refused(cfg, &c), Some(DeployError::SamplerSettings.into()));
        }
        let mut cfg = SHIPPED.config;
        cfg.budget = 48;
        assert_eq!(refused(cfg, &c), Some(DeployError::Budget.into()));
        cfg = SHIPPED.config;
        cfg.sampler.horizon = 11;
        assert_eq!(refused(cfg, &c), Some(DeployError::Horizon.into()));
        cfg = SHIPPED.config;
        cfg.monitor.max_error_q = f32::NAN;
        assert_eq!(refused(cfg, &c), Some(DeployError::Monitor.into()));
        cfg = SHIPPED.config;
        cfg.monitor.out_of_bounds.window = 0;
        assert_eq!(refused(cfg, &c), Some(DeployError::OutOfBoundsRule.into()));
        cfg = SHIPPED.config;
        cfg.sensing.obstacle = 1.0;
        assert_eq!(refused(cfg, &c), Some(DeployError::Sensing.into()));
    }

    #[test]
    fn a_controller_of_another_arm_is_refused_at_the_step() {
        let c = loaded();
        let mut sup = Supervisor::<10>::new(SHIPPED.config, &c, 1).unwrap();
        let mut other = loaded();
        other.geometry = ArmGeometry::new(0.1, 0.12, 0.01).unwrap();
        let mut ws = boxed::<Rollouts<128, 10>>();
        let task = Task { goal: [0.0, 0.18], obstacles: &[] };
        let state = ArmState::from_array([0.0; 4]);
        assert_eq!(
            sup.step(&other, &state, &task, &mut ws).err(),
            Some(StepError::Config(ConfigError::GeometryMismatch))
        );
    }

    #[test]
    fn deploy_config_new_is_the_shipped_one_for_another_arm() {
        let (plant, layer, std) = (
            SHIPPED.config.sampler.plant.unwrap(),
            BoundaryLayer::new(0.005).unwrap(),
            PolicyStd::new([0.3, 0.4]).unwrap(),
        );
        let cfg = DeployConfig::new(plant, layer, std);
        let mut expected = SHIPPED.config;
        expected.sampler.layer = layer;
        expected.sampler.std = std;
        assert_eq!(cfg, expected);
        let shipped = SHIPPED.config.sampler;
        assert_eq!(DeployConfig::new(plant, shipped.layer, shipped.std), SHIPPED.config);
    }

    #[test]
    fn storage_no_blob_was_loaded_into_is_refused() {
        let mut storage = alloc::boxed::Box::new(EmbeddedController::ZERO);
        assert_eq!(refused(SHIPPED.config, &storage), Some(ConfigError::ObservationSize));
        storage.policy.obs = ObservationKind::Reacher13;
        assert_eq!(refused(SHIPPED.config, &storage), None);
    }

    #[test]
    fn a_controller_of_another_period_is_refused_at_the_step() {
        let c = loaded();
        let mut sup = Supervisor::<10>::new(SHIPPED.config, &c, 1).unwrap();
        let mut other = loaded();
        other.dt = 0.01;
        let mut ws = boxed::<Rollouts<128, 10>>();
        let task = Task { goal: [0.0, 0.18], obstacles: &[] };
        let state = ArmState::from_array([0.0; 4]);
        assert_eq!(
            sup.step(&other, &state, &task, &mut ws).err(),
            Some(StepError::Config(DeployError::Period.into()))
        );
        assert!(sup.step(&c, &state, &task, &mut ws).is_ok());
    }

    #[test]
    fn a_shrinking_layer_is_refused() {
        let mut cfg = SHIPPED.config;
        cfg.sampler.layer = BoundaryLayer::per_step(&[0.004, 0.003]).unwrap();
        assert_eq!(refused(cfg, &loaded()), Some(DeployError::LayerSchedule.into()));
        cfg.sampler.layer = BoundaryLayer::per_step(&[0.003, 0.004]).unwrap();
        assert_eq!(refused(cfg, &loaded()), None);
    }
}
