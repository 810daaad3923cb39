//! # hcmpc-core: the HCMPC control step, allocation-free
//!
//! Hybrid Constrained MPC (the B.Sc. thesis "A Hybrid Approach for Constrained Deep
//! Reinforcement Learning", ch. 2) learns a task while it never lets a predicted trajectory
//! come within a boundary layer δ of an obstacle. This crate is the part that runs on the
//! robot's controller, every control period; the desktop trainer (`hcmpc-train`) drives this
//! very code, so every training episode also tests the firmware's decisions.
//!
//! It is `no_std`, never allocates, never panics on its control path, and uses f32
//! throughout with an arithmetic contract (see [`mlp`]) that makes a seed give the same
//! decisions bit for bit on x86 (any SIMD width) and on a Cortex-M7.
//!
//! ## Layers, bottom up
//! | module | thesis | what |
//! |---|---|---|
//! | [`mlp`] | f_θ, μ_φ | fixed-size dense networks, single and block (SIMD) kernels, fast tanh |
//! | [`norm`] | eq. 2.3 | normalization of inputs and deltas with ε |
//! | [`dynamics`] | eq. 2.2 | the learned model: features → normalized Δ → ŝ_{t+1} = s_t + Δ̂ |
//! | [`qdynamics`] | | the learned model with its network in int16 fixed point ([`mlp::fixed`]) |
//! | [`policy`] | eq. 2.9 | Gaussian policy N(μ_φ(o(s)), Σ), observation layouts, actuator range |
//! | [`qpolicy`] | | the policy mean with its network in int16 fixed point |
//! | [`arm`] | fig. 3.1 | 2-link arm kinematics (exact for angles of any size), sphere obstacles, clearance; actions, actuator range, the task |
//! | [`scene`] | | scenes of discs, capsules and walls; the N-link planar chain's kinematics, clearance and sweep bound; joint ranges |
//! | [`plant`] | | what the guarantee assumes of the real arm: acceleration, its spread in a period, braking, ±u |
//! | [`safety`] | eq. 2.12, fig. 2.6 | G(τ) with the boundary layer (one δ, or one per horizon step), conservative over the motion; with plant bounds over the real arm's curved motion and a stop box; the model-free shield |
//! | [`planner`] | eq. 2.6-2.7, Alg. 2 | `RandomShooting`, `SafeShooting` (safe MPC), `SafeSampler` (full or lazy; optionally safe under an ensemble of models), fallback |
//! | [`system`] | Alg. 1, eq. 2.2-2.7 | systems of any size (a cart-pole, a half-cheetah): the model's features as data, f_θ over them, random-shooting MPC with a cost and a state constraint |
//! | [`navigation`] | | the cost-to-go of the reaching task over a joint-space grid: a planner cost without the distance's local minimum behind an obstacle |
//! | [`supervisor`] | | the deployed mode: mean-first candidates, a deadline, the certified backup plan, the runtime monitor, the stop out of the bounds, the rescue |
//! | [`preset`] | | the deployed configurations, each one `const` (the firmware's, the int16 round) |
//! | [`prelude`] | | the firmware's one `use`: the controller, the blob, the presets, the supervisor |
//! | [`adapt`] | | online gain adaptation: the model corrected by the arm's measured per-joint gain, within the plant bounds |
//! | [`blob`] | | checked little-endian weight format of one trained controller |
//! | [`rng`] | | xoshiro256++, uniform and Gaussian samples without std |
//! | [`error`] | | typed errors: configuration refused, bad input |
//! | [`zeroable`] | | the one unsafe marker trait; with `alloc`, zeroed heap allocation for std users |
//!
//! ## What is guaranteed
//! The statement and its proof live with the code they are about: the recursive-feasibility
//! theorem of the deployed mode, its hypotheses and what happens when they break, in
//! [`supervisor`]; the filter's guarantees about the prediction and about the real arm's
//! motion under [`plant::PlantBounds`], in [`safety`]; the model-free shield,
//! [`safety::SafetyFilter::admits`]. The repository's `docs/guarantees.md` says the same
//! for a reader of the whole product, with the tests that check each part.
//!
//! Capacities are const generics (`Rollouts<K, H>`, `Controller<O, H1, H2, P1, P2>`, heapless
//! style); runtime sizes (k ≤ K, h ≤ H) are checked at every step. Obstacle sets are passed as
//! slices so code is not copied per capacity.
//!
//! ## The deployed mode: three calls
//! [`prelude`] holds what firmware needs; a [`preset`] (or [`supervisor::DeployConfig::new`]
//! for another arm) is the whole configuration.
//! ```
//! use hcmpc_core::prelude::*;
//! # fn main() -> Result<(), Error> {
//! # let mut bytes = [0u8; hcmpc_core::blob::encoded_len::<13, 64, 64, 32, 32>()];
//! # let mut zero = EmbeddedController::ZERO;
//! # zero.policy.obs = hcmpc_core::policy::ObservationKind::Reacher13;
//! # zero.geometry = ArmGeometry::REACHER;
//! # zero.dt = 0.02;
//! # hcmpc_core::blob::write(&zero, &mut bytes)?;
//! let mut controller = Box::new(EmbeddedController::ZERO);  // firmware: a `static`
//! BlobView::new_checked(&bytes)?.load_into_for(&mut controller, &ArmGeometry::REACHER)?;
//! let mut sup = Supervisor::<10>::new(SHIPPED.config, &controller, 1)?;     // 1: once
//! let mut ws = Box::new(Rollouts::<128, 10>::ZERO);
//! let obstacles = [Obstacle::new([0.1, 0.1], 0.02)?];
//! let task = Task { goal: [0.0, 0.18], obstacles: &obstacles };
//! let state = ArmState::from_array([-1.0, 0.5, 0.0, 0.0]);
//! let d = sup.step(&controller, &state, &task, &mut ws)?;                    // 2: every period
//! assert!(matches!(d.mode, Mode::NewPlan(_) | Mode::Backup { certified: true, .. }));
//! sup.reset();                                                               // 3: new episode
//! # Ok(())
//! # }
//! ```
//!
//! ## Below the facade: one step of the sampler
//! ```
//! use hcmpc_core::arm::{ArmState, Obstacle};
//! use hcmpc_core::blob::{self, BlobView};
//! use hcmpc_core::controller::Controller;
//! use hcmpc_core::planner::{Evaluation, Rollouts, SafeSampler, SafeSamplerConfig, Status};
//! use hcmpc_core::policy::{ObservationKind, PolicyStd, Task};
//! use hcmpc_core::rng::{ControlRng, SeedableRng};
//! use hcmpc_core::safety::{BoundaryLayer, SweepConfig};
//!
//! type Ctl = Controller<13, 16, 16, 8, 8>;
//! // Firmware keeps these in `static`s; here they are locals.
//! static BLOB: [u8; blob::encoded_len::<13, 16, 16, 8, 8>()] = {
//!     // In firmware: `*include_bytes!("controller.blob")`. Here: a zero controller, written below.
//!     [0; blob::encoded_len::<13, 16, 16, 8, 8>()]
//! };
//! let mut bytes = BLOB;
//! let mut zero = Ctl::ZERO;
//! zero.policy.obs = ObservationKind::Reacher13;
//! blob::write(&zero, &mut bytes).unwrap();
//!
//! // Validate once, then load into fixed storage.
//! let view = BlobView::new_checked(&bytes).expect("a corrupt blob is refused, never used");
//! let mut controller = Ctl::ZERO;
//! view.load_into(&mut controller).unwrap();
//!
//! let sampler = SafeSampler::new(SafeSamplerConfig {
//!     candidates: 64,                              // K
//!     horizon: 10,                                 // H
//!     resample_rounds: 2,                          // N_r
//!     layer: BoundaryLayer::new(0.003).unwrap(),   // δ
//!     sweep: SweepConfig::DEFAULT,
//!     std: PolicyStd::new([1.3, 1.3]).unwrap(),    // Σ
//!     rho: 0.0,                                    // no π_primary on the robot
//!     brake_gain: 0.25,
//!     evaluation: Evaluation::Full,
//!     plant: None,                                 // the thesis' filter (see supervisor for the robot's)
//!     brake_tail: false,
//! })
//! .unwrap();
//! let mut ws = Box::new(Rollouts::<64, 10>::ZERO);
//! let obstacles = [Obstacle::new([0.1, 0.1], 0.02).unwrap()];
//! let task = Task { goal: [0.0, 0.18], obstacles: &obstacles };
//! let state = ArmState::from_array([-1.0, 0.5, 0.0, 0.0]);
//! let mut rng = ControlRng::seed_from_u64(1);
//!
//! let d = sampler.step(&controller, None, &state, &task, &mut rng, &mut *ws).unwrap();
//! match d.status {
//!     Status::Safe(chosen) => assert!(chosen.min_clearance >= 0.003),
//!     Status::NoSafeTrajectory => { /* d.action is the brake fallback */ }
//! }
//! assert!(d.action.iter().all(|a| (-1.0..=1.0).contains(a)));
//! ```
//!
#![no_std]
#![deny(missing_docs)]
// NaN handling: `!(x >= y)` is meant to be true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// The control step, the blob loader and the filter must not panic: no unwrap, no indexing
// that is not proven in range (the few kernels that index fixed arrays say why, locally).
#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing,
        clippy::unreachable,
        clippy::todo,
        clippy::unimplemented
    )
)]
#[cfg(feature = "alloc")]
extern crate alloc;

pub mod adapt;
pub mod arm;
pub mod blob;
pub mod controller;
pub mod dynamics;
pub mod error;
pub mod lanes;
pub mod mlp;
pub mod navigation;
pub mod norm;
pub mod planner;
pub mod plant;
pub mod policy;
pub mod prelude;
pub mod preset;
pub mod qdynamics;
pub mod qpolicy;
pub mod rng;
pub mod safety;
pub mod scene;
pub mod supervisor;
pub mod system;
pub mod zeroable;
