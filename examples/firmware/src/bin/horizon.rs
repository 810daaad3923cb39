//! What horizon fits a control period at the deployed minimum, one lazy chunk of 32
//! candidates: the training mode's step with K = 32 and one round (no resampling), so that
//! every step is one chunk's work (the policy mean along each candidate, the rollouts, the
//! filter, the choice), timed whole at every horizon the workspace holds (H = 1 ..= 10), on
//! the trained controller (flash static) in f32 and with both networks in int16 (quantized on
//! the target as `bin fixed` does). Prints one `fw horizon …` line per precision and horizon
//! (worst and median step over 20 steps, the f32 multiply-accumulates per step, which the
//! scripts turn into a cycle estimate); `ci-m4-m33.sh` picks the largest H within each core's
//! period. Exits with failure if a step is refused or a decision leaves the action bounds.
//!
//!     cd examples/firmware && RUSTC=/usr/bin/rustc RUSTC_BOOTSTRAP=1 /usr/bin/cargo run --release --bin horizon
#![no_std]
#![no_main]

use core::mem::MaybeUninit;
use core::ptr::addr_of_mut;

use cortex_m::peripheral::SYST;
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};
use hcmpc_core::arm::ArmState;
use hcmpc_core::controller::EmbeddedController;
use hcmpc_core::dynamics::{LearnedDynamics, Model};
use hcmpc_core::mlp::Activation::{Identity, Relu, Tanh};
use hcmpc_core::mlp::Mlp;
use hcmpc_core::mlp::fixed::QMlp;
use hcmpc_core::planner::{Evaluation, LAZY_CHUNK, Rollouts, SafeSampler, SafeSamplerConfig};
use hcmpc_core::policy::Task;
use hcmpc_core::qdynamics::QuantizedDynamics;
use hcmpc_core::qpolicy::QuantizedPolicy;
use hcmpc_core::rng::{ControlRng, SeedableRng};
use hcmpc_firmware_scenario as scenario;
use hcmpc_firmware_scenario::fixed::{self, INPUTS, RELU_SCALE, TANH_SCALE};

static mut M1: MaybeUninit<Mlp<8, 64, 64, 4>> = MaybeUninit::zeroed();
static mut Q1: MaybeUninit<QMlp<8, 64, 64, 4>> = MaybeUninit::zeroed();
static mut X1: [[f32; 8]; INPUTS] = [[0.0; 8]; INPUTS];
static mut M2: MaybeUninit<Mlp<13, 32, 32, 2>> = MaybeUninit::zeroed();
static mut Q2: MaybeUninit<QMlp<13, 32, 32, 2>> = MaybeUninit::zeroed();
static mut X2: [[f32; 13]; INPUTS] = [[0.0; 13]; INPUTS];
static mut QD: MaybeUninit<QuantizedDynamics<64, 64>> = MaybeUninit::zeroed();
static mut QP: MaybeUninit<QuantizedPolicy<13, 32, 32>> = MaybeUninit::zeroed();
static mut WS: MaybeUninit<Rollouts<{ scenario::K }, { scenario::H }>> = MaybeUninit::zeroed();

/// Steps per loop.
const STEPS: usize = 20;

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    debug::exit(debug::EXIT_FAILURE);
    loop {}
}

/// Guest instructions per SysTick count under `-icount shift=0`: 25 MHz (mps2-an500, an386).
#[cfg(not(fw_systick_20mhz))]
const INSTR_PER_COUNT: u32 = 40;
/// mps2-an505 (Cortex-M33): 20 MHz.
#[cfg(fw_systick_20mhz)]
const INSTR_PER_COUNT: u32 = 50;

/// Instructions `f` took.
fn instructions(f: &mut dyn FnMut()) -> u32 {
    let start = SYST::get_current();
    f();
    (start.wrapping_sub(SYST::get_current()) & 0x00FF_FFFF) * INSTR_PER_COUNT
}

/// The int16 networks, if both quantize.
type Quantized<'a> = (&'a QuantizedDynamics<64, 64>, &'a QuantizedPolicy<13, 32, 32>);

/// `STEPS` closed-loop steps of one 32-candidate round at horizon `h`, f32 (`q` none) or
/// int16: (worst step, median step, whether every step was one round with a bounded action).
fn sweep(
    ctl: &EmbeddedController,
    q: Option<Quantized<'_>>,
    h: usize,
    ws: &mut Rollouts<128, 10>,
) -> Option<(u32, u32, bool)> {
    let config = scenario::config(Evaluation::Full, LAZY_CHUNK, h).ok()?;
    let sampler = SafeSampler::new(SafeSamplerConfig { resample_rounds: 0, ..config }).ok()?;
    let obstacles = scenario::obstacles().ok()?;
    let task = Task { goal: scenario::GOAL, obstacles: &obstacles };
    let mut rng = ControlRng::seed_from_u64(scenario::PLANNER_SEED);
    let mut state = ArmState::from_array(scenario::START);
    let (low, high) = (ctl.bounds.low(), ctl.bounds.high());
    let none: &[&LearnedDynamics<64, 64>] = &[];
    let mut times = [0u32; STEPS];
    let mut ok = true;
    for t in &mut times {
        let mut d = None;
        *t = instructions(&mut || {
            d = Some(match q {
                None => sampler.step(ctl, None, &state, &task, &mut rng, ws),
                Some((qd, qp)) => sampler.step_with(qd, qp, ctl, none, None, &state, &task, &mut rng, ws),
            })
        });
        let d = d?.ok()?;
        ok &= d.telemetry.rounds == 1
            && d.action
                .iter()
                .zip(low.iter().zip(&high))
                .all(|(a, (lo, hi))| a.is_finite() && lo <= a && a <= hi);
        state = match q {
            None => ctl.dynamics.predict(&state, &d.action),
            Some((qd, _)) => qd.predict(&state, &d.action),
        };
    }
    times.sort_unstable();
    Some((times[STEPS - 1], times[STEPS / 2], ok))
}

#[entry]
fn main() -> ! {
    let Some(mut p) = cortex_m::Peripherals::take() else { panic!() };
    p.SYST.set_clock_source(SystClkSource::Core);
    p.SYST.set_reload(0x00FF_FFFF);
    p.SYST.clear_current();
    p.SYST.enable_counter();
    let ctl = &hcmpc_firmware_controller::CONTROLLER;
    // The int16 networks, quantized on the inputs that `fixed::run` draws for networks of
    // their shapes (as `bin fixed` does; the cost does not depend on the scales).
    // SAFETY: the statics are used only here, once each, on one core; all-zero is a valid
    // Mlp, QMlp, QuantizedDynamics, QuantizedPolicy and Rollouts (all Zeroable), and the
    // arrays are initialised.
    let (qd, qp, ws) = unsafe {
        let clock = |f: &mut dyn FnMut()| instructions(f);
        let x1 = &mut *addr_of_mut!(X1);
        fixed::run(
            (*addr_of_mut!(M1)).assume_init_mut(),
            (*addr_of_mut!(Q1)).assume_init_mut(),
            x1,
            1,
            RELU_SCALE,
            (Relu, Identity),
            clock,
        );
        let x2 = &mut *addr_of_mut!(X2);
        fixed::run(
            (*addr_of_mut!(M2)).assume_init_mut(),
            (*addr_of_mut!(Q2)).assume_init_mut(),
            x2,
            2,
            TANH_SCALE,
            (Tanh, Tanh),
            clock,
        );
        let qd = (*addr_of_mut!(QD)).assume_init_mut();
        let qp = (*addr_of_mut!(QP)).assume_init_mut();
        let ok = QuantizedDynamics::quantize(&ctl.dynamics, x1).map(|q| *qd = q).is_ok()
            && QuantizedPolicy::quantize(&ctl.policy, x2).map(|q| *qp = q).is_ok();
        if !ok {
            hprintln!("fw horizon FAIL quantization");
            debug::exit(debug::EXIT_FAILURE);
        }
        (&*qd, &*qp, (*addr_of_mut!(WS)).assume_init_mut())
    };
    // f32 multiply-accumulates per candidate and horizon step: f_θ and μ_φ (both evaluated
    // along every candidate).
    let macs = (Mlp::<8, 64, 64, 4>::MACS + Mlp::<13, 32, 32, 2>::MACS) as u32;
    let mut all = true;
    for (name, q) in [("f32", None), ("i16", Some((qd, qp)))] {
        for h in 1..=scenario::H {
            let r = sweep(ctl, q, h, ws);
            let (worst, median, ok) = r.unwrap_or((0, 0, false));
            let fma = if q.is_none() { macs * (LAZY_CHUNK * h) as u32 } else { 0 };
            hprintln!(
                "fw horizon precision={} k={} h={} steps={} worst_step_instructions={} median_step_instructions={} f32_macs_per_step={} {}",
                name,
                LAZY_CHUNK,
                h,
                STEPS,
                worst,
                median,
                fma,
                if ok { "ok" } else { "FAILED" }
            );
            all &= ok;
        }
    }
    hprintln!(
        "fw horizon done kernel={} kernel_i16={}",
        hcmpc_core::mlp::kernel(),
        hcmpc_core::mlp::fixed::kernel()
    );
    debug::exit(if all { debug::EXIT_SUCCESS } else { debug::EXIT_FAILURE });
    loop {}
}
