//! Desktop training for hcmpc (std): the planar arm simulator, the constrained reaching task
//! and the training pipeline of the thesis, from the learned model to the controller the
//! firmware embeds. Modules by job, each importing only those listed before it (the import
//! graph between them is acyclic: `scripts/module_cycles.py`):
//!
//! * [`rng`], [`shapes`]: seeded randomness; the network shapes the core's const-generic types
//!   are compiled at;
//! * [`sim`]: the arm (Reacher-v5 in closed form) and its CSV trajectories;
//! * [`chain`]: planar arms of 1 to 8 revolute joints from a TOML (or URDF) description,
//!   simulated with MuJoCo's semantics, and their MJCF;
//! * `engine` (feature `mujoco`): any MJCF model stepped by MuJoCo itself;
//! * [`task`]: the constrained reaching task (scenarios, reward, the swept clearance);
//! * [`bridge`]: the simulator (f64) as the core (f32) sees it, and the plant bounds;
//! * [`config`]: every hyperparameter as a TOML key (schema, profiles, loading, validation);
//! * [`run`]: run directories, checkpoints and the rules their files keep;
//! * [`learn`]: the training mathematics (networks, fitting, data sets, TRPO);
//! * [`report`]: what a run shows (tables, plots, pictures, the safety accounting);
//! * [`deploy`]: the core's controllers on the simulated arm (the deployed mode, episodes,
//!   the export into the core, held-out episodes scored);
//! * [`pipeline`]: stage 1 (model-based RL, Alg. 1), stage 2 (imitation, eq. 2.8), stage 3
//!   (HCMPC with TRPO, Alg. 2) and the run's report, in order on one run directory;
//! * [`evaluate`]: a trained run's controllers on held-out episodes, no learning;
//! * [`experiment`]: the thesis' chapter-3 experiments and those beyond it, over trials;
//! * `mbrl` (feature `mujoco`): Alg. 1 on the MuJoCo systems (cart-pole, half-cheetah, the
//!   swing-up, and the swing-up kept on a rail).

#![deny(missing_docs)]

pub mod bridge;
pub mod chain;
pub mod config;
pub mod deploy;
#[cfg(feature = "mujoco")]
pub mod engine;
pub mod evaluate;
pub mod experiment;
pub mod learn;
#[cfg(feature = "mujoco")]
pub mod mbrl;
pub mod pipeline;
pub mod report;
pub mod rng;
pub mod run;
pub mod shapes;
pub mod sim;
pub mod task;
