//! The experiments there are: one enum, its names (the command line's `experiment NAME`, the
//! directory `<out>/<name>/`) and what each one runs.

use std::fmt;
use std::str::FromStr;

/// An experiment of `hcmpc-train experiment NAME`: a set of stage-3 variants over trials (the
/// thesis' fig. 3.2-3.10 and `model-uncertainty`), or one of the two that evaluate trained
/// runs instead ([`Experiment::PlantMismatch`], [`Experiment::VsSafeMpc`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Experiment {
    /// `std`: Σ's std at 0.5, 1.3, 1.7, 3 (fig. 3.2).
    Std,
    /// `boundary-layer`: std 1.3 with δ = 0.003 and without a layer (fig. 3.3-3.4).
    BoundaryLayer,
    /// `std-vs-delta`: std 1.3, 1.7, 3 against δ 0.003, 0.006, 0.015 (fig. 3.5-3.6).
    StdVsDelta,
    /// `failure`: the runs of `std`, read for the episodes without a failure (fig. 3.7).
    Failure,
    /// `step-size`: δ_TRPO 0.05 and 0.01 (fig. 3.8).
    StepSize,
    /// `vs-trpo`: HCMPC against TRPO with a violation cost of 20 and 100 (fig. 3.9-3.10).
    VsTrpo,
    /// `model-uncertainty` (beyond the thesis): what covers model error: δ, an ensemble, a
    /// per-step δ calibrated on stage 1's error.
    ModelUncertainty,
    /// `plant-mismatch` (beyond the thesis): the trained controllers evaluated on arms whose
    /// mass, damping, gear and armature are each 20 % off.
    PlantMismatch,
    /// `vs-safe-mpc` (beyond the thesis): HCMPC's final controller against safe MPC at
    /// K = 1000 and at HCMPC's K, on the fixed and the random scenario.
    VsSafeMpc,
}

impl Experiment {
    /// Every experiment, in the order the command line lists them.
    pub const ALL: [Experiment; 9] = [
        Experiment::Std,
        Experiment::BoundaryLayer,
        Experiment::StdVsDelta,
        Experiment::Failure,
        Experiment::StepSize,
        Experiment::VsTrpo,
        Experiment::ModelUncertainty,
        Experiment::PlantMismatch,
        Experiment::VsSafeMpc,
    ];

    /// The name on the command line and of its directory.
    pub const fn name(self) -> &'static str {
        match self {
            Experiment::Std => "std",
            Experiment::BoundaryLayer => "boundary-layer",
            Experiment::StdVsDelta => "std-vs-delta",
            Experiment::Failure => "failure",
            Experiment::StepSize => "step-size",
            Experiment::VsTrpo => "vs-trpo",
            Experiment::ModelUncertainty => "model-uncertainty",
            Experiment::PlantMismatch => "plant-mismatch",
            Experiment::VsSafeMpc => "vs-safe-mpc",
        }
    }

    /// Held-out evaluation episodes per controller and arm (`plant-mismatch`) or per
    /// controller and scenario (`vs-safe-mpc`) when `--episodes` is not given; the others
    /// evaluate nothing.
    pub fn default_episodes(self) -> usize {
        match self {
            Experiment::VsSafeMpc => 100,
            _ => 20,
        }
    }
}

impl fmt::Display for Experiment {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Experiment {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        Experiment::ALL.into_iter().find(|e| e.name() == s).ok_or_else(|| {
            let known: Vec<&str> = Experiment::ALL.iter().map(|e| e.name()).collect();
            format!("unknown experiment {s:?}; known: {}", known.join(", "))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back_and_are_distinct() {
        for e in Experiment::ALL {
            assert_eq!(e.name().parse::<Experiment>(), Ok(e));
            assert_eq!(e.to_string(), e.name());
        }
        let names: std::collections::HashSet<&str> = Experiment::ALL.iter().map(|e| e.name()).collect();
        assert_eq!(names.len(), Experiment::ALL.len());
        let e = "nope".parse::<Experiment>().unwrap_err();
        assert!(e.starts_with("unknown experiment \"nope\"; known: std, boundary-layer,"), "{e}");
        assert!(e.ends_with("plant-mismatch, vs-safe-mpc"), "{e}");
    }
}
