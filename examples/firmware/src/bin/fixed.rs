//! The int16 fixed-point path on the Cortex-M7 (`hcmpc_firmware_scenario::fixed`): quantizes
//! two networks of the embedded controller's shapes on the target, evaluates them one input
//! at a time (`smlad` dot) and in blocks (the `smlad` block kernel), checks the bits against
//! the host's [`EXPECTED`] and prints instructions per multiply-accumulate (SysTick under
//! `qemu -icount shift=0`, 40 instructions per count, see docs/cortex-m7.md). Exits with
//! failure if a hash differs.
//!
//!     cd examples/firmware && RUSTC=/usr/bin/rustc RUSTC_BOOTSTRAP=1 /usr/bin/cargo run --release --bin fixed
#![no_std]
#![no_main]

use core::mem::MaybeUninit;
use core::ptr::addr_of_mut;

use cortex_m::peripheral::SYST;
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};
use hcmpc_core::mlp::Activation::{Identity, Relu, Tanh};
use hcmpc_core::mlp::Mlp;
use hcmpc_core::mlp::fixed::{QMlp, kernel};
use hcmpc_firmware_scenario::fixed::{self, EXPECTED, INPUTS, RELU_SCALE, Report, TANH_SCALE, WIDE_SCALE};

static mut M1: MaybeUninit<Mlp<8, 64, 64, 4>> = MaybeUninit::zeroed();
static mut Q1: MaybeUninit<QMlp<8, 64, 64, 4>> = MaybeUninit::zeroed();
static mut X1: [[f32; 8]; INPUTS] = [[0.0; 8]; INPUTS];
static mut M2: MaybeUninit<Mlp<13, 32, 32, 2>> = MaybeUninit::zeroed();
static mut Q2: MaybeUninit<QMlp<13, 32, 32, 2>> = MaybeUninit::zeroed();
static mut X2: [[f32; 13]; INPUTS] = [[0.0; 13]; INPUTS];
static mut M3: MaybeUninit<Mlp<64, 64, 64, 64>> = MaybeUninit::zeroed();
static mut Q3: MaybeUninit<QMlp<64, 64, 64, 64>> = MaybeUninit::zeroed();
static mut X3: [[f32; 64]; INPUTS] = [[0.0; 64]; INPUTS];

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    debug::exit(debug::EXIT_FAILURE);
    loop {}
}

/// Instructions `f` took (one SysTick count is 40 under `-icount shift=0`).
fn instructions(f: &mut dyn FnMut()) -> u32 {
    let start = SYST::get_current();
    f();
    (start.wrapping_sub(SYST::get_current()) & 0x00FF_FFFF) * 40
}

fn print(name: &str, macs: usize, r: &Report, want: (u64, u64)) -> bool {
    let per = |t: u32| t as f32 / (INPUTS * macs) as f32;
    let ok = (r.weights, r.single) == want && r.single == r.block;
    hprintln!(
        "fw fixed {} kernel={} weights={:#018x} outputs={:#018x} block={:#018x} instr_per_mac_single={:.3} instr_per_mac_block={:.3} {}",
        name,
        kernel(),
        r.weights,
        r.single,
        r.block,
        per(r.t_single),
        per(r.t_block),
        if ok { "ok" } else { "MISMATCH" }
    );
    ok
}

#[entry]
fn main() -> ! {
    let Some(mut p) = cortex_m::Peripherals::take() else { panic!() };
    p.SYST.set_clock_source(SystClkSource::Core);
    p.SYST.set_reload(0x00FF_FFFF);
    p.SYST.clear_current();
    p.SYST.enable_counter();
    // SAFETY: the statics are used only here, once each, on one core; all-zero is a valid
    // Mlp and QMlp (both Zeroable) and the arrays are initialised.
    let (r1, r2, r3) = unsafe {
        let (m1, q1, x1) = (
            (*addr_of_mut!(M1)).assume_init_mut(),
            (*addr_of_mut!(Q1)).assume_init_mut(),
            &mut *addr_of_mut!(X1),
        );
        let r1 = fixed::run(m1, q1, x1, 1, RELU_SCALE, (Relu, Identity), instructions);
        let (m2, q2, x2) = (
            (*addr_of_mut!(M2)).assume_init_mut(),
            (*addr_of_mut!(Q2)).assume_init_mut(),
            &mut *addr_of_mut!(X2),
        );
        let r2 = fixed::run(m2, q2, x2, 2, TANH_SCALE, (Tanh, Tanh), instructions);
        let (m3, q3, x3) = (
            (*addr_of_mut!(M3)).assume_init_mut(),
            (*addr_of_mut!(Q3)).assume_init_mut(),
            &mut *addr_of_mut!(X3),
        );
        let r3 = fixed::run(m3, q3, x3, 3, WIDE_SCALE, (Relu, Identity), instructions);
        (r1, r2, r3)
    };
    let ok1 = print("8-64-64-4-relu", Mlp::<8, 64, 64, 4>::MACS, &r1, EXPECTED[0]);
    let ok2 = print("13-32-32-2-tanh", Mlp::<13, 32, 32, 2>::MACS, &r2, EXPECTED[1]);
    // Three 64x64 layers: the block kernel's figure for one, as the f32 kernel's.
    let ok3 = print("64-64-64-64-relu", Mlp::<64, 64, 64, 64>::MACS, &r3, EXPECTED[2]);
    let edges = fixed::edge_cases();
    hprintln!(
        "fw fixed edge_cases outputs={} {}",
        edges.unwrap_or(0),
        if edges.is_some() { "ok" } else { "MISMATCH" }
    );
    debug::exit(if ok1 && ok2 && ok3 && edges.is_some() { debug::EXIT_SUCCESS } else { debug::EXIT_FAILURE });
    loop {}
}
