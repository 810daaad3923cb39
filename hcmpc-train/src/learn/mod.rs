//! The training mathematics, independent of the task: the dense MLPs f_θ and μ_φ with their
//! gradients ([`nn`]), supervised fitting with Adam ([`fit`]), the data sets and the binary
//! codec of the run files ([`data`]), and TRPO's natural step ([`trpo`]).

pub mod data;
pub mod fit;
pub mod nn;
pub mod trpo;
