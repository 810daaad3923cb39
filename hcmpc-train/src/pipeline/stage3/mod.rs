//! Stage 3: HCMPC (Alg. 2). [`collect`] runs episodes on the simulator with the core's
//! `SafeSampler` choosing every action (the code firmware runs); [`update`] is the TRPO
//! update on the collected data ([`crate::learn::trpo`] over the f32 [`crate::learn::nn`] network);
//! [`train`] is the outer loop (and the TRPO + violation-cost baseline); [`run`] puts it on a
//! run directory with checkpoints.

pub mod collect;
pub mod run;
pub mod train;
pub mod update;
