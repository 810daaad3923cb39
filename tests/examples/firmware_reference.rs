//! Host reference for the Cortex-M7 firmware (`examples/firmware/`): what the firmware must
//! print for the same weights and seed.
//!
//!     cargo run --release -p hcmpc-tests --example firmware_reference -- write-blob PATH
//!     cargo run --release -p hcmpc-tests --example firmware_reference -- run examples/firmware-controller/controller.blob
//!
//! `run` loads a blob (the firmware's is the trainer's export, `examples/firmware/regenerate.sh`)
//! through the checked view (for Reacher's geometry, as the firmware does) and runs the
//! firmware's closed loops (the same crate, `hcmpc-firmware-scenario`):
//! training mode full-K and lazy, one line per mode,
//! `ref MODE checksum=… safe=… fallback=… errors=… violations=… candidates=… sweep_checks=…`;
//! the deployed mode (`Supervisor::step`) on both scenarios,
//! `ref deployed-easy checksum=… steps=… new_plan=… backup=… …` and `ref deployed-adversarial …`
//! (the fields of `scenario::DeploySummary`'s `Display`); and the checksum of the short loop
//! (`ref short MODE steps=… checksum=…`). The firmware prints the same fields through the same
//! formatters; `examples/firmware/ci.sh` compares them.
//!
//! `write-blob` (a tool, not used by CI) draws a deterministic random `EmbeddedController`
//! (seed `scenario::WEIGHT_SEED`) and writes it in the blob format, for trying the firmware on
//! weights that no training produced.

use hcmpc_core::arm::ArmGeometry;
use hcmpc_core::blob::{self, BlobView};
use hcmpc_core::controller::EmbeddedController;
use hcmpc_core::mlp::{Activation, Dense, Mlp};
use hcmpc_core::norm::Normalizer;
use hcmpc_core::planner::{Evaluation, Rollouts};
use hcmpc_core::policy::{ActionBounds, ObservationKind};
use hcmpc_core::rng::{ControlRng, Rng, SeedableRng};
use hcmpc_core::zeroable::boxed;
use hcmpc_firmware_scenario as scenario;
use hcmpc_tests::NoProbe;

const BLOB_LEN: usize = blob::encoded_len::<13, 64, 64, 32, 32>();

fn uniform(rng: &mut ControlRng) -> f32 {
    (rng.next_u32() >> 8) as f32 / 16_777_216.0 * 2.0 - 1.0
}

/// Uniform weights with the variance of He (ReLU) or Glorot (tanh) initialisation.
fn init_dense<const I: usize, const O: usize>(d: &mut Dense<I, O>, gain: f32, rng: &mut ControlRng) {
    let scale = gain * (3.0 / I as f32).sqrt();
    for w in d.weight.iter_mut().flatten() {
        *w = uniform(rng) * scale;
    }
    for b in &mut d.bias {
        *b = uniform(rng) * 0.05;
    }
}

fn init_mlp<const I: usize, const H1: usize, const H2: usize, const O: usize>(
    m: &mut Mlp<I, H1, H2, O>,
    hidden: Activation,
    output: Activation,
    rng: &mut ControlRng,
) {
    let gain = if hidden == Activation::Relu { std::f32::consts::SQRT_2 } else { 1.0 };
    init_dense(&mut m.l1, gain, rng);
    init_dense(&mut m.l2, gain, rng);
    init_dense(&mut m.l3, 1.0, rng);
    m.hidden = hidden;
    m.output = output;
}

/// A deterministic random controller of the embedded profile: dynamics 8→64→64→4 (ReLU,
/// identity output), policy 13→32→32→2 (tanh, tanh mean), plausible statistics.
fn random_controller(seed: u64) -> Box<EmbeddedController> {
    let mut rng = ControlRng::seed_from_u64(seed);
    let mut c = boxed::<EmbeddedController>();
    *c = EmbeddedController::ZERO;
    init_mlp(&mut c.dynamics.net, Activation::Relu, Activation::Identity, &mut rng);
    init_mlp(&mut c.policy.mean, Activation::Tanh, Activation::Tanh, &mut rng);
    let eps = hcmpc_core::norm::EPSILON;
    c.dynamics.input = Normalizer::new([0.0; 8], [0.7, 0.7, 0.7, 0.7, 3.0, 3.0, 0.8, 0.8], eps).unwrap();
    // A 0.02 s step of a Reacher: joint angles move by about 0.02 rad, velocities by 0.5 rad/s.
    c.dynamics.delta = Normalizer::new([0.0; 4], [0.02, 0.02, 0.5, 0.5], eps).unwrap();
    let obs_std = [0.7, 0.7, 0.7, 0.7, 0.1, 0.1, 3.0, 3.0, 0.15, 0.15, 0.1, 0.1, 0.01];
    c.policy.obs_norm = Normalizer::new([0.0; 13], obs_std, eps).unwrap();
    c.policy.obs = ObservationKind::Reacher13;
    c.policy_std = scenario::POLICY_STD;
    c.geometry = ArmGeometry::REACHER;
    c.bounds = ActionBounds::UNIT;
    c.dt = 0.02;
    c.check().unwrap();
    c
}

fn run(path: &str) -> Result<(), String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{path}: {e}"))?;
    let view = BlobView::new_checked(&bytes).map_err(|e| format!("{path}: {e}"))?;
    let mut ctl = boxed::<EmbeddedController>();
    view.load_into_for(&mut *ctl, &ArmGeometry::REACHER).map_err(|e| format!("{path}: {e}"))?;
    println!("ref blob bytes={} payload_crc={:#010x}", bytes.len(), view.payload_crc());
    let mut ws = boxed::<Rollouts<{ scenario::K }, { scenario::H }>>();
    for evaluation in [Evaluation::Full, Evaluation::Lazy] {
        let s = scenario::run(&ctl, &mut ws, scenario::Setup::profile(evaluation), &mut NoProbe);
        println!("ref {} {s}", scenario::mode_name(evaluation));
    }
    for sc in scenario::DEPLOYED {
        let s = scenario::run_deployed(&ctl, &mut ws, &sc, &mut NoProbe);
        println!("ref {} {s}", sc.name);
    }
    for evaluation in [Evaluation::Full, Evaluation::Lazy] {
        let setup = scenario::Setup { steps: scenario::SHORT_STEPS, ..scenario::Setup::profile(evaluation) };
        let s = scenario::run(&ctl, &mut ws, setup, &mut NoProbe);
        println!(
            "ref short {} steps={} checksum={:#018x}",
            scenario::mode_name(evaluation),
            scenario::SHORT_STEPS,
            s.checksum
        );
    }
    Ok(())
}

fn write_blob(path: &str) -> Result<(), String> {
    let c = random_controller(scenario::WEIGHT_SEED);
    let mut bytes = vec![0u8; BLOB_LEN];
    let n = blob::write(&*c, &mut bytes).map_err(|e| e.to_string())?;
    std::fs::write(path, &bytes[..n]).map_err(|e| format!("{path}: {e}"))?;
    println!("wrote {path}: {n} bytes, seed {}", scenario::WEIGHT_SEED);
    Ok(())
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let r = match args.iter().map(String::as_str).collect::<Vec<_>>().as_slice() {
        ["write-blob", path] => write_blob(path),
        ["run", path] => run(path),
        _ => Err("usage: firmware_reference (write-blob PATH | run PATH)".into()),
    };
    if let Err(e) = r {
        eprintln!("firmware_reference: {e}");
        std::process::exit(1);
    }
}
