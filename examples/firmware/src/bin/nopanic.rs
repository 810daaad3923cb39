//! No-panic link check (japaric/tlsf's trick): the panic handler calls a symbol that exists
//! nowhere, so this binary links only if LTO removed every panicking branch reachable from
//! what `main` calls: the blob's checked view and loader, `check` of the generated source's
//! flash static `CONTROLLER` (what the firmware's control loop runs on), the SafeSampler
//! control step (full and lazy) on it, the deployed mode's `Supervisor::step` (new plan,
//! backup re-check, brake phase, monitor) on it and the safety filter on its own. Inputs, the static's
//! address included, go through `black_box`, so nothing is decided at compile time from the
//! weights' values. Never run; it only has to link.
#![no_std]
#![no_main]

use core::hint::black_box;
use core::mem::MaybeUninit;
use core::ptr::addr_of_mut;

use cortex_m_rt::entry;
use hcmpc_core::arm::{ArmGeometry, ArmState, Obstacle};
use hcmpc_core::blob::BlobView;
use hcmpc_core::controller::EmbeddedController;
#[cfg(feature = "int16")]
use hcmpc_core::mlp::fixed::{QDense, QMlp};
#[cfg(feature = "int16")]
use hcmpc_core::mlp::{Activation, LANES};
use hcmpc_core::planner::{Evaluation, Rollouts, SafeSampler, SafeSamplerConfig, Status};
use hcmpc_core::plant::PlantBounds;
use hcmpc_core::policy::{PolicyStd, Task};
use hcmpc_core::rng::{ControlRng, SeedableRng};
use hcmpc_core::safety::{BoundaryLayer, SafetyFilter, SweepConfig};
use hcmpc_core::supervisor::{DeployConfig, Mode, MonitorConfig, SensingError, Supervisor};

use hcmpc_firmware_controller::{self as weights, BLOB};

const K: usize = 128;
const H: usize = 10;
/// The blob's controller (RAM); the control step runs on `weights::CONTROLLER` (flash).
static mut LOADED: MaybeUninit<EmbeddedController> = MaybeUninit::zeroed();
static mut WORKSPACE: MaybeUninit<Rollouts<K, H>> = MaybeUninit::zeroed();

unsafe extern "C" {
    /// Defined nowhere: a reference to it that survives LTO fails the link.
    fn hcmpc_panic_is_reachable() -> !;
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    // SAFETY: never defined, so never called: the binary would not link.
    unsafe { hcmpc_panic_is_reachable() }
}

/// Consumes a value so the optimiser keeps the code that computed it.
fn sink<T>(v: T) {
    black_box(v);
}

#[entry]
fn main() -> ! {
    // SAFETY: the only references to these statics, taken once.
    let loaded: &mut EmbeddedController = unsafe { (*addr_of_mut!(LOADED)).assume_init_mut() };
    let ws: &mut Rollouts<K, H> = unsafe { (*addr_of_mut!(WORKSPACE)).assume_init_mut() };

    // The canary (`--features canary`, ci.sh): one out-of-range index the optimiser cannot
    // rule out. That build must fail to link, or this check proves nothing.
    #[cfg(feature = "canary")]
    sink(black_box([1u8; 4])[black_box(7usize)]);

    // The blob loader, on bytes the optimiser cannot see.
    let bytes: &[u8] = black_box(&BLOB[..]);
    if let Ok(view) = BlobView::new_checked(bytes) {
        sink(view.load_into_for(loaded, &black_box(ArmGeometry::REACHER)));
    }
    let ctl: &EmbeddedController = black_box(&weights::CONTROLLER);
    sink(ctl.check());

    let q = black_box([0.0f32; 4]);
    let state = ArmState::from_array(q);
    let obstacles = match Obstacle::new(black_box([0.115, 0.09]), black_box(0.025)) {
        Ok(o) => [o],
        Err(_) => loop {},
    };
    let task = Task { goal: black_box([0.02, 0.18]), obstacles: &obstacles };
    let (Ok(layer), Ok(std)) = (BoundaryLayer::new(black_box(0.003)), PolicyStd::new(black_box([1.3, 1.3])))
    else {
        loop {}
    };
    let sweep = SweepConfig { tolerance: black_box(1e-3), max_checks: black_box(256), second_order: false };
    let mut rng = ControlRng::seed_from_u64(black_box(1));
    // The deployed mode, as the firmware runs it: K = 128, H = 10, 64 candidates per step.
    let deploy = DeployConfig {
        sampler: SafeSamplerConfig {
            candidates: black_box(K),
            horizon: black_box(H),
            resample_rounds: black_box(0),
            layer,
            sweep,
            std,
            rho: black_box(0.0),
            brake_gain: black_box(0.25),
            evaluation: black_box(Evaluation::Lazy),
            plant: Some(black_box(PlantBounds::REACHER)),
            brake_tail: black_box(true),
        },
        budget: black_box(64),
        monitor: black_box(MonitorConfig::REACHER),
        sensing: black_box(SensingError::NONE),
        adapt: black_box(true),
        rescue: black_box(Some(std)),
        check_budget: black_box(2048),
        shield: black_box(true),
    };
    let Ok(mut supervisor) = Supervisor::<H>::new(deploy, ctl, black_box(1)) else { loop {} };
    loop {
        for evaluation in [Evaluation::Full, Evaluation::Lazy] {
            let config = SafeSamplerConfig {
                candidates: black_box(K),
                horizon: black_box(H),
                resample_rounds: black_box(2),
                layer,
                sweep,
                std,
                rho: black_box(0.0),
                brake_gain: black_box(0.25),
                evaluation: black_box(evaluation),
                plant: None,
                brake_tail: black_box(evaluation == Evaluation::Lazy),
            };
            let Ok(sampler) = SafeSampler::new(config) else { continue };
            match sampler.step(ctl, None, &state, &task, &mut rng, ws) {
                Ok(d) => {
                    sink(d.action);
                    if let Status::Safe(c) = d.status {
                        sink(c.min_clearance);
                    }
                }
                Err(e) => sink(e),
            }
        }
        // The deployed step; its state (plan, stop box, monitor) carries over between calls,
        // so every path (new plan, backup re-check, brake phase, uncertified brake) is live.
        let measured = black_box(state);
        match supervisor.step(ctl, &measured, &task, ws) {
            Ok(d) => {
                sink(d.action);
                sink(d.degraded);
                if let Mode::NewPlan(c) = d.mode {
                    sink(c.min_clearance);
                }
            }
            Err(e) => sink(e),
        }
        if black_box(false) {
            supervisor.reset();
        }
        sink(supervisor.counts());
        // The filter on its own, over the workspace's first trajectory.
        if let Ok(filter) = SafetyFilter::new(ctl.geometry, &obstacles, layer, sweep) {
            sink(filter.check(&state, ws.trajectory(black_box(0), black_box(H))));
            sink(filter.state_is_safe(&state));
        }
        // The int16 network: the checked constructor (which lays out the M7
        // block kernel's weights), the block kernel and the single-input one. Behind a
        // feature (ci.sh links both), so that this binary's footprint stays the f32
        // product's.
        #[cfg(feature = "int16")]
        let q = QMlp::<8, 64, 64, 4>::from_parts(
            black_box(QDense::ZERO),
            black_box(QDense::ZERO),
            black_box(QDense::ZERO),
            black_box(Activation::Relu),
            black_box(Activation::Identity),
        );
        #[cfg(feature = "int16")]
        if let Ok(q) = q {
            let mut y = [[0i16; LANES]; 4];
            q.forward_block_q(black_box(&[[0i16; LANES]; 8]), &mut y);
            sink(y);
            sink(q.forward_q(black_box(&[0i16; 8])));
        }
    }
}
