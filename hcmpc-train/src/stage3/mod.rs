//! Stage 3: HCMPC (Alg. 2). [`collect`] runs episodes on the simulator with the core's
//! `SafeSampler` choosing every action (the code firmware runs); the TRPO update on the
//! collected data uses [`crate::trpo`].

pub mod collect;
