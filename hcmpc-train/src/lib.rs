//! Desktop training for hcmpc (std): the planar arm simulator, the constrained reaching task
//! and its pictures.

pub mod render;
pub mod rng;
pub mod sim;
pub mod stage3;
pub mod task;
pub mod trajectory;
pub mod trpo;
