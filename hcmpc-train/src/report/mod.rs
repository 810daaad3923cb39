//! What runs, evaluations and experiments show a person: CSV tables ([`table`]), plots
//! ([`plot`]), pictures of an episode ([`render`]) and the ground-truth count of every step in
//! the obstacle's world ([`accounting`]). The run's own `report.md` is the pipeline's
//! ([`crate::pipeline::report`]).

pub mod accounting;
pub mod plot;
pub mod render;
pub mod table;
