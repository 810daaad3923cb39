//! The int16 fixed-point path on the Cortex-M7 (`hcmpc_firmware_scenario::fixed`): quantizes
//! two networks of the embedded controller's shapes and one of three 64x64 layers on the
//! target, evaluates them one input at a time (`smlad` dot) and in blocks (the network block
//! kernel; tanh through its raw epilogue, an odd input count too), checks the
//! bits against the host's [`EXPECTED`] and prints instructions per multiply-accumulate
//! (SysTick under `qemu -icount shift=0`, 40 instructions per count, see docs/cortex-m7.md);
//! then the trained f_θ's instructions per candidate-step in f32 and int16, and the block =
//! single-input check on edge cases, on tanh at every accumulator scale and on odd input
//! counts. Exits with
//! failure if a hash or a check differs (`ci.sh` runs it).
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
use hcmpc_core::arm::ArmGeometry;
use hcmpc_core::arm::ArmState;
use hcmpc_core::controller::EmbeddedController;
use hcmpc_core::dynamics::LearnedDynamics;
use hcmpc_core::dynamics::Model;
use hcmpc_core::mlp::Activation::{self, Identity, Relu, Tanh};
use hcmpc_core::mlp::LANES;
use hcmpc_core::mlp::Mlp;
use hcmpc_core::mlp::fixed::{QBlock, QDense, QMlp, kernel};
use hcmpc_core::planner::{Evaluation, Rollouts, SafeSampler};
use hcmpc_core::policy::Task;
use hcmpc_core::qdynamics::QuantizedDynamics;
use hcmpc_core::qpolicy::QuantizedPolicy;
use hcmpc_core::rng::{ControlRng, SeedableRng};
use hcmpc_core::supervisor::{DeployConfig, Mode, Supervisor};
use hcmpc_firmware_scenario as scenario;
use hcmpc_firmware_scenario::fixed::{self, EXPECTED, INPUTS, RELU_SCALE, Report, TANH_SCALE, WIDE_SCALE};

static mut M1: MaybeUninit<Mlp<8, 64, 64, 4>> = MaybeUninit::zeroed();
static mut Q1: MaybeUninit<QMlp<8, 64, 64, 4>> = MaybeUninit::zeroed();
static mut X1: [[f32; 8]; INPUTS] = [[0.0; 8]; INPUTS];
static mut M2: MaybeUninit<Mlp<13, 32, 32, 2>> = MaybeUninit::zeroed();
static mut Q2: MaybeUninit<QMlp<13, 32, 32, 2>> = MaybeUninit::zeroed();
static mut X2: [[f32; 13]; INPUTS] = [[0.0; 13]; INPUTS];
static mut QD: MaybeUninit<QuantizedDynamics<64, 64>> = MaybeUninit::zeroed();
static mut QP: MaybeUninit<QuantizedPolicy<13, 32, 32>> = MaybeUninit::zeroed();
static mut WS: MaybeUninit<Rollouts<{ scenario::K }, { scenario::H }>> = MaybeUninit::zeroed();
static mut M3: MaybeUninit<Mlp<64, 64, 64, 64>> = MaybeUninit::zeroed();
static mut Q3: MaybeUninit<QMlp<64, 64, 64, 64>> = MaybeUninit::zeroed();
static mut X3: [[f32; 64]; INPUTS] = [[0.0; 64]; INPUTS];

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    debug::exit(debug::EXIT_FAILURE);
    loop {}
}

/// Instructions `f` took (one SysTick count is 40 under `-icount shift=0`, 50 on mps2-an505).
fn instructions(f: &mut dyn FnMut()) -> u32 {
    let start = SYST::get_current();
    f();
    (start.wrapping_sub(SYST::get_current()) & 0x00FF_FFFF) * INSTR_PER_COUNT
}

/// Guest instructions per SysTick count under `-icount shift=0`: 25 MHz (mps2-an500, an386).
#[cfg(not(fw_systick_20mhz))]
const INSTR_PER_COUNT: u32 = 40;
/// mps2-an505 (Cortex-M33): 20 MHz.
#[cfg(fw_systick_20mhz)]
const INSTR_PER_COUNT: u32 = 50;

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

/// The worst instructions of one step, over the steps, and what they were.
#[derive(Default)]
struct Worst {
    instructions: u32,
    step: usize,
    candidates: u32,
    rounds: u32,
}

impl Worst {
    fn add(&mut self, t: u32, step: usize, candidates: u32, rounds: u32) {
        if t > self.instructions {
            *self = Self { instructions: t, step, candidates, rounds };
        }
    }
}

/// The training mode's full-K round on the int16 dynamics (`SafeSampler::step_model`,
/// K = 128, H = 10, the f32 `fw full` loop's configuration and start, the plant the int16
/// model), with `policy` the candidates drawn around the int16 policy mean
/// (`SafeSampler::step_with`): the worst step and its resampling rounds.
fn full_k_i16(
    ctl: &EmbeddedController,
    q: &QuantizedDynamics<64, 64>,
    policy: Option<&QuantizedPolicy<13, 32, 32>>,
    ws: &mut Rollouts<128, 10>,
) -> Option<(Worst, u32)> {
    let sampler =
        scenario::config(Evaluation::Full, scenario::K, scenario::H).and_then(SafeSampler::new).ok()?;
    let obstacles = scenario::obstacles().ok()?;
    let task = Task { goal: scenario::GOAL, obstacles: &obstacles };
    let mut rng = ControlRng::seed_from_u64(scenario::PLANNER_SEED);
    let mut state = ArmState::from_array(scenario::START);
    let (mut worst, mut errors) = (Worst::default(), 0);
    let none: &[&LearnedDynamics<64, 64>] = &[];
    for step in 0..scenario::STEPS {
        let mut d = None;
        let t = instructions(&mut || {
            d = Some(match policy {
                None => sampler.step_model(q, ctl, none, None, &state, &task, &mut rng, ws),
                Some(p) => sampler.step_with(q, p, ctl, none, None, &state, &task, &mut rng, ws),
            })
        });
        match d {
            Some(Ok(d)) => {
                worst.add(t, step, d.telemetry.candidates, d.telemetry.rounds);
                state = q.predict(&state, &d.action);
            }
            _ => errors += 1,
        }
    }
    Some((worst, errors))
}

/// The deployed mode's adversarial loop on the int16 dynamics (`Supervisor::step_model`,
/// `scenario::deploy_config`, 60 steps from `ADVERSARIAL_START`, the plant the int16
/// model): the worst step (all its chunks, the backup's re-check included), and the steps
/// that were backups, uncertified after a certified one, or closer than δ. With `policy`
/// the candidates are drawn around the int16 policy mean (`Supervisor::step_with`);
/// `config` is the deployed mode's (`scenario::deploy_config`, or `scenario::round_config`:
/// one whole round of K per step); `sc` is the loop.
fn deployed_i16(
    ctl: &EmbeddedController,
    q: &QuantizedDynamics<64, 64>,
    policy: Option<&QuantizedPolicy<13, 32, 32>>,
    config: DeployConfig,
    sc: scenario::Deployed,
    ws: &mut Rollouts<128, 10>,
) -> Option<(Worst, [u32; 4])> {
    let mut sup = Supervisor::<{ scenario::H }>::with_geometry(config, ArmGeometry::REACHER).ok()?;
    let obstacles = scenario::obstacles().ok()?;
    let task = Task { goal: scenario::GOAL, obstacles: &obstacles };
    let mut rng = ControlRng::seed_from_u64(scenario::PLANNER_SEED);
    let mut state = ArmState::from_array(sc.start);
    let mut worst = Worst::default();
    // backups, uncertified after the first certified step, states closer than δ, errors
    let (mut counts, mut certified) = ([0u32; 4], false);
    for step in 0..sc.steps {
        let mut d = None;
        let t = instructions(&mut || {
            d = Some(match policy {
                None => sup.step_model(q, ctl, &state, &task, &mut rng, ws),
                Some(p) => sup.step_with(q, p, ctl, &state, &task, &mut rng, ws),
            })
        });
        let Some(Ok(d)) = d else {
            counts[3] += 1;
            break;
        };
        worst.add(t, step, d.telemetry.candidates, d.telemetry.rounds);
        let ok = !matches!(d.mode, Mode::Backup { certified: false, .. });
        counts[0] += u32::from(matches!(d.mode, Mode::Backup { .. }));
        counts[1] += u32::from(certified && !ok);
        certified |= ok;
        state = q.predict(&state, &d.action);
        let c = ArmGeometry::REACHER.clearance(state.q, &obstacles);
        #[allow(clippy::neg_cmp_op_on_partial_ord)] // a NaN clearance counts
        {
            counts[2] += u32::from(certified && !(c >= scenario::DELTA));
        }
    }
    Some((worst, counts))
}

/// Prints a full-K loop's worst step (`fw fixed NAME …`); whether it ran without errors.
fn print_full_k(name: &str, r: &Option<(Worst, u32)>) -> bool {
    match r {
        Some((w, errors)) => {
            hprintln!(
                "fw fixed {} k=128 h=10 steps={} worst_step={} worst_step_instructions={} worst_rounds={} worst_round_instructions={} errors={} {}",
                name,
                scenario::STEPS,
                w.step,
                w.instructions,
                w.rounds,
                w.instructions / w.rounds.max(1),
                errors,
                if *errors == 0 { "ok" } else { "FAILED" }
            );
            *errors == 0
        }
        None => false,
    }
}

/// tanh at every accumulator scale a checked tanh layer can have (15..=45: Q15 out, shifts
/// 0..=30; 15 is the left shift) through the target's block kernels (the network
/// kernel's raw epilogue and, for layer 1 alone, the row kernel's, then the written-out
/// tanh in both shift directions, two and four values at a time) against the single-input path (`tanh_q` in Rust), on
/// accumulators of every magnitude: the outputs compared, or `None` on a mismatch or a
/// network the loader refused.
fn tanh_scales<const I: usize>(seed: u64) -> Option<usize> {
    let mut r = seed;
    let mut next = move || {
        r = r.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (r >> 32) as u32
    };
    let mut n = 0;
    for f in 15..=45u32 {
        // Layer 1: weights 1, so acc = b + Σ x with b spread over every magnitude below 2³⁰
        // (the overflow proof admits it); layers 2 and 3 read Q15 with w_frac 0..=20.
        let (fi, fw) = ((f / 2) as u8, (f - f / 2) as u8);
        let wf = (f % 21) as u8;
        let mut l1 = QDense::<I, 2> { in_frac: fi, w_frac: fw, out_frac: 15, ..QDense::ZERO };
        let mut l2 = QDense::<2, 2> { in_frac: 15, w_frac: wf, out_frac: 15, ..QDense::ZERO };
        let mut l3 = QDense::<2, 2> { in_frac: 15, w_frac: wf, out_frac: 15, ..QDense::ZERO };
        l1.weight.iter_mut().flatten().for_each(|w| *w = 1);
        let mut big = || (next() as i32) >> (2 + next() % 30);
        l1.bias.iter_mut().for_each(|b| *b = big());
        l2.weight
            .iter_mut()
            .chain(l3.weight.iter_mut())
            .flatten()
            .for_each(|w| *w = (next() as i32 >> 18) as i16);
        l2.bias.iter_mut().chain(l3.bias.iter_mut()).for_each(|b| *b = (next() as i32) >> (3 + next() % 28));
        let q = QMlp::from_parts(l1, l2, l3, Tanh, Tanh).ok()?;
        for _ in 0..8 {
            let mut xb: QBlock<I> = [[0; LANES]; I];
            xb.iter_mut().flatten().for_each(|x| *x = (next() >> 16) as u16 as i16);
            let mut yb: QBlock<2> = [[0; LANES]; 2];
            // Layer 1's outputs 2 bytes past a word: the two-at-a-time tanh (`str`), not the
            // four-at-a-time one the network kernel's word-aligned hidden outputs take.
            #[repr(C, align(4))]
            struct Off {
                _pad: i16,
                q: QBlock<2>,
            }
            let mut hb = Off { _pad: 0, q: [[0; LANES]; 2] };
            q.forward_block_q(&xb, &mut yb);
            q.l1().forward_block(&xb, &mut hb.q, Tanh);
            for l in 0..LANES {
                let x: [i16; I] =
                    core::array::from_fn(|i| xb.get(i).and_then(|r| r.get(l)).copied().unwrap_or(0));
                let mut h = [0i16; 2];
                q.l1().forward(&x, &mut h, Tanh);
                for (o, y) in q.forward_q(&x).iter().enumerate() {
                    if yb.get(o).and_then(|r| r.get(l)) != Some(y) {
                        return None;
                    }
                    n += 1;
                }
                for (o, h) in h.iter().enumerate() {
                    if hb.q.get(o).and_then(|r| r.get(l)) != Some(h) {
                        return None;
                    }
                }
            }
        }
    }
    Some(n)
}

/// An odd input count (the last input paired with 0 in the network kernel: with and without
/// an odd last pair before it, I % 4 = 3 and 1) and an even one, ReLU and identity, random
/// weights and inputs: the block kernel against the single-input path, or `None` on a
/// mismatch or a network the loader refused.
fn odd_inputs<const I: usize>(seed: u64, act: Activation) -> Option<usize> {
    let mut r = seed;
    let mut next = move || {
        r = r.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (r >> 32) as u32
    };
    // |w| < 2⁷, |b| < 2²⁰: within the overflow proof, and most outputs unsaturated.
    let mut l1 = QDense::<I, 6> { in_frac: 8, w_frac: 8, out_frac: 8, ..QDense::ZERO };
    let mut l2 = QDense::<6, 4> { in_frac: 8, w_frac: 8, out_frac: 8, ..QDense::ZERO };
    let mut l3 = QDense::<4, 2> { in_frac: 8, w_frac: 8, out_frac: 8, ..QDense::ZERO };
    let w = l1
        .weight
        .iter_mut()
        .flatten()
        .chain(l2.weight.iter_mut().flatten())
        .chain(l3.weight.iter_mut().flatten());
    w.for_each(|w| *w = (next() as i32 >> 25) as i16);
    let b = l1.bias.iter_mut().chain(l2.bias.iter_mut()).chain(l3.bias.iter_mut());
    b.for_each(|b| *b = next() as i32 >> 12);
    let q = QMlp::from_parts(l1, l2, l3, act, act).ok()?;
    let mut n = 0;
    for _ in 0..16 {
        let mut xb: QBlock<I> = [[0; LANES]; I];
        xb.iter_mut().flatten().for_each(|x| *x = (next() >> 16) as u16 as i16);
        let mut yb: QBlock<2> = [[0; LANES]; 2];
        q.forward_block_q(&xb, &mut yb);
        for l in 0..LANES {
            let x: [i16; I] =
                core::array::from_fn(|i| xb.get(i).and_then(|r| r.get(l)).copied().unwrap_or(0));
            for (o, y) in q.forward_q(&x).iter().enumerate() {
                if yb.get(o).and_then(|r| r.get(l)) != Some(y) {
                    return None;
                }
                n += 1;
            }
        }
    }
    Some(n)
}

/// [`odd_inputs`] over its shapes (I = 1 stays on the row kernel) and both activations.
fn odd_inputs_all() -> Option<usize> {
    let mut n = 0;
    for (k, act) in [Relu, Identity].into_iter().enumerate() {
        let s = 31 + 8 * k as u64;
        n += odd_inputs::<1>(s, act)? + odd_inputs::<3>(s + 1, act)? + odd_inputs::<5>(s + 2, act)?;
        n += odd_inputs::<7>(s + 3, act)? + odd_inputs::<13>(s + 4, act)? + odd_inputs::<15>(s + 5, act)?;
        n += odd_inputs::<16>(s + 6, act)?;
    }
    Some(n)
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
    // The trained f_θ (the flash static's) in int16 beside f32: instructions per
    // candidate-step of `Model::predict_block` (features, normalization, the network, the
    // int16 model's per-lane quantization and dequantization), the candidates' dynamics in a
    // round. Quantized on the 8-64-64-4 network's inputs (sums of three uniforms, the scale
    // of normalized features): the cost does not depend on the scales.
    let f = &hcmpc_firmware_controller::CONTROLLER.dynamics;
    // SAFETY: used only here, once, on one core; all-zero is a valid QuantizedDynamics
    // (Zeroable).
    let qd = unsafe { (*addr_of_mut!(QD)).assume_init_mut() };
    // SAFETY: X1 is only read here, after `fixed::run` filled it; one core.
    let calibration = unsafe { &*core::ptr::addr_of!(X1) };
    let quantized = QuantizedDynamics::quantize(f, calibration).map(|q| *qd = q).is_ok();
    let s: [ArmState; LANES] =
        core::array::from_fn(|l| ArmState::from_array([0.27 - 0.1 * l as f32, -0.05, 3.5, 0.5 * l as f32]));
    let a = [[0.3f32, -0.2]; LANES];
    let (mut y32, mut y16) =
        ([ArmState::from_array([0.0; 4]); LANES], [ArmState::from_array([0.0; 4]); LANES]);
    let t32 = instructions(&mut || f.predict_block(core::hint::black_box(&s), &a, &mut y32));
    let t16 = instructions(&mut || qd.predict_block(core::hint::black_box(&s), &a, &mut y16));
    let finite = y16.iter().chain(&y32).all(|s| s.to_array().iter().all(|v| v.is_finite()));
    let ok4 = quantized && finite;
    hprintln!(
        "fw fixed dynamics per_candidate_step_f32={} per_candidate_step_i16={} {}",
        t32 / LANES as u32,
        t16 / LANES as u32,
        if ok4 { "ok" } else { "FAILED" }
    );
    // The int16 dynamics in the control step (the policy stays f32): a full-K round and the
    // deployed adversarial loop, each step timed whole.
    // SAFETY: used only here, on one core; all-zero is a valid Rollouts (Zeroable).
    let ws = unsafe { (*addr_of_mut!(WS)).assume_init_mut() };
    let ctl = &hcmpc_firmware_controller::CONTROLLER;
    let full = if ok4 { full_k_i16(ctl, qd, None, ws) } else { None };
    let ok5 = print_full_k("i16-full-k", &full);
    // Both networks in int16: the policy quantized on the 13-32-32-2 network's inputs (as
    // f_θ above; the cost does not depend on the scales). All its tanh layers run the
    // network kernel, the odd first one (13 inputs) too.
    // SAFETY: used only here, once, on one core; all-zero is a valid QuantizedPolicy; X2 is
    // only read here, after `fixed::run` filled it.
    let qp = unsafe { (*addr_of_mut!(QP)).assume_init_mut() };
    let obs_calibration = unsafe { &*core::ptr::addr_of!(X2) };
    let qp_ok = QuantizedPolicy::quantize(&ctl.policy, obs_calibration).map(|q| *qp = q).is_ok();
    let both = if ok4 && qp_ok { full_k_i16(ctl, qd, Some(qp), ws) } else { None };
    let ok7 = print_full_k("i16-both-full-k", &both);
    let print_deployed = |name: &str, steps: usize, checks: u32, r: &Option<(Worst, [u32; 4])>| match r {
        Some((w, [backups, uncertified, close, errors])) => {
            let ok = *uncertified == 0 && *close == 0 && *errors == 0;
            hprintln!(
                "fw fixed {} steps={} check_budget={} worst_step={} worst_step_instructions={} worst_candidates={} backups={} uncertified_after={} delta_violations={} errors={} {}",
                name,
                steps,
                checks,
                w.step,
                w.instructions,
                w.candidates,
                backups,
                uncertified,
                close,
                errors,
                if ok { "ok" } else { "FAILED" }
            );
            ok
        }
        None => false,
    };
    let adv = scenario::ADVERSARIAL;
    let (deploy, round) = (scenario::deploy_config(), scenario::round_config());
    let deployed = if ok4 { deployed_i16(ctl, qd, None, deploy, adv, ws) } else { None };
    let ok6 = print_deployed("i16-deployed-adversarial", adv.steps, deploy.check_budget, &deployed);
    // The int16 figure: one whole int16 round of K = 128 candidates per step (both
    // networks in int16, the mean first, the backup's re-check included) on the adversarial
    // loop, whose worst steps spend the whole budget: with the deployed filter and each
    // candidate's own check budget only, then as the round is deployed (the filter's bound
    // of second order, the round's step-wide check budget), on both loops.
    let mut both =
        |config, sc| if ok4 && qp_ok { deployed_i16(ctl, qd, Some(qp), config, sc, ws) } else { None };
    let whole = DeployConfig { budget: scenario::K as u32, ..deploy };
    let r = both(whole, adv);
    let ok8 = print_deployed("i16-both-deployed-adversarial-k128", adv.steps, whole.check_budget, &r);
    let r = both(round, adv);
    let ok9 = print_deployed("i16-both-deployed-adversarial-k128-bounded", adv.steps, round.check_budget, &r);
    let r = both(round, scenario::EASY);
    let ok10 =
        print_deployed("i16-both-deployed-easy-k128-bounded", scenario::EASY.steps, round.check_budget, &r);
    let edges = fixed::edge_cases();
    hprintln!(
        "fw fixed edge_cases outputs={} {}",
        edges.unwrap_or(0),
        if edges.is_some() { "ok" } else { "MISMATCH" }
    );
    let scales = tanh_scales::<2>(21).zip(tanh_scales::<3>(22)).map(|(a, b)| a + b);
    hprintln!(
        "fw fixed tanh_scales outputs={} {}",
        scales.unwrap_or(0),
        if scales.is_some() { "ok" } else { "MISMATCH" }
    );
    let odd = odd_inputs_all();
    hprintln!(
        "fw fixed odd_inputs outputs={} {}",
        odd.unwrap_or(0),
        if odd.is_some() { "ok" } else { "MISMATCH" }
    );
    let checks = edges.is_some() && scales.is_some() && odd.is_some();
    debug::exit(if ok1 && ok2 && ok3 && ok4 && ok5 && ok6 && ok7 && ok8 && ok9 && ok10 && checks {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    loop {}
}
