//! Adversarial tests of the brake tail (a plan cut short where the rest of the horizon cannot
//! be certified, its last state held by the brake). Searching for a certified step followed
//! by an uncertified one under plant = model found that the tail's stop box was certified
//! with a check budget of its own while the supervisor's re-check of the remainder shares
//! one budget between the motions and the box: 4 of the 3000 runs of
//! `recursive_feasibility_with_the_tail_and_small_sweep_budgets` (seeds 425, 1113, 1419 and
//! 1657) had a certified step followed by an uncertified one. A cut plan is now certified by
//! `SafetyFilter::check` over its prefix, and these are its regression tests.
//!
//! Two tiers: `cargo test --release` runs every 11th seed of the adversarial loop (all its
//! variants: 11 is prime to every period the seed is split by); `cargo test --release --
//! --ignored` runs all 3000.

mod common;
use common::*;
use hcmpc_core::planner::{Evaluation, Rollouts, SafeSampler, SafeSamplerConfig, Status};
use hcmpc_core::policy::{PolicyStd, Task};
use hcmpc_core::rng::{ControlRng, SeedableRng};
use hcmpc_core::safety::{BoundaryLayer, SafetyFilter, SweepConfig};
use hcmpc_core::supervisor::{
    DeployConfig, Mode, MonitorConfig, OutOfBounds, Response, SensingError, Supervisor,
};

/// The fuzz-like case of `seed`: H, the sweep budget, the controller, the obstacle, the
/// task's goal, the candidate budget and the start.
struct Case {
    h: usize,
    max_checks: u32,
    sweep: SweepConfig,
    c: Box<TestController>,
    obs: [hcmpc_core::arm::Obstacle; 1],
    budget: u32,
    start: hcmpc_core::arm::ArmState,
}

fn case(seed: u64) -> Case {
    let mut r = ControlRng::seed_from_u64(seed ^ 0xdead_beef);
    let mut u = |lo: f32, hi: f32| {
        lo + (hi - lo) * ((hcmpc_core::rng::Rng::next_u32(&mut r) >> 8) as f32 / 16_777_216.0)
    };
    let h = 1 + (seed % 10) as usize;
    let max_checks = [4u32, 8, 16, 32][(seed / 10 % 4) as usize];
    let obs = [obstacle(u(-0.2, 0.2), u(-0.2, 0.2), u(0.01, 0.05))];
    let start = state(u(-3.1, 3.1), u(-2.5, 2.5), u(-8.0, 8.0), u(-8.0, 8.0));
    Case {
        h,
        max_checks,
        sweep: SweepConfig { tolerance: 1e-3, max_checks, second_order: false },
        c: controller(seed),
        obs,
        budget: 32 * (1 + (seed % 3) as u32),
        start,
    }
}

fn deploy(k: usize, h: usize, delta: f32, budget: u32, sweep: SweepConfig) -> DeployConfig {
    DeployConfig {
        sampler: SafeSamplerConfig {
            plant: Some(toy_plant()),
            brake_gain: 1.0,
            sweep,
            brake_tail: true,
            ..sampler_config(k, h, delta, Evaluation::Lazy)
        },
        budget,
        monitor: MonitorConfig {
            max_error_q: 1e-4,
            max_error_qd: 1e-3,
            response: Response::KeepBackup,
            out_of_bounds: OutOfBounds::OFF,
        },
        sensing: SensingError::NONE,
        adapt: false,
        rescue: None,
        check_budget: u32::MAX,
        shield: false,
    }
}

/// The existing "cut plan = check over its prefix" test, with the deployed sweep budget
/// (32 checks per trajectory) instead of DEFAULT's 256: the tail's plan must pass `check`
/// over its m states with the same filter.
#[test]
fn tail_plan_passes_check_over_its_prefix_with_the_deployed_budget() {
    let g = reacher();
    let h = 10;
    let mut bad = Vec::new();
    let mut cut = 0;
    for max_checks in [32u32, 16, 8] {
        let sweep = SweepConfig { tolerance: 1e-3, max_checks, second_order: false };
        let cfg = SafeSamplerConfig {
            plant: Some(toy_plant()),
            brake_gain: 1.0,
            resample_rounds: 0,
            brake_tail: true,
            sweep,
            std: PolicyStd::new([0.1, 0.1]).unwrap(),
            ..sampler_config(16, h, 0.003, Evaluation::Full)
        };
        let with = SafeSampler::new(cfg).unwrap();
        let mut ws = boxed::<Rollouts<64, 10>>();
        for case in 0..600u64 {
            let mut c = controller(case);
            c.policy.mean.l3.weight.iter_mut().flatten().for_each(|w| *w *= 30.0);
            let u = |k: u64| ((case.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> (8 * k)) & 0xff) as f32 / 255.0;
            let obs = [obstacle(0.16 * u(0) - 0.08, 0.16 * u(1) - 0.08 + 0.12, 0.02 + 0.02 * u(2))];
            let task = Task { goal: [0.0, -0.15], obstacles: &obs };
            let rest = case % 2 == 0;
            let v = if rest { [0.0; 2] } else { [6.0 * u(3) - 3.0, 6.0 * u(4) - 3.0] };
            let s = state(6.0 * u(5) - 3.0, 4.0 * u(6) - 2.0, v[0], v[1]);
            let filter = SafetyFilter::new(g, &obs, BoundaryLayer::new(0.003).unwrap(), sweep)
                .unwrap()
                .with_plant(toy_plant(), 1.0)
                .unwrap();
            if !filter.state_is_safe(&s) {
                continue;
            }
            let d = with.step(&*c, None, &s, &task, &mut ControlRng::seed_from_u64(case), &mut *ws).unwrap();
            let Status::Safe(ch) = d.status else { continue };
            // Every plan, m = H included: a tail at m = H (all H states passed, the stop box
            // refused for want of budget, then certified with a fresh one) reports H.
            let m = ch.plan_len as usize;
            cut += (m < h) as usize;
            let j = ch.index as usize;
            let v = filter.check(&s, ws.trajectory(j, m));
            if !v.safe {
                bad.push((max_checks, case, m, v.passed, v.sweep_checks));
            }
        }
    }
    assert!(cut >= 10, "fixture: only {cut} cut plans");
    assert!(
        bad.is_empty(),
        "{cut} cut plans; not certified by check over their prefix (max_checks, case, m, passed, checks): {bad:?}"
    );
}

/// Recursive feasibility under plant = model with the brake tail and small sweep budgets.
#[test]
fn recursive_feasibility_with_the_tail_and_small_sweep_budgets() {
    let g = reacher();
    let mut fails = Vec::new();
    let mut tails = 0;
    let mut runs = 0;
    'outer: for seed in 0u64..3000 {
        let Case { h, max_checks, sweep, c, obs, budget, start } = case(seed);
        let task = Task { goal: [-obs[0].centre()[1], obs[0].centre()[0]], obstacles: &obs };
        let mut sup = Supervisor::<10>::with_geometry(deploy(64, h, 0.003, budget, sweep), g).unwrap();
        let mut ws = boxed::<Rollouts<64, 10>>();
        let mut rng = ControlRng::seed_from_u64(seed);
        let mut s = start;
        let mut certified = false;
        let mut prev = None;
        runs += 1;
        for t in 0..40 {
            let d = sup.step_rng(&*c, &s, &task, &mut rng, &mut *ws).unwrap();
            if let Mode::NewPlan(ch) = d.mode {
                tails += ((ch.plan_len as usize) < h) as usize;
            }
            let ok = matches!(d.mode, Mode::NewPlan(_) | Mode::Backup { certified: true, .. });
            if certified && !ok {
                fails.push((seed, h, max_checks, t, prev, d.mode));
                continue 'outer;
            }
            certified |= ok;
            prev = Some(d.mode);
            s = c.dynamics.predict(&s, &d.action);
            if certified && g.clearance(s.q, &obs) < 0.003 {
                fails.push((seed, h, max_checks, t, prev, Mode::Brake));
                continue 'outer;
            }
        }
    }
    assert!(tails >= 10, "fixture: only {tails} tail plans in {runs} runs");
    assert!(
        fails.is_empty(),
        "{runs} runs, {tails} tail plans; {} failures: {:?}",
        fails.len(),
        &fails[..fails.len().min(12)]
    );
}

/// What a replay of one run of `recursive_feasibility_with_the_tail_and_small_sweep_budgets`
/// saw: how many steps were certified, how many new plans were cut short by the brake tail,
/// at how many steps a held tail plan's remainder was re-checked by hand, and the first
/// violation, if any, with a diagnosis.
struct Replay {
    certified_steps: usize,
    tail_plans: usize,
    tail_rechecks: usize,
    failure: Option<String>,
}

/// Replays one run of `recursive_feasibility_with_the_tail_and_small_sweep_budgets` (with
/// or without the brake tail) and checks at every step: the step returns `Ok` with a finite
/// action inside the actuator range; once a step was certified, every later one is (a new
/// plan or a certified backup) and the arm keeps the layer δ; and the remainder of the plan
/// held from the last new one, re-checked by hand as the supervisor does (from the measured
/// state, with the deployed sweep budget shared by the motions and the stop box, and the
/// re-check's margin), is certified. At the first violation it re-checks the remainder
/// with the deployed budget and with 10 000 checks, for the message.
fn replay(seed: u64, tail: bool) -> Replay {
    use hcmpc_core::supervisor::RECHECK_MARGIN;
    let g = reacher();
    let Case { h, max_checks, sweep, c, obs, budget, start } = case(seed);
    let task = Task { goal: [-obs[0].centre()[1], obs[0].centre()[0]], obstacles: &obs };
    let mut cfg = deploy(64, h, 0.003, budget, sweep);
    cfg.sampler.brake_tail = tail;
    let mut sup = Supervisor::<10>::with_geometry(cfg, g).unwrap();
    let mut ws = boxed::<Rollouts<64, 10>>();
    let mut rng = ControlRng::seed_from_u64(seed);
    let mut s = start;
    let mut certified = false;
    let mut plan: Option<(Vec<[f32; 2]>, usize, usize)> = None; // actions, len, step
    let mut out = Replay { certified_steps: 0, tail_plans: 0, tail_rechecks: 0, failure: None };
    let (low, high) = (c.bounds.low(), c.bounds.high());
    // The remainder of the plan held at step `t`, re-checked from `s` with `mc` checks.
    let recheck = |plan: &(Vec<[f32; 2]>, usize, usize), s: &hcmpc_core::arm::ArmState, t: usize, mc: u32| {
        let (acts, len, t0) = plan;
        let next = t - t0;
        let from = s.wrapped();
        let mut cur = from;
        let mut st = Vec::new();
        for a in acts.iter().skip(next).take(len - next) {
            cur = c.dynamics.predict(&cur, a);
            st.push(cur);
        }
        SafetyFilter::new(
            g,
            &obs,
            BoundaryLayer::new(0.003).unwrap(),
            SweepConfig { tolerance: 1e-3, max_checks: mc, second_order: false },
        )
        .unwrap()
        .with_plant(toy_plant(), 1.0)
        .unwrap()
        .with_margin(RECHECK_MARGIN * (h + 1 - next) as f32)
        .unwrap()
        .check(&from, st.iter())
    };
    for t in 0..40 {
        let d = match sup.step_rng(&*c, &s, &task, &mut rng, &mut *ws) {
            Ok(d) => d,
            Err(e) => {
                out.failure = Some(format!("seed {seed} tail {tail} step {t}: {e:?}"));
                return out;
            }
        };
        let in_range =
            (0..2).all(|i| d.action[i].is_finite() && low[i] <= d.action[i] && d.action[i] <= high[i]);
        let ok = matches!(d.mode, Mode::NewPlan(_) | Mode::Backup { certified: true, .. });
        // The held plan's remainder, where one is left (before a new plan replaces it).
        let held = plan.as_ref().filter(|(_, len, t0)| t - t0 < *len);
        let held_ok = held.is_none_or(|p| recheck(p, &s, t, max_checks).safe);
        if let Some((_, len, _)) = held
            && *len < h
        {
            out.tail_rechecks += 1;
        }
        if !in_range || (certified && !ok) || !held_ok {
            let mut msg = format!(
                "seed {seed} tail {tail} h {h} max_checks {max_checks} step {t}: {:?}, action {:?}, s {s:?}\n",
                d.mode, d.action
            );
            if let Some(p) = held {
                msg += &format!("  plan of {} from step {}, remainder {}\n", p.1, p.2, p.1 - (t - p.2));
                for mc in [max_checks, 10_000] {
                    msg += &format!("  re-check with max_checks {mc}: {:?}\n", recheck(p, &s, t, mc));
                }
            }
            out.failure = Some(msg);
            return out;
        }
        if let Mode::NewPlan(ch) = d.mode {
            let j = ch.index as usize % 32;
            let acts = (0..h).map(|i| ws.actions[i][j]).collect();
            plan = Some((acts, ch.plan_len as usize, t));
            out.tail_plans += ((ch.plan_len as usize) < h) as usize;
        }
        certified |= ok;
        out.certified_steps += ok as usize;
        s = c.dynamics.predict(&s, &d.action);
        if certified && g.clearance(s.q, &obs) < 0.003 {
            out.failure = Some(format!(
                "seed {seed} tail {tail} step {t}: clearance {} inside the layer",
                g.clearance(s.q, &obs)
            ));
            return out;
        }
    }
    out
}

/// The four runs that failed before a cut plan was certified over its prefix (see the module
/// doc), and four that hold the most tail plans today (the sampler has changed since: 1113,
/// 1419 and 1657 no longer cut a plan short), replayed with and without the tail: none
/// violates `replay`'s checks, and together they re-check a held tail plan's remainder with
/// the shared budget (what used to fail) at 10 steps or more.
#[test]
fn replay_failures() {
    let mut rechecks = 0;
    for seed in [425u64, 1113, 1419, 1657, 39, 148, 319, 363] {
        for tail in [true, false] {
            let r = replay(seed, tail);
            assert!(r.failure.is_none(), "{}", r.failure.unwrap());
            assert!(r.certified_steps > 0, "seed {seed} tail {tail}: no certified step");
            if !tail {
                assert_eq!(r.tail_plans, 0, "seed {seed}: a tail plan with the tail off");
            }
            rechecks += r.tail_rechecks;
        }
    }
    assert!(rechecks >= 10, "fixture: a held tail plan re-checked at only {rechecks} steps");
}

/// `replay`'s checks in every one of the 3000 runs of
/// `recursive_feasibility_with_the_tail_and_small_sweep_budgets` (which checks the modes and
/// the clearance only): each held plan's remainder is certified by the hand re-check too.
#[test]
#[ignore = "slow tier: cargo test --release -- --ignored"]
fn replay_checks_hold_in_every_run() {
    let (mut tails, mut rechecks) = (0, 0);
    for seed in 0..3000u64 {
        let r = replay(seed, true);
        assert!(r.failure.is_none(), "{}", r.failure.unwrap());
        tails += r.tail_plans;
        rechecks += r.tail_rechecks;
    }
    assert!(tails >= 100 && rechecks >= 100, "fixture: {tails} tail plans, {rechecks} re-checks of one");
}

/// Recursive feasibility under plant = model in adversarial variants, over every 11th of the
/// 3000 runs (11 is prime to every period the seed is split by, so every variant is drawn):
/// see `adversarial_runs`.
#[test]
fn recursive_feasibility_adversarial() {
    adversarial_runs((0u64..3000).step_by(11), 10);
}

/// `recursive_feasibility_adversarial` over all 3000 runs (`HCMPC_ADVERSARIAL_RUNS=N`: the
/// first N).
#[test]
#[ignore = "slow tier: cargo test --release -- --ignored"]
fn recursive_feasibility_adversarial_all_runs() {
    let n: u64 = std::env::var("HCMPC_ADVERSARIAL_RUNS").ok().and_then(|v| v.parse().ok()).unwrap_or(3000);
    adversarial_runs(0..n, 10);
}

/// Adversarial variants: brake gains at the ends of the certifiable range, angles many turns
/// away, an increasing per-step layer, starts at rest next to the layer and at speed. Once a
/// step is certified every later one is, and the arm keeps 2 mm (the thinnest layer drawn) from
/// the obstacle; at least `min_tails` plans are cut short by the tail.
fn adversarial_runs(seeds: impl Iterator<Item = u64>, min_tails: usize) {
    let g = reacher();
    let plant = toy_plant();
    let gains: Vec<f32> =
        (1..4000).map(|i| i as f32 * 0.005).filter(|k| plant.check_brake(*k).is_ok()).collect();
    let (gmin, gmax) = (gains[0], *gains.last().unwrap());
    let mut fails = Vec::new();
    let (mut tails, mut runs) = (0usize, 0usize);
    'outer: for seed in seeds {
        let mut r = ControlRng::seed_from_u64(seed ^ 0x5eed_0001);
        let mut u = |lo: f32, hi: f32| {
            lo + (hi - lo) * ((hcmpc_core::rng::Rng::next_u32(&mut r) >> 8) as f32 / 16_777_216.0)
        };
        let h = 1 + (seed % 10) as usize;
        let max_checks = [4u32, 8, 16, 32, 256][(seed / 10 % 5) as usize];
        let gain = [gmin, gmax, 1.0, gmin * 1.01, gmax * 0.99][(seed / 50 % 5) as usize];
        let sweep = SweepConfig { tolerance: 1e-3, max_checks, second_order: false };
        let mut c = controller(seed);
        if seed % 3 == 0 {
            c.policy.mean.l3.weight.iter_mut().flatten().for_each(|w| *w *= 30.0);
        }
        let obs = [obstacle(u(-0.2, 0.2), u(-0.2, 0.2), u(0.01, 0.05))];
        let task = Task { goal: [-obs[0].centre()[1], obs[0].centre()[0]], obstacles: &obs };
        let mut cfg = deploy(64, h, 0.003, 32 * (1 + (seed % 3) as u32), sweep);
        cfg.sampler.brake_gain = gain;
        if seed % 4 == 1 {
            let sched: Vec<f32> = (0..h).map(|i| 0.002 + 0.0005 * i as f32).collect();
            cfg.sampler.layer = BoundaryLayer::per_step(&sched).unwrap();
        }
        if seed % 7 == 3 {
            cfg.sampler.std = PolicyStd::new([0.05, 0.05]).unwrap();
        }
        let mut sup = Supervisor::<10>::with_geometry(cfg, g).unwrap();
        let mut ws = boxed::<Rollouts<64, 10>>();
        let mut rng = ControlRng::seed_from_u64(seed);
        let turns = [0.0f32, 1.0, -3.0, 100.0, -600.0][(seed / 250 % 5) as usize];
        let tau = core::f32::consts::TAU;
        let mut s = match seed % 5 {
            // At rest, right outside the layer.
            0 | 1 => {
                let mut q = [0.0f32; 2];
                let mut found = false;
                for _ in 0..2000 {
                    q = [u(-3.1, 3.1), u(-2.5, 2.5)];
                    let cl = g.clearance(q, &obs);
                    if cl > 0.003 + 1e-5 && cl < 0.0035 {
                        found = true;
                        break;
                    }
                }
                if !found {
                    continue 'outer;
                }
                let v = if seed % 5 == 0 { [0.0, 0.0] } else { [u(-2.0, 2.0), u(-2.0, 2.0)] };
                state(q[0] + turns * tau, q[1], v[0], v[1])
            }
            _ => state(u(-3.1, 3.1) + turns * tau, u(-2.5, 2.5), u(-15.0, 15.0), u(-15.0, 15.0)),
        };
        let mut certified = false;
        let mut prev = None;
        runs += 1;
        for t in 0..40 {
            let d = sup.step_rng(&*c, &s, &task, &mut rng, &mut *ws).unwrap();
            if let Mode::NewPlan(ch) = d.mode {
                tails += ((ch.plan_len as usize) < h) as usize;
            }
            let ok = matches!(d.mode, Mode::NewPlan(_) | Mode::Backup { certified: true, .. });
            if certified && !ok {
                fails.push(format!("seed {seed} h {h} mc {max_checks} gain {gain} t {t}: {:?} after {prev:?} degraded {} eq {} eqd {}", d.mode, d.degraded, d.error_q, d.error_qd));
                continue 'outer;
            }
            certified |= ok;
            prev = Some(d.mode);
            // Plant = model at the angles the supervisor plans from (f32 cannot hold a
            // pose hundreds of turns out to better than its ulp, ~2.4e-4 rad at 600 turns).
            s = c.dynamics.predict(&s.wrapped(), &d.action);
            if seed % 2 == 0 {
                s = s.wrapped();
            }
            if certified && g.clearance(s.q, &obs) < 0.002 {
                fails.push(format!(
                    "seed {seed} h {h} mc {max_checks} gain {gain} t {t}: clearance {}",
                    g.clearance(s.q, &obs)
                ));
                continue 'outer;
            }
        }
    }
    eprintln!("gains [{gmin}, {gmax}]; {runs} runs, {tails} tail plans, {} failures", fails.len());
    for f in fails.iter().take(15) {
        eprintln!("  {f}");
    }
    assert!(tails >= min_tails && fails.is_empty(), "{tails} tail plans, {} failures", fails.len());
}

/// Training mode (SafeSampler::step, uniform pick) with the tail, Full and Lazy, resampling
/// rounds, K not a multiple of the chunk: the chosen slot's plan of `plan_len` states passes
/// `check` with an unbounded budget (geometry: sound), its first action is the one applied,
/// the stored stop box is that check's.
#[test]
fn training_mode_tail_plans_are_sound_in_every_evaluation() {
    let g = reacher();
    let h = 10;
    let (mut n_tail, mut n_full, mut n_none) = (0, 0, 0);
    let mut bad = Vec::new();
    for case in 0..1500u64 {
        let lazy = case % 2 == 0;
        let k = [16usize, 40, 64][(case / 2 % 3) as usize];
        let rounds = (case / 6 % 3) as u32;
        let cfg = SafeSamplerConfig {
            plant: Some(toy_plant()),
            brake_gain: 1.0,
            resample_rounds: rounds,
            brake_tail: true,
            sweep: SweepConfig::DEPLOYED,
            std: PolicyStd::new([0.1, 0.1]).unwrap(),
            ..sampler_config(k, h, 0.003, if lazy { Evaluation::Lazy } else { Evaluation::Full })
        };
        let sampler = SafeSampler::new(cfg).unwrap();
        let mut ws = boxed::<Rollouts<64, 10>>();
        let mut c = controller(case);
        c.policy.mean.l3.weight.iter_mut().flatten().for_each(|w| *w *= 30.0);
        let u = |k: u64| ((case.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> (8 * k)) & 0xff) as f32 / 255.0;
        let obs = [obstacle(0.16 * u(0) - 0.08, 0.16 * u(1) - 0.08 + 0.12, 0.02 + 0.02 * u(2))];
        let task = Task { goal: [0.0, -0.15], obstacles: &obs };
        let v = if case % 3 == 0 { [0.0; 2] } else { [8.0 * u(3) - 4.0, 8.0 * u(4) - 4.0] };
        let s = state(6.0 * u(5) - 3.0, 4.0 * u(6) - 2.0, v[0], v[1]);
        let big = SafetyFilter::new(
            g,
            &obs,
            BoundaryLayer::new(0.003).unwrap(),
            SweepConfig { tolerance: 1e-3, max_checks: 1 << 20, second_order: false },
        )
        .unwrap()
        .with_plant(toy_plant(), 1.0)
        .unwrap();
        if !big.state_is_safe(&s) {
            continue;
        }
        // Dirty the workspace with another step first (stale values must not leak).
        let _ = sampler.step(
            &*c,
            None,
            &state(0.5, 0.5, 3.0, -3.0),
            &task,
            &mut ControlRng::seed_from_u64(case + 1),
            &mut *ws,
        );
        let d = sampler.step(&*c, None, &s, &task, &mut ControlRng::seed_from_u64(case), &mut *ws).unwrap();
        let Status::Safe(ch) = d.status else {
            n_none += 1;
            continue;
        };
        let chunk = if lazy { 32.min(k) } else { k };
        let j = ch.index as usize % chunk;
        let m = ch.plan_len as usize;
        if m < h {
            n_tail += 1
        } else {
            n_full += 1
        }
        let vb = big.check(&s, ws.trajectory(j, m));
        if !(m >= 1
            && vb.safe
            && d.action == c.bounds.clip(ws.actions[0][j])
            && ws.len[j] as usize == m
            && ws.accepted[j])
        {
            bad.push((case, lazy, k, rounds, m, vb.safe));
        }
        if vb.safe && vb.stop != ws.stop[j] {
            bad.push((case, lazy, k, rounds, m, false));
        }
    }
    eprintln!("tail {n_tail}, full {n_full}, none {n_none}");
    assert!(n_tail >= 10 && bad.is_empty(), "{n_tail} tail plans: {bad:?}");
}
