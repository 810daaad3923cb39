use super::*;
use crate::arm::Obstacle;
use crate::mlp::Activation;
use crate::norm::Normalizer;
use crate::policy::ObservationKind;

type Small = Controller<13, 16, 16, 16, 16>;

/// Random tanh nets for both the dynamics (small deltas: a smooth, made-up arm) and the
/// policy, on Reacher's geometry and actuator range.
fn small(seed: u64) -> Small {
    let mut c = Small::ZERO;
    let mut rng = ControlRng::seed_from_u64(seed);
    let mut u = |s: f32| ((rng.next_u32() >> 8) as f32 / 16_777_216.0 * 2.0 - 1.0) * s;
    let d = &mut c.dynamics;
    d.input = Normalizer::new([0.0; 8], [1.0; 8], 1e-8).unwrap();
    d.delta = Normalizer::new([0.0; 4], [0.05, 0.05, 1.0, 1.0], 1e-8).unwrap();
    d.net.hidden = Activation::Tanh;
    d.net.l1.weight.iter_mut().flatten().for_each(|w| *w = u(0.8));
    d.net.l2.weight.iter_mut().flatten().for_each(|w| *w = u(0.8));
    d.net.l3.weight.iter_mut().flatten().for_each(|w| *w = u(0.5));
    let p = &mut c.policy;
    p.obs = ObservationKind::Reacher13;
    p.obs_norm = Normalizer::new([0.0; 13], [1.0; 13], 1e-8).unwrap();
    p.mean.hidden = Activation::Tanh;
    p.mean.output = Activation::Tanh;
    p.mean.l1.weight.iter_mut().flatten().for_each(|w| *w = u(0.8));
    p.mean.l2.weight.iter_mut().flatten().for_each(|w| *w = u(0.8));
    p.mean.l3.weight.iter_mut().flatten().for_each(|w| *w = u(1.5));
    c.check().unwrap();
    c
}

/// K = 64, H = 8, δ 3 mm, the deployed sweep, σ 0.3, no exploration.
fn sampler_64x8(
    resample_rounds: u32,
    evaluation: Evaluation,
    plant: Option<PlantBounds>,
    brake_tail: bool,
) -> SafeSampler {
    SafeSampler::new(SafeSamplerConfig {
        candidates: 64,
        horizon: 8,
        resample_rounds,
        layer: BoundaryLayer::new(0.003).unwrap(),
        sweep: SweepConfig::DEPLOYED,
        std: PolicyStd::new([0.3, 0.3]).unwrap(),
        rho: 0.0,
        brake_gain: 0.25,
        evaluation,
        plant,
        brake_tail,
    })
    .unwrap()
}

/// The deployed mode's mean-alone probe changes what a step costs, never what it decides:
/// over random states, obstacles and policies, with and without it, the same action and
/// status, the same plan in slot 0 when it was chosen, and the RNG left in the same state.
#[test]
fn the_mean_probe_decides_as_the_chunk_does() {
    let sampler = sampler_64x8(1, Evaluation::Lazy, Some(PlantBounds::REACHER), false);
    let none: &[&LearnedDynamics<16, 16>] = &[];
    let mut ws_a = Rollouts::<64, 8>::ZERO;
    let mut ws_b = Rollouts::<64, 8>::ZERO;
    let (mut probed, mut chunked, mut failed, mut bound) = (0, 0, 0, 0);
    for case in 0..400u64 {
        let c = small(case / 20);
        let mut r = ControlRng::seed_from_u64(case);
        let mut u = |lo: f32, hi: f32| lo + (hi - lo) * ((r.next_u32() >> 8) as f32 / 16_777_216.0);
        let obs = [Obstacle::new([u(-0.2, 0.2), u(-0.2, 0.2)], u(0.01, 0.05)).unwrap()];
        let task = Task { goal: [u(-0.2, 0.2), u(-0.2, 0.2)], obstacles: &obs };
        let s = ArmState { q: [u(-3.0, 3.0), u(-2.5, 2.5)], qd: [u(-3.0, 3.0), u(-3.0, 3.0)] };
        let filter = sampler.filter(&c, &task, sampler.config().layer).unwrap();
        let (mut rng_a, mut rng_b) = (ControlRng::seed_from_u64(case), ControlRng::seed_from_u64(case));
        // Every other case with a step check budget that binds (the probe's refusal is not
        // paid for twice, so both runs spend the same).
        let checks = if case % 2 == 0 { u32::MAX } else { 48 };
        let a = sampler.run(
            &c.dynamics,
            &c.policy,
            &c,
            none,
            None,
            &s,
            &task,
            &mut rng_a,
            &mut ws_a,
            &filter,
            &Run { mean_first: true, budget: 64, probe: true, checks },
        );
        let b = sampler.run(
            &c.dynamics,
            &c.policy,
            &c,
            none,
            None,
            &s,
            &task,
            &mut rng_b,
            &mut ws_b,
            &filter,
            &Run { mean_first: true, budget: 64, probe: false, checks },
        );
        assert_eq!(a.0.action.map(f32::to_bits), b.0.action.map(f32::to_bits), "case {case}");
        assert_eq!(a.0.status, b.0.status, "case {case}");
        assert_eq!(a.1, b.1, "case {case}");
        assert_eq!(a.0.telemetry.sweep_checks, b.0.telemetry.sweep_checks, "case {case}");
        assert!(a.0.telemetry.sweep_checks <= checks, "case {case}");
        bound += u32::from(checks < u32::MAX && a.0.telemetry.sweep_checks + 8 > checks);
        assert_eq!(rng_a.next_u64(), rng_b.next_u64(), "case {case}");
        match (a.1, a.0.telemetry.candidates) {
            (Some(j), n) => {
                for t in 0..8 {
                    assert_eq!(ws_a.states[t][j], ws_b.states[t][j], "case {case} step {t}");
                    assert_eq!(ws_a.actions[t][j], ws_b.actions[t][j], "case {case} step {t}");
                }
                assert_eq!(ws_a.stop[j], ws_b.stop[j], "case {case}");
                if n == 1 { probed += 1 } else { chunked += 1 }
            }
            (None, _) => failed += 1,
        }
    }
    // The fixture exercises all three: the mean certified alone, a sample of a chunk, none.
    assert!(
        probed > 40 && chunked > 5 && failed > 20 && bound > 10,
        "probed {probed}, chunked {chunked}, none {failed}, near the check budget {bound}"
    );
}

/// The clearances the rollouts compute from the trig they share are the filter's own, bit
/// for bit, for every state of every candidate; so every verdict from them is the one
/// `SafetyFilter::check` gives (asserted too), in full and lazy rounds alike.
#[test]
fn the_rollouts_clearances_are_the_filters() {
    let mut checked = 0usize;
    for (evaluation, plant) in
        [(Evaluation::Full, Some(PlantBounds::REACHER)), (Evaluation::Lazy, None), (Evaluation::Full, None)]
    {
        let sampler = sampler_64x8(0, evaluation, plant, true);
        let none: &[&LearnedDynamics<16, 16>] = &[];
        let mut ws = Rollouts::<64, 8>::ZERO;
        for case in 0..40u64 {
            let c = small(case / 4);
            let mut r = ControlRng::seed_from_u64(case + 1000);
            let mut u = |lo: f32, hi: f32| lo + (hi - lo) * ((r.next_u32() >> 8) as f32 / 16_777_216.0);
            let obs = [Obstacle::new([u(-0.2, 0.2), u(-0.2, 0.2)], u(0.01, 0.05)).unwrap()];
            let task = Task { goal: [u(-0.2, 0.2), u(-0.2, 0.2)], obstacles: &obs };
            // Large angles too: the trig is of the unreduced angle, as the filter's is.
            let s = ArmState { q: [u(-30.0, 30.0), u(-2.5, 2.5)], qd: [u(-3.0, 3.0), u(-3.0, 3.0)] };
            let filter = sampler.filter(&c, &task, sampler.config().layer).unwrap();
            let mut rng = ControlRng::seed_from_u64(case);
            let run = Run { mean_first: false, budget: u32::MAX, probe: false, checks: u32::MAX };
            let (d, _) = sampler.run(
                &c.dynamics,
                &c.policy,
                &c,
                none,
                None,
                &s,
                &task,
                &mut rng,
                &mut ws,
                &filter,
                &run,
            );
            let n = d.telemetry.candidates.min(64) as usize;
            let n = if evaluation == Evaluation::Lazy { n.min(LAZY_CHUNK) } else { n };
            for j in 0..n {
                for t in 0..8 {
                    let want = filter.clearance(ws.states[t][j].q);
                    assert_eq!(ws.clearance[t][j].to_bits(), want.to_bits(), "case {case} j {j} t {t}");
                    checked += 1;
                }
                assert_eq!(filter.check_scored(&s, ws.scored(j, 8)), filter.check(&s, ws.trajectory(j, 8)));
            }
        }
    }
    assert!(checked > 10_000, "{checked}");
}
