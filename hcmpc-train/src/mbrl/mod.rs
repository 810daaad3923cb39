//! Alg. 1 (model-based RL with MPC data aggregation, thesis 2.2.1) on the MuJoCo systems:
//! InvertedPendulum-v5 (the appendix's cart-pole), HalfCheetah-v5 and the cart-pole
//! swing-up (`hcmpc-train pipeline --system …`, `docs/systems.md`).
//!
//! * [`spec`]: each system's model layout as data: the state `[qpos, qvel]` in f32 and the
//!   features f_θ reads (the core's `FeatureMap`);
//! * [`cost`]: the MPC's stage cost, minus the system's own reward on predicted transitions;
//! * [`profile`]: the hyperparameters per system (`smoke`, `default`);
//! * [`alg1`]: D_RAND, then per iteration the fit (eq. 2.2-2.4), the MPC episodes on the real
//!   MuJoCo env with the core's `RandomShooting` (the one planner that acts), aggregation, a
//!   checkpoint; resumes; the same seed gives the same CSVs bit for bit, whatever the thread
//!   count;
//! * [`hybrid`]: stages 2 (imitation with DAgger) and 3 (Alg. 2 with TRPO, the core's
//!   `ImaginedFilter` over the system's constraint) after Alg. 1, and the held-out evaluation
//!   of the three stages' controllers, for a profile with `hybrid` settings;
//! * [`report`]: the return against the env samples, `report.md`.

pub mod alg1;
pub mod cost;
pub mod hybrid;
pub mod profile;
pub mod report;
pub mod spec;

pub use alg1::{Options, Outcome};
pub use cost::RewardCost;
pub use profile::{HIDDEN_MENU, HybridProfile, Profile, ProfileName, SystemName};
pub use spec::Spec;

/// Runs `run_with` at the profile's hidden sizes (one of [`HIDDEN_MENU`]).
macro_rules! at_hidden {
    ($spec:expr, $o:expr, $s:literal, $a:literal, $f:expr, $p:expr) => {
        match $o.profile.hidden {
            [16, 16] => alg1::run_with::<$s, $a, { $f }, { $p }, 16, 16>(&$spec, $o),
            [32, 32] => alg1::run_with::<$s, $a, { $f }, { $p }, 32, 32>(&$spec, $o),
            [64, 64] => alg1::run_with::<$s, $a, { $f }, { $p }, 64, 64>(&$spec, $o),
            [128, 128] => alg1::run_with::<$s, $a, { $f }, { $p }, 128, 128>(&$spec, $o),
            [250, 250] => alg1::run_with::<$s, $a, { $f }, { $p }, 250, 250>(&$spec, $o),
            [500, 500] => alg1::run_with::<$s, $a, { $f }, { $p }, 500, 500>(&$spec, $o),
            other => anyhow::bail!("hidden sizes {other:?} are not one of {:?}", HIDDEN_MENU),
        }
    };
}

/// Runs (or resumes) Alg. 1 as `o` says.
pub fn run(o: &Options) -> anyhow::Result<Outcome> {
    match o.system {
        SystemName::CartPole => at_hidden!(spec::pendulum()?, o, 4, 1, 6, 5),
        SystemName::CartPoleSwingup => at_hidden!(spec::swingup()?, o, 4, 1, 6, 5),
        SystemName::CartPoleSwingupRail => at_hidden!(spec::swingup_rail()?, o, 4, 1, 6, 5),
        SystemName::HalfCheetah => {
            at_hidden!(spec::cheetah()?, o, 18, 6, spec::CHEETAH_FEATURES, spec::CHEETAH_FEATURES - 6)
        }
    }
}
