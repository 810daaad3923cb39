//! The training configuration: every hyperparameter of Alg. 1 (stage 1), eq. 2.8 (stage 2) and
//! Alg. 2 (stage 3) is a TOML key. A file only states what it changes: it is laid over a named
//! profile's defaults ("embedded", the default, or "thesis"), unknown keys are refused, and
//! [`Config::validate`] refuses impossible values naming the key.
//!
//! ```toml
//! profile = "embedded"     # base the rest is laid over (the CLI's --profile wins)
//! seed = 7
//! [stage1]
//! maxiter = 6
//! [stage1.mpc]
//! candidates = 2000
//! ```
//!
//! `schema.rs` is every key with its meaning, `profiles.rs` the defaults, `load.rs` the laying
//! of a file over them, `validate.rs` the checks; every item is re-exported here.

mod load;
mod profiles;
mod schema;
mod validate;

pub use load::first_difference;
pub use schema::*;

#[cfg(test)]
mod tests;
