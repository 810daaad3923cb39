#![no_std]
pub mod arm;
pub mod controller;
pub mod dynamics;
pub mod error;
pub mod mlp;
pub mod norm;
pub mod planner;
pub mod policy;
pub mod rng;
pub mod safety;
