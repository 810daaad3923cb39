//! hcmpc-core's control step on a Cortex-M7, measured.
//!
//! Embeds the trained controller twice (both from `examples/firmware-controller`): the
//! generated source's `CONTROLLER` (a `static` in flash built at compile time) and the weight
//! blob (`BLOB`, in flash), which it loads through the checked view into RAM. It checks the static, checks that
//! both are the same controller bit for bit, runs the SafeSampler in closed loop on the static
//! (K = 128, H = 10, the embedded profile; full-K, then lazy), the deployed mode
//! (`Supervisor::step`, a budget of 64 candidates per step) on an easy and an adversarial
//! scenario, and a short loop on each copy to show they decide the same. It prints over
//! semihosting, one `fw …` line per
//! figure: instructions per control step (SysTick under `qemu -icount shift=0`: one count is
//! 40 instructions), instructions per multiply-accumulate of the dense block kernel, peak stack
//! of the control step (painted), and a checksum of the decisions that
//! `tests/examples/firmware_reference.rs` reproduces on the host. Exits with failure if the
//! blob or the static is refused, they differ, or a decision breaks the contract.
#![no_std]
#![no_main]

use core::mem::MaybeUninit;
use core::ptr::{addr_of_mut, read_volatile, write_volatile};

use core::hint::black_box;
#[cfg(not(feature = "board"))]
use cortex_m::peripheral::SYST;
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};
use hcmpc_core::arm::{ArmGeometry, ArmState};
use hcmpc_core::blob::BlobView;
use hcmpc_core::controller::EmbeddedController;
use hcmpc_core::mlp::{Activation, Block, Dense, LANES, Mlp, tanh};
use hcmpc_core::planner::{Evaluation, Rollouts};
use hcmpc_core::plant::PlantBounds;
use hcmpc_core::policy::{PolicyStd, Task, sample_gaussian};
use hcmpc_core::rng::{ControlRng, SeedableRng};
use hcmpc_core::safety::{BoundaryLayer, SafetyFilter, SweepConfig};

// The loops, shared with the host reference.
use hcmpc_firmware_scenario as scenario;
use scenario::{H, K, MAX_STEPS, ModeKind, SHORT_STEPS, STEPS};

// The trainer's export (examples/firmware/regenerate.sh): `CONTROLLER` and `BLOB`, in flash.
use hcmpc_firmware_controller::{self as weights, BLOB, BLOB_LEN};

/// The blob's controller and the workspace: static RAM (.bss), nothing on the stack. (The
/// flash static `weights::CONTROLLER` needs no RAM; this copy is only the blob's path.)
static mut LOADED: MaybeUninit<EmbeddedController> = MaybeUninit::zeroed();
static mut WORKSPACE: MaybeUninit<Rollouts<K, H>> = MaybeUninit::zeroed();

/// Guest instructions per SysTick count with `-icount shift=0` (1 ns per instruction, 25 MHz).
#[cfg(all(not(feature = "board"), not(fw_systick_20mhz)))]
const INSTR_PER_COUNT: u32 = 40;
/// The same on mps2-an505 (Cortex-M33), whose SysTick runs at 20 MHz.
#[cfg(all(not(feature = "board"), fw_systick_20mhz))]
const INSTR_PER_COUNT: u32 = 50;
/// What the figures count: under QEMU, guest instructions.
#[cfg(not(feature = "board"))]
const UNIT: &str = "instructions";
/// On a board (feature `board`) the figures are core cycles, from the DWT cycle counter.
#[cfg(feature = "board")]
const UNIT: &str = "cycles";
#[cfg(feature = "board")]
const INSTR_PER_COUNT: u32 = 1;
/// Stack painted below the caller of a control step.
const PAINT_BYTES: usize = 32 * 1024;
const PAINT: u32 = 0xC0DE_F00D;

#[cfg(not(feature = "board"))]
fn ticks() -> u32 {
    SYST::get_current()
}

/// Instructions between two SysTick readings (it counts down, 24 bits).
#[cfg(not(feature = "board"))]
fn instructions(start: u32, end: u32) -> u32 {
    (start.wrapping_sub(end) & 0x00FF_FFFF) * INSTR_PER_COUNT
}

#[cfg(feature = "board")]
fn ticks() -> u32 {
    cortex_m::peripheral::DWT::cycle_count()
}

/// Cycles between two DWT readings (it counts up, 32 bits).
#[cfg(feature = "board")]
fn instructions(start: u32, end: u32) -> u32 {
    end.wrapping_sub(start)
}

#[inline(always)]
fn sp() -> usize {
    cortex_m::register::msp::read() as usize
}

/// Times each control step and measures its stack; keeps what each deployed step did.
struct Meter {
    instructions: [u32; MAX_STEPS],
    candidates: [u32; MAX_STEPS],
    modes: [Option<ModeKind>; MAX_STEPS],
    stack_peak: usize,
    overhead: u32,
}

impl Meter {
    fn new(overhead: u32) -> Self {
        Self {
            instructions: [0; MAX_STEPS],
            candidates: [0; MAX_STEPS],
            modes: [None; MAX_STEPS],
            stack_peak: 0,
            overhead,
        }
    }
}

impl scenario::Probe for Meter {
    #[inline(always)]
    fn around<R, F: FnOnce() -> R>(&mut self, step: usize, f: F) -> R {
        // Paint below the current stack pointer (no interrupt is enabled, so nothing else
        // writes there), leaving 256 bytes for this frame's spills.
        let top = (sp() - 256) & !3;
        let bottom = top - PAINT_BYTES;
        for a in (bottom..top).step_by(4) {
            // SAFETY: free stack below SP, 4-aligned, inside RAM (4 MiB, stack at its top).
            unsafe { write_volatile(a as *mut u32, PAINT) };
        }
        let t0 = ticks();
        let r = f();
        let t1 = ticks();
        let mut low = top;
        for a in (bottom..top).step_by(4) {
            // SAFETY: as above.
            if unsafe { read_volatile(a as *const u32) } != PAINT {
                low = a;
                break;
            }
        }
        self.stack_peak = self.stack_peak.max(top + 256 - low);
        if let Some(slot) = self.instructions.get_mut(step) {
            *slot = instructions(t0, t1).saturating_sub(self.overhead);
        }
        r
    }
    fn record(&mut self, step: usize, record: &scenario::StepRecord) {
        if let (Some(c), Some(m)) = (self.candidates.get_mut(step), self.modes.get_mut(step)) {
            *c = record.candidates;
            *m = Some(record.mode);
        }
    }
}

/// min, median, max.
fn stats(xs: &mut [u32]) -> (u32, u32, u32) {
    xs.sort_unstable();
    let n = xs.len();
    match (xs.first(), xs.get(n / 2), xs.last()) {
        (Some(a), Some(b), Some(c)) => (*a, *b, *c),
        _ => (0, 0, 0),
    }
}

fn fail(what: &str) -> ! {
    hprintln!("fw FAIL {}", what);
    debug::exit(debug::EXIT_FAILURE);
    loop {}
}

/// Instructions of the cheapest of `reps` runs of `f`, timer overhead removed.
fn time_min(reps: usize, overhead: u32, mut f: impl FnMut()) -> u32 {
    let mut best = u32::MAX;
    for _ in 0..reps {
        let t0 = ticks();
        f();
        let t1 = ticks();
        best = best.min(instructions(t0, t1).saturating_sub(overhead));
    }
    best
}

/// `a` and `b` hold the same floats, bit for bit (-0 and +0 differ), and are equal (`==` also
/// covers the activations, the observation layout and the normalizers' 1/(σ+ε)).
fn same_bits(a: &EmbeddedController, b: &EmbeddedController) -> bool {
    fn eq(x: &[f32], y: &[f32]) -> bool {
        x.len() == y.len() && x.iter().zip(y).all(|(x, y)| x.to_bits() == y.to_bits())
    }
    fn mlp<const I: usize, const H1: usize, const H2: usize, const O: usize>(
        x: &Mlp<I, H1, H2, O>,
        y: &Mlp<I, H1, H2, O>,
    ) -> bool {
        eq(x.l1.weight.as_flattened(), y.l1.weight.as_flattened())
            && eq(&x.l1.bias, &y.l1.bias)
            && eq(x.l2.weight.as_flattened(), y.l2.weight.as_flattened())
            && eq(&x.l2.bias, &y.l2.bias)
            && eq(x.l3.weight.as_flattened(), y.l3.weight.as_flattened())
            && eq(&x.l3.bias, &y.l3.bias)
    }
    let (ad, bd, ap, bp) = (&a.dynamics, &b.dynamics, &a.policy, &b.policy);
    let scalars = |c: &EmbeddedController| {
        [
            c.dynamics.input.eps(),
            c.dynamics.delta.eps(),
            c.policy.obs_norm.eps(),
            c.geometry.l1(),
            c.geometry.l2(),
            c.geometry.radius(),
            c.dt,
        ]
    };
    a == b
        && mlp(&ad.net, &bd.net)
        && mlp(&ap.mean, &bp.mean)
        && eq(ad.input.mean(), bd.input.mean())
        && eq(ad.input.std(), bd.input.std())
        && eq(ad.delta.mean(), bd.delta.mean())
        && eq(ad.delta.std(), bd.delta.std())
        && eq(ap.obs_norm.mean(), bp.obs_norm.mean())
        && eq(ap.obs_norm.std(), bp.obs_norm.std())
        && eq(&a.policy_std, &b.policy_std)
        && eq(&a.bounds.low(), &b.bounds.low())
        && eq(&a.bounds.high(), &b.bounds.high())
        && eq(&scalars(a), &scalars(b))
}

/// Instructions per multiply-accumulate, in thousandths.
fn per_mac_milli(instr: u32, macs: usize) -> u32 {
    (u64::from(instr) * 1000 / macs.max(1) as u64) as u32
}

#[entry]
fn main() -> ! {
    let Some(mut cp) = cortex_m::Peripherals::take() else { fail("peripherals") };
    cp.SYST.set_clock_source(SystClkSource::Core);
    cp.SYST.set_reload(0x00FF_FFFF);
    cp.SYST.clear_current();
    cp.SYST.enable_counter();
    // QEMU does not model the DWT cycle counter; a real Cortex-M7 does.
    #[cfg(feature = "board")]
    {
        cp.DCB.enable_trace();
        cp.DWT.enable_cycle_counter();
    }

    // The reading itself: two back-to-back reads.
    let overhead = time_min(8, 0, || {});
    hprintln!(
        "fw timer unit={} overhead_instructions={} instr_per_count={}",
        UNIT,
        overhead,
        INSTR_PER_COUNT
    );

    // SAFETY: the only references to these statics, taken once.
    let loaded: &mut EmbeddedController = unsafe { (*addr_of_mut!(LOADED)).assume_init_mut() };
    let ws: &mut Rollouts<K, H> = unsafe { (*addr_of_mut!(WORKSPACE)).assume_init_mut() };

    let t0 = ticks();
    let view = match BlobView::new_checked(&BLOB) {
        Ok(v) => v,
        Err(_) => fail("blob refused by new_checked"),
    };
    let t1 = ticks();
    // The firmware is built for Reacher's arm: a blob trained for another is refused.
    if view.load_into_for(loaded, &ArmGeometry::REACHER).is_err() {
        fail("blob refused by load_into_for (Reacher's geometry)");
    }
    let t2 = ticks();
    hprintln!(
        "fw blob bytes={} payload_crc={:#010x} check_instructions={} load_instructions={}",
        BLOB_LEN,
        view.payload_crc(),
        instructions(t0, t1).saturating_sub(overhead),
        instructions(t1, t2).saturating_sub(overhead)
    );

    // The flash static: built by the compiler through the core's const constructors; what
    // they do not check (finite weights, observation size, Σ) is checked here, once.
    let ctl: &EmbeddedController = &weights::CONTROLLER;
    let t0 = ticks();
    let static_ok = ctl.check().is_ok();
    let t1 = ticks();
    let same = same_bits(ctl, loaded);
    hprintln!(
        "fw static check={} equals_blob={} check_instructions={} address={:#010x}",
        if static_ok { "ok" } else { "FAIL" },
        if same { "ok" } else { "FAIL" },
        instructions(t0, t1).saturating_sub(overhead),
        ctl as *const EmbeddedController as usize
    );
    if !static_ok {
        fail("weights::CONTROLLER refused by check()");
    }
    if !same {
        fail("weights::CONTROLLER differs from the blob's controller");
    }

    // Dense kernels: one block (LANES candidates) through the 64x64 layer, and through both
    // whole networks.
    let mut x64: Block<64> = [[0.0; LANES]; 64];
    for (i, row) in x64.iter_mut().enumerate() {
        for (l, v) in row.iter_mut().enumerate() {
            *v = (i as f32 - 31.5) * 0.03 + l as f32 * 0.1;
        }
    }
    let mut y64: Block<64> = [[0.0; LANES]; 64];
    let l2 = &ctl.dynamics.net.l2;
    let dense = time_min(8, overhead, || {
        l2.forward_block(black_box(&x64), &mut y64, Activation::Relu);
        black_box(&mut y64);
    });
    let dense_macs = 64 * 64 * LANES;
    let mut xd: Block<8> = [[0.0; LANES]; 8];
    xd.copy_from_slice(&x64[..8]);
    let mut yd: Block<4> = [[0.0; LANES]; 4];
    let dyn_net = &ctl.dynamics.net;
    let dynamics = time_min(8, overhead, || {
        dyn_net.forward_block(black_box(&xd), &mut yd);
        black_box(&mut yd);
    });
    let dyn_macs = Mlp::<8, 64, 64, 4>::MACS * LANES;
    let mut xp: Block<13> = [[0.0; LANES]; 13];
    xp.copy_from_slice(&x64[..13]);
    let mut yp: Block<2> = [[0.0; LANES]; 2];
    let pol_net = &ctl.policy.mean;
    let policy = time_min(8, overhead, || {
        pol_net.forward_block(black_box(&xp), &mut yp);
        black_box(&mut yp);
    });
    let pol_macs = Mlp::<13, 32, 32, 2>::MACS * LANES;
    let xs: [f32; 64] = core::array::from_fn(|i| x64[i][0]);
    let mut ys = [0.0f32; 64];
    let single = time_min(8, overhead, || {
        l2.forward(black_box(&xs), &mut ys);
        black_box(&mut ys);
    });
    // The activations' share: the policy's 32x32 layer with identity and with tanh.
    let mut x32: Block<32> = [[0.0; LANES]; 32];
    x32.copy_from_slice(&x64[..32]);
    let mut y32: Block<32> = [[0.0; LANES]; 32];
    let p2 = &ctl.policy.mean.l2;
    let [ident32, tanh32] = [Activation::Identity, Activation::Tanh].map(|act| {
        time_min(4, overhead, || {
            p2.forward_block(black_box(&x32), &mut y32, act);
            black_box(&mut y32);
        })
    });
    hprintln!(
        "fw kernel dense32x32_block identity_instructions={} tanh_instructions={} instructions_per_tanh={}",
        ident32,
        tanh32,
        tanh32.saturating_sub(ident32) / (32 * LANES as u32)
    );
    hprintln!(
        "fw kernel dense64x64_block lanes={} instructions={} macs={} instr_per_mac_milli={}",
        LANES,
        dense,
        dense_macs,
        per_mac_milli(dense, dense_macs)
    );
    hprintln!(
        "fw kernel dense64x64_single instructions={} macs={} instr_per_mac_milli={}",
        single,
        64 * 64,
        per_mac_milli(single, 64 * 64)
    );
    hprintln!(
        "fw kernel dynamics_mlp_block instructions={} macs={} instr_per_mac_milli={}",
        dynamics,
        dyn_macs,
        per_mac_milli(dynamics, dyn_macs)
    );
    hprintln!(
        "fw kernel policy_mlp_block instructions={} macs={} instr_per_mac_milli={}",
        policy,
        pol_macs,
        per_mac_milli(policy, pol_macs)
    );

    // Where a candidate-step goes: one block of LANES candidates through f_θ (features,
    // normalization, network, Δ), through μ_φ (observations, network), the Gaussian draws,
    // and the filter over one H-step trajectory.
    {
        let states: [ArmState; LANES] =
            core::array::from_fn(|l| ArmState::from_array([0.1 * l as f32, -0.2, 0.3, -0.1]));
        let actions: [[f32; 2]; LANES] = core::array::from_fn(|l| [0.2 * l as f32 - 0.3, 0.1]);
        let mut next = [ArmState::default(); LANES];
        let dynamics = &ctl.dynamics;
        let predict = time_min(4, overhead, || {
            dynamics.predict_block(black_box(&states), black_box(&actions), &mut next);
            black_box(&mut next);
        });
        let Ok(obstacles) = scenario::obstacles() else { fail("obstacles") };
        let task = Task { goal: scenario::GOAL, obstacles: &obstacles };
        let mut means = [[0.0f32; 2]; LANES];
        let (policy, g) = (&ctl.policy, ctl.geometry);
        let mean = time_min(4, overhead, || {
            policy.mean_block(&g, black_box(&states), &task, &mut means);
            black_box(&mut means);
        });
        let Ok(std) = PolicyStd::new(scenario::POLICY_STD) else { fail("std") };
        let mut rng = ControlRng::seed_from_u64(1);
        let bounds = ctl.bounds;
        let sample = time_min(4, overhead, || {
            for m in &means {
                black_box(sample_gaussian(&mut rng, *m, &std, &bounds));
            }
        });
        let Ok(cfg) = scenario::config(Evaluation::Full, K, H) else { fail("config") };
        let Ok(filter) = SafetyFilter::new(ctl.geometry, &obstacles, cfg.layer, cfg.sweep) else {
            fail("filter")
        };
        let start = ArmState::from_array(scenario::START);
        let traj: [ArmState; H] =
            core::array::from_fn(|t| ArmState::from_array([0.02 * t as f32, -0.01 * t as f32, 1.0, -0.5]));
        let mut verdict_safe = false;
        let check = time_min(4, overhead, || {
            verdict_safe = black_box(filter.check(black_box(&start), traj.iter())).safe;
        });
        hprintln!(
            "fw breakdown block_of_lanes={} predict_block={} mean_block={} gaussian_draws={} filter_check_h{}={} (safe={})",
            LANES,
            predict,
            mean,
            sample,
            H,
            check,
            verdict_safe
        );
    }

    // The filter's unit costs: one clearance (forward kinematics, two capsule distances), and
    // one bisection check of the deployed filter (plant bounds, SweepConfig::DEPLOYED) on
    // the near-miss motions of a sweep past the obstacle: (instructions − those of the
    // trajectory's checks-free part) / checks, estimated from the most expensive one. And
    // the core's `vsqrt.f32` against libm's integer `sqrtf`, bit for bit, on a stride over
    // every f32 and the edge cases (IEEE 754 rounds a square root correctly: the same bits).
    {
        let Ok(obstacles) = scenario::obstacles() else { fail("obstacles") };
        let g = ctl.geometry;
        let qs: [[f32; 2]; 8] = core::array::from_fn(|i| [0.4 * i as f32 - 1.4, 0.3 * i as f32 - 0.9]);
        let clearance = time_min(4, overhead, || {
            for q in &qs {
                black_box(g.clearance(black_box(*q), &obstacles));
            }
        }) / qs.len() as u32;
        let Ok(layer) = BoundaryLayer::new(scenario::DELTA) else { fail("layer") };
        let Ok(filter) = SafetyFilter::new(g, &obstacles, layer, SweepConfig::DEPLOYED)
            .and_then(|f| f.with_plant(PlantBounds::REACHER, 0.25))
        else {
            fail("deployed filter")
        };
        // Joint 1 swinging at 8-11 rad/s with joint 2 held: the sweep that needs the most
        // checks (and is refused, out of checks, or certified near the end of the budget).
        let sweep = |i: u32| {
            let (w, q2, q1) =
                (8.0 + (i % 4) as f32, 0.3 + (i / 4) as f32 * 0.0125, -1.5 + (i % 7) as f32 * 0.3);
            let start = ArmState { q: [q1, q2], qd: [w, 0.0] };
            let traj: [ArmState; H] =
                core::array::from_fn(|t| ArmState { q: [q1 + w * 0.02 * (t + 1) as f32, q2], qd: [w, 0.0] });
            (start, traj)
        };
        let (mut worst, mut worst_checks) = (0u32, 0u32);
        for i in 0..800 {
            let (start, traj) = sweep(i);
            let c = filter.check(&start, traj.iter()).sweep_checks;
            if c > worst_checks {
                (worst, worst_checks) = (i, c);
            }
        }
        let (start, traj) = sweep(worst);
        let near = time_min(4, overhead, || {
            black_box(filter.check(black_box(&start), traj.iter()));
        });
        // The checks-free part: its states' clearances, the motions' and the stop box's
        // settings (the rest of a zero-check verdict of the same length).
        let (start0, traj0) = (
            ArmState { q: [-2.5, 0.3], qd: [8.0, 0.0] },
            core::array::from_fn::<_, H, _>(|t| ArmState {
                q: [-2.5 + 0.16 * (t + 1) as f32, 0.3],
                qd: [8.0, 0.0],
            }),
        );
        let clear = filter.check(&start0, traj0.iter());
        let base = time_min(4, overhead, || {
            black_box(filter.check(black_box(&start0), traj0.iter()));
        });
        let per_check = near.saturating_sub(base) / worst_checks.max(1);
        // The same with the bound of second order (`SweepConfig::ROUND`, a whole round's
        // filter): its most expensive sweep of the same family and the cost of one of its
        // checks (a distance and its gradient per link and obstacle, and the bounds).
        let Ok(round) = SafetyFilter::new(g, &obstacles, layer, SweepConfig::ROUND)
            .and_then(|f| f.with_plant(PlantBounds::REACHER, 0.25))
        else {
            fail("round filter")
        };
        let (mut worst2, mut checks2) = (0u32, 0u32);
        for i in 0..800 {
            let (start, traj) = sweep(i);
            let c = round.check(&start, traj.iter()).sweep_checks;
            if c > checks2 {
                (worst2, checks2) = (i, c);
            }
        }
        let (start2, traj2) = sweep(worst2);
        let near2 = time_min(4, overhead, || {
            black_box(round.check(black_box(&start2), traj2.iter()));
        });
        let per_check2 = near2.saturating_sub(base) / checks2.max(1);
        let mut sqrt_inputs = 0u32;
        let mut sqrt_ok = true;
        let specials =
            [0.0f32, -0.0, f32::MIN_POSITIVE, f32::from_bits(1), f32::MAX, f32::INFINITY, 1.0, 2.0, 0.25];
        let mut check_sqrt = |x: f32| {
            let (a, b) = (hcmpc_core::lanes::sqrtf(x), libm::sqrtf(x));
            sqrt_ok &= a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
            sqrt_inputs += 1;
        };
        specials.iter().for_each(|x| check_sqrt(*x));
        check_sqrt(-1.0);
        check_sqrt(f32::NAN);
        // Odd stride: every exponent, sign and low-bit pattern class is hit.
        let mut bits = 0u32;
        for _ in 0..(1u32 << 18) {
            check_sqrt(f32::from_bits(bits));
            bits = bits.wrapping_add(16_411);
        }
        hprintln!(
            "fw filter clearance_instructions={} deployed_near_miss_instructions={} checks={} checks_free_instructions={} (checks={}) instructions_per_check={} second_order_near_miss_instructions={} second_order_checks={} second_order_instructions_per_check={} sqrtf_inputs={} sqrtf={} hw_sqrt={}",
            clearance,
            near,
            worst_checks,
            base,
            clear.sweep_checks,
            per_check,
            near2,
            checks2,
            per_check2,
            sqrt_inputs,
            if sqrt_ok { "ok" } else { "MISMATCH" },
            hcmpc_core::lanes::HW_SQRT
        );
        if !sqrt_ok {
            fail("vsqrt.f32 differs from libm's sqrtf");
        }
    }

    // The contract on this core: a block gives the single-input kernel's bits, lane by lane,
    // activation included (ReLU and tanh, each with its own epilogue in the block kernel).
    let relu = |v: f32| if v < 0.0 { 0.0 } else { v };
    let mut same = true;
    for l in 0..LANES {
        let xs: [f32; 64] = core::array::from_fn(|i| x64[i][l]);
        l2.forward(&xs, &mut ys);
        same &= ys.iter().zip(&y64).all(|(s, b)| b.get(l).is_some_and(|b| b.to_bits() == relu(*s).to_bits()));
    }
    // Inputs over the whole range of tanh, clamp included: the 32x32 layer, weights x 8.
    let mut p2_wide = p2.clone();
    p2_wide.weight.iter_mut().flatten().for_each(|w| *w *= 8.0);
    p2_wide.forward_block(&x32, &mut y32, Activation::Tanh);
    for l in 0..LANES {
        let xs: [f32; 32] = core::array::from_fn(|i| x32[i][l]);
        let mut ys32 = [0.0f32; 32];
        p2_wide.forward(&xs, &mut ys32);
        same &=
            ys32.iter().zip(&y32).all(|(s, b)| b.get(l).is_some_and(|b| b.to_bits() == tanh(*s).to_bits()));
    }
    // Edge cases through both epilogues: NaN stays NaN, -0 stays -0, ±100 clamp.
    let edge = Dense::<1, 2> { weight: [[f32::NAN], [-1.0]], bias: [0.0, -0.0] };
    let xe: Block<1> = [core::array::from_fn(|l| [0.0, 100.0, -100.0, 2.0].get(l).copied().unwrap_or(3.0))];
    for (act, f) in [(Activation::Relu, &relu as &dyn Fn(f32) -> f32), (Activation::Tanh, &tanh)] {
        let mut ye: Block<2> = [[0.0; LANES]; 2];
        edge.forward_block(black_box(&xe), &mut ye, act);
        for l in 0..LANES {
            let mut single = [0.0f32; 2];
            edge.forward(&[xe[0][l]], &mut single);
            for (o, v) in single.iter().enumerate() {
                same &= ye[o][l].to_bits() == f(*v).to_bits();
            }
        }
        same &= ye[0][0].is_nan() && ye[1][0].to_bits() == (-0.0f32).to_bits();
    }
    hprintln!("fw selfcheck block_equals_single={}", if same { "ok" } else { "FAIL" });
    let mut ok = same;

    let mut stack_peak = 0;
    let mut full_k_worst = 0;
    for evaluation in [Evaluation::Full, Evaluation::Lazy] {
        let setup = scenario::Setup::profile(evaluation);
        let mut meter = Meter::new(overhead);
        let s = scenario::run(ctl, ws, setup, &mut meter);
        let (min, median, max) = stats(meter.instructions.get_mut(..STEPS).unwrap_or(&mut []));
        if evaluation == Evaluation::Full {
            full_k_worst = max;
        }
        let mode = scenario::mode_name(evaluation);
        hprintln!("fw {} {}", mode, s);
        hprintln!(
            "fw {} steps={} k={} h={} instructions_min={} instructions_median={} instructions_max={} stack_peak_bytes={}",
            mode,
            STEPS,
            K,
            H,
            min,
            median,
            max,
            meter.stack_peak
        );
        ok &= s.errors == 0 && s.violations == 0;
        stack_peak = stack_peak.max(meter.stack_peak);
    }

    // The deployed mode (Supervisor::step, 64 candidates per step at most): every step
    // timed whole (its chunks, the backup's re-check or the brake phase's box).
    let mut deployed_worst = 0;
    for sc in scenario::DEPLOYED {
        let mut meter = Meter::new(overhead);
        let s = scenario::run_deployed(ctl, ws, &sc, &mut meter);
        let n = (s.steps as usize).min(MAX_STEPS);
        hprintln!("fw {} {}", sc.name, s);
        // The worst step, and the worst step of each mode and of each candidate count.
        let mut worst = (0usize, 0u32);
        let mut by_mode = [0u32; 5];
        let mut by_chunks = [0u32; scenario::CHUNK_SLOTS];
        for t in 0..n {
            let (Some(&i), Some(&c), Some(&m)) =
                (meter.instructions.get(t), meter.candidates.get(t), meter.modes.get(t))
            else {
                continue;
            };
            if i > worst.1 {
                worst = (t, i);
            }
            if let Some(w) = m.and_then(|m| by_mode.get_mut(m as usize)) {
                *w = (*w).max(i);
            }
            if let Some(w) = by_chunks.get_mut(c as usize / hcmpc_core::planner::LAZY_CHUNK) {
                *w = (*w).max(i);
            }
        }
        let (wt, _) = worst;
        let worst_mode = meter.modes.get(wt).copied().flatten().map_or("none", ModeKind::name);
        let worst_candidates = meter.candidates.get(wt).copied().unwrap_or(0);
        let (min, median, max) = stats(meter.instructions.get_mut(..n).unwrap_or(&mut []));
        hprintln!(
            "fw {} steps={} k={} h={} budget={} instructions_min={} instructions_median={} instructions_max={} worst_step={} worst_mode={} worst_candidates={} stack_peak_bytes={}",
            sc.name,
            n,
            K,
            H,
            scenario::DEPLOY_BUDGET,
            min,
            median,
            max,
            wt,
            worst_mode,
            worst_candidates,
            meter.stack_peak
        );
        let [np, bk, bp, bu, br] = by_mode;
        hprintln!(
            "fw {} worst_by_mode new_plan={} backup={} brake_phase={} backup_uncertified={} brake={}",
            sc.name,
            np,
            bk,
            bp,
            bu,
            br
        );
        hprintln!(
            "fw {} worst_by_candidates c1={} c32={} c64={}",
            sc.name,
            by_chunks.first().copied().unwrap_or(0),
            by_chunks.get(1).copied().unwrap_or(0),
            by_chunks.get(2).copied().unwrap_or(0)
        );
        ok &= s.errors == 0
            && s.delta_violations == 0
            && s.collisions == 0
            && s.bad_actions == 0
            && s.uncertified_after == 0
            && s.odd_candidates == 0;
        stack_peak = stack_peak.max(meter.stack_peak);
        deployed_worst = deployed_worst.max(max);
    }
    hprintln!(
        "fw compare deployed_worst_step={} full_k_worst_step={} deployed_per_full_milli={}",
        deployed_worst,
        full_k_worst,
        (u64::from(deployed_worst) * 1000 / u64::from(full_k_worst.max(1))) as u32
    );

    // The blob's RAM copy decides as the flash static does: a short loop on each. (Timed too:
    // under QEMU the same instructions; on a board, flash against RAM.)
    for evaluation in [Evaluation::Full, Evaluation::Lazy] {
        let setup = scenario::Setup { steps: SHORT_STEPS, ..scenario::Setup::profile(evaluation) };
        let mut meter_static = Meter::new(overhead);
        let mut meter_blob = Meter::new(overhead);
        let from_static = scenario::run(ctl, ws, setup, &mut meter_static);
        let from_blob = scenario::run(loaded, ws, setup, &mut meter_blob);
        let identical = from_static.checksum == from_blob.checksum;
        let median = |m: &mut Meter| stats(m.instructions.get_mut(..SHORT_STEPS).unwrap_or(&mut [])).1;
        hprintln!(
            "fw short {} steps={} static_checksum={:#018x} blob_checksum={:#018x} identical={} static_median={} blob_median={}",
            scenario::mode_name(evaluation),
            SHORT_STEPS,
            from_static.checksum,
            from_blob.checksum,
            if identical { "ok" } else { "FAIL" },
            median(&mut meter_static),
            median(&mut meter_blob)
        );
        ok &= identical && from_static.errors == 0 && from_blob.errors == 0;
    }

    // What fits a budget: full-K steps of smaller k x h on the same workspace.
    for (k, h) in [(64, 10), (88, 8), (104, 6)] {
        let steps = 20;
        let setup = scenario::Setup { evaluation: Evaluation::Full, k, h, steps };
        let mut meter = Meter::new(overhead);
        let s = scenario::run(ctl, ws, setup, &mut meter);
        let (min, median, max) = stats(meter.instructions.get_mut(..steps).unwrap_or(&mut []));
        hprintln!(
            "fw fit steps={} k={} h={} instructions_min={} instructions_median={} instructions_max={} max_rounds={} errors={} violations={}",
            steps,
            k,
            h,
            min,
            median,
            max,
            s.max_rounds,
            s.errors,
            s.violations
        );
        ok &= s.errors == 0 && s.violations == 0;
    }
    // controller_bytes: the blob's RAM copy; the static the loop runs on is in flash.
    hprintln!(
        "fw ram controller_bytes={} workspace_bytes={} stack_peak_bytes={}",
        core::mem::size_of::<EmbeddedController>(),
        core::mem::size_of::<Rollouts<K, H>>(),
        stack_peak
    );
    if !ok {
        fail("a control step was refused or a decision broke the contract");
    }
    hprintln!("fw done");
    debug::exit(debug::EXIT_SUCCESS);
    loop {}
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    hprintln!("fw FAIL panic: {}", info);
    debug::exit(debug::EXIT_FAILURE);
    loop {}
}
