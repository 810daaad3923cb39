//! Desktop training for hcmpc (std): the planar arm simulator, the constrained reaching task
//! and its pictures, and the training pipeline: stage 1 (model-based RL, Alg. 1: [`stage1`]),
//! stage 2 (imitation, eq. 2.8: [`stage2`]), stage 3 (HCMPC with TRPO, Alg. 2: [`stage3`],
//! [`trpo`]), the training mathematics ([`nn`], [`fit`]), the export into the core
//! ([`export`]), configuration ([`config`]), the compiled network shapes ([`shapes`]), run directories ([`run`]) and the thesis'
//! chapter-3 experiments ([`experiment`]).

pub mod accounting;
pub mod bridge;
pub mod config;
pub mod cost;
pub mod data;
pub mod deploy;
pub mod episodes;
pub mod evaluate;
pub mod experiment;
pub mod export;
pub mod fit;
pub mod mismatch;
pub mod nn;
pub mod pipeline;
pub mod plot;
pub mod render;
pub mod report;
pub mod rng;
pub mod run;
pub mod shapes;
pub mod sim;
pub mod stage1;
pub mod stage2;
pub mod stage3;
pub mod task;
pub mod trajectory;
pub mod trpo;
pub mod vs_safe_mpc;
