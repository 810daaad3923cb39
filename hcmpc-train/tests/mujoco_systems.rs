//! The MuJoCo systems (`engine::systems`, feature `mujoco`; docs/systems.md) against their named
//! definitions: InvertedPendulum-v5 and HalfCheetah-v5 against gymnasium 1.4.0's own envs
//! (`tests/data/gym_inverted_pendulum_v5.csv`, `gym_half_cheetah_v5.csv`, written by
//! `scripts/parity/gym_systems.py` with MuJoCo 3.17.0), the swing-up's reward against dm_control
//! 1.0.54's (`tests/data/gym_dm_control_swingup_reward.csv`) and against values derived by hand
//! from its source; the swing-up's pole without a limit and its rail's; every refusal typed.
#![cfg(feature = "mujoco")]

use hcmpc_train::engine::EngineError;
use hcmpc_train::engine::MujocoSim;
use hcmpc_train::engine::systems::{
    Env, Noise, SWINGUP_RAIL_HALF_LENGTH, Sigmoid, SplitMix64, System, SystemError, Tolerance,
    ToleranceError, cartpole_swingup, half_cheetah, inverted_pendulum, swingup_reward,
};
use std::f64::consts::PI;

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/");
/// The script's seed bases and action scale (`SYSTEMS`, `ACTION_SCALE`).
const PENDULUM_SEED: u64 = 0x1E7D_0000;
const CHEETAH_SEED: u64 = 0xC4EE_0000;
const ACTION_SCALE: f64 = 1.2;
const STEPS: usize = 1000;
/// gymnasium's numbers against the project's: the same MuJoCo on the same model gives the
/// same bits; the margin is for another platform's libm.
const TOL: f64 = 1e-9;

/// One reference row: gymnasium's state after `step` env steps of `run`.
struct Row {
    run: u64,
    step: usize,
    /// The torso's x (HalfCheetah-v5 only), then the observation.
    state: Vec<f64>,
    reward: f64,
    terminated: bool,
}

fn read_reference(file: &str, header: &str) -> Vec<Row> {
    let text = std::fs::read_to_string(format!("{DATA}{file}")).expect("reference file");
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(header), "{file}: header");
    lines
        .map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            let n = f.len();
            let num = |s: &str| s.parse::<f64>().unwrap_or_else(|e| panic!("{file}: {s}: {e}"));
            Row {
                run: f[0].parse().expect("run"),
                step: f[1].parse().expect("step"),
                state: f[2..n - 2].iter().map(|s| num(s)).collect(),
                reward: num(f[n - 2]),
                terminated: match f[n - 1] {
                    "0" => false,
                    "1" => true,
                    other => panic!("{file}: terminated {other}"),
                },
            }
        })
        .collect()
}

fn header(n_state: usize, x: bool) -> String {
    let mut h = String::from("run,step");
    if x {
        h.push_str(",x");
    }
    for i in 0..n_state {
        h.push_str(&format!(",obs{i}"));
    }
    h + ",reward,terminated"
}

/// The script's actions of the run with seed `seed`.
fn actions(system: &System, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = SplitMix64::new(seed ^ u64::MAX);
    (0..STEPS)
        .map(|_| {
            (0..system.nu)
                .map(|j| {
                    let hi = ACTION_SCALE * system.action_high[j];
                    rng.uniform(-hi, hi)
                })
                .collect()
        })
        .collect()
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// What the project's env gives for one reference row: (x of the cheetah,) observation.
fn state_of(env_obs: &[f64], qpos: &[f64], with_x: bool) -> Vec<f64> {
    let mut s = if with_x { vec![qpos[0]] } else { vec![] };
    s.extend_from_slice(env_obs);
    s
}

/// Replays every reference run through `Env` (from the seeded reset, until the episode ends)
/// and through the system's definitions on a bare simulation (all 1000 steps, also past a
/// termination, as gymnasium's unwrapped env keeps stepping). Returns (max |Δstate|,
/// max |Δreward|, steps the Env ran, terminations seen).
fn replay(system: System, file: &str, seed_base: u64, with_x: bool) -> (f64, f64, usize, usize) {
    let rows = read_reference(file, &header(system.obs_size, with_x));
    let runs = rows.iter().map(|r| r.run).max().expect("rows") + 1;
    assert_eq!(rows.len() as u64, runs * (STEPS as u64 + 1), "{file}: every step of every run");
    let (mut worst_state, mut worst_reward, mut env_steps, mut terminations) = (0.0f64, 0.0f64, 0, 0);
    let mut env = Env::new(system.clone()).expect("env");
    let model = system.model().expect("model");
    for run in 0..runs {
        let seed = seed_base + run;
        let rows: Vec<&Row> = rows.iter().filter(|r| r.run == run).collect();
        assert!(rows.iter().enumerate().all(|(k, r)| r.step == k));
        let actions = actions(&system, seed);

        // The Env, from its own seeded reset.
        let obs = env.reset(seed).expect("reset");
        let d = max_diff(&state_of(&obs, env.qpos(), with_x), &rows[0].state);
        assert!(d <= 1e-12, "{file} run {run}: the reset draw differs by {d}");
        for (k, a) in actions.iter().enumerate() {
            let row = rows[k + 1];
            let step = env.step(a).unwrap_or_else(|e| panic!("{file} run {run} step {}: {e}", k + 1));
            let ds = max_diff(&state_of(&step.obs, env.qpos(), with_x), &row.state);
            let dr = (step.reward - row.reward).abs();
            worst_state = worst_state.max(ds);
            worst_reward = worst_reward.max(dr);
            assert!(ds <= TOL && dr <= TOL, "{file} run {run} step {}: Δstate {ds}, Δreward {dr}", k + 1);
            assert_eq!(step.terminated, row.terminated, "{file} run {run} step {}", k + 1);
            assert_eq!(step.truncated, k + 1 == system.episode_steps, "{file} run {run} step {}", k + 1);
            env_steps += 1;
            if step.terminated || step.truncated {
                assert_eq!(env.step(a), Err(SystemError::EpisodeOver { steps: k + 1 }));
                break;
            }
        }

        // The definitions on a bare simulation, every step.
        let mut sim = MujocoSim::new(&model).expect("sim");
        let (qpos, qvel) = system.reset.draw(seed);
        sim.reset(&qpos, &qvel).expect("sim reset");
        let dt = model.timestep() * system.frame_skip as f64;
        for (k, a) in actions.iter().enumerate() {
            let row = rows[k + 1];
            let before = sim.qpos().to_vec();
            sim.step(a, system.frame_skip).expect("sim step");
            let obs = system.observation(sim.qpos(), sim.qvel());
            let t = hcmpc_train::engine::systems::Transition {
                qpos_before: &before,
                qpos: sim.qpos(),
                qvel: sim.qvel(),
                action: a,
                obs: &obs,
                dt,
            };
            let reward = (system.reward)(&t);
            let terminated = (system.terminated)(&obs);
            let ds = max_diff(&state_of(&obs, sim.qpos(), with_x), &row.state);
            let dr = (reward - row.reward).abs();
            worst_state = worst_state.max(ds);
            worst_reward = worst_reward.max(dr);
            assert!(
                ds <= TOL && dr <= TOL,
                "{file} run {run} step {} (bare): Δstate {ds}, Δreward {dr}",
                k + 1
            );
            assert_eq!(terminated, row.terminated, "{file} run {run} step {} (bare)", k + 1);
            terminations += usize::from(terminated);
        }
    }
    eprintln!(
        "{file}: max |Δstate| {worst_state:e}, max |Δreward| {worst_reward:e}, {env_steps} Env steps, \
         {terminations} terminal steps"
    );
    (worst_state, worst_reward, env_steps, terminations)
}

#[test]
fn descriptions_fit_their_models() {
    for (system, dt, obs) in
        [(inverted_pendulum(), 0.04, 4), (half_cheetah(), 0.05, 17), (cartpole_swingup(), 0.01, 5)]
    {
        let env = Env::new(system.clone()).unwrap_or_else(|e| panic!("{}: {e}", system.name));
        assert!((env.dt() - dt).abs() < 1e-15, "{}: dt {}", system.name, env.dt());
        assert_eq!(system.obs_size, obs);
        assert_eq!(system.episode_steps, 1000);
        let (qpos, qvel) = system.reset.draw(1);
        assert_eq!(system.observation(&qpos, &qvel).len(), obs, "{}", system.name);
    }
}

#[test]
fn inverted_pendulum_v5_equals_gymnasium() {
    let (_, dr, env_steps, terminations) =
        replay(inverted_pendulum(), "gym_inverted_pendulum_v5.csv", PENDULUM_SEED, false);
    // Every episode ends by termination, and the runs go on past it: the terminal steps are
    // compared too (reward 0 there).
    assert!(env_steps < 2 * STEPS && terminations > STEPS, "{env_steps} {terminations}");
    assert_eq!(dr, 0.0, "the reward is 0 or 1");
}

#[test]
fn half_cheetah_v5_equals_gymnasium() {
    let (_, _, env_steps, terminations) =
        replay(half_cheetah(), "gym_half_cheetah_v5.csv", CHEETAH_SEED, true);
    assert_eq!((env_steps, terminations), (2 * STEPS, 0), "two full episodes, truncated at 1000");
}

/// dm_control's swing-up reward of a state, derived by hand from `cartpole.py` and
/// `rewards.py`: a gaussian tolerance with bounds (0, 0), margin m and 0.1 at the margin is
/// 0.1^((x/m)²); the quadratic one with 0 at the margin 1 is 1 − u² for |u| < 1, else 0.
fn hand_reward(x: f64, theta: f64, theta_dot: f64, u: f64) -> f64 {
    let upright = (theta.cos() + 1.0) / 2.0;
    let centered = (1.0 + 0.1f64.powf((x / 2.0).powi(2))) / 2.0;
    let small_control = (4.0 + if u.abs() < 1.0 { 1.0 - u * u } else { 0.0 }) / 5.0;
    let small_velocity = (1.0 + 0.1f64.powf((theta_dot / 5.0).powi(2))) / 2.0;
    upright * small_control * small_velocity * centered
}

#[test]
fn swingup_reward_equals_dm_control() {
    // By hand: upright at rest 1, hanging 0, on the centring margin (x = 2) 0.55, on the
    // velocity margin (5 rad/s) 0.55, at full force 0.8, their product at all three.
    let exact = [
        ((0.0, 0.0, 0.0, 0.0), 1.0),
        ((0.0, PI, 0.0, 0.0), 0.0),
        ((2.0, 0.0, 0.0, 0.0), 0.55),
        ((-2.0, 0.0, 0.0, 0.0), 0.55),
        ((0.0, 0.0, 5.0, 0.0), 0.55),
        ((0.0, 0.0, 0.0, 1.0), 0.8),
        ((0.0, 0.0, 0.0, -3.0), 0.8),
        ((2.0, 0.0, -5.0, 1.0), 0.55 * 0.55 * 0.8),
        ((0.0, PI / 2.0, 0.0, 0.0), 0.5),
    ];
    for ((x, th, thd, u), r) in exact {
        let got = swingup_reward(x, th.cos(), thd, u);
        assert!((got - r).abs() < 1e-15, "({x}, {th}, {thd}, {u}): {got} vs {r}");
    }
    // dm_control itself (its Balance task on its Physics, the pole's cosine from xmat).
    let text = std::fs::read_to_string(format!("{DATA}gym_dm_control_swingup_reward.csv")).expect("file");
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("x,theta,xdot,thetadot,u,reward"));
    let (mut n, mut worst_dmc, mut worst_hand) = (0, 0.0f64, 0.0f64);
    for line in lines {
        let v: Vec<f64> = line.split(',').map(|s| s.parse().expect("number")).collect();
        let (x, th, thd, u, r) = (v[0], v[1], v[3], v[4], v[5]);
        let got = swingup_reward(x, th.cos(), thd, u);
        worst_dmc = worst_dmc.max((got - r).abs());
        worst_hand = worst_hand.max((hand_reward(x, th, thd, u) - r).abs());
        n += 1;
    }
    eprintln!(
        "swing-up reward: {n} states, max |Δ| vs dm_control {worst_dmc:e}, hand-derived {worst_hand:e}"
    );
    assert!(n >= 40);
    assert!(worst_dmc < 1e-12 && worst_hand < 1e-12, "{worst_dmc} {worst_hand}");
}

#[test]
fn tolerance_is_dm_controls() {
    let g = Tolerance::new(-1.0, 1.0, 2.0, Sigmoid::Gaussian, 0.1).expect("valid");
    assert_eq!(g.eval(0.5), 1.0);
    assert_eq!(g.eval(-1.0), 1.0);
    assert!((g.eval(3.0) - 0.1).abs() < 1e-15, "value_at_margin at one margin out");
    assert!((g.eval(-4.0) - 0.1f64.powf(2.25)).abs() < 1e-15);
    let q = Tolerance::new(0.0, 0.0, 1.0, Sigmoid::Quadratic, 0.0).expect("valid");
    assert!((q.eval(0.5) - 0.75).abs() < 1e-15);
    assert_eq!(q.eval(1.0), 0.0);
    assert_eq!(q.eval(-7.0), 0.0);
    let q = Tolerance::new(0.0, 0.0, 1.0, Sigmoid::Quadratic, 0.36).expect("valid");
    assert!((q.eval(1.0) - 0.36).abs() < 1e-15);
    let hard = Tolerance::new(0.0, 1.0, 0.0, Sigmoid::Gaussian, 0.1).expect("valid");
    assert_eq!((hard.eval(1.0), hard.eval(1.0 + 1e-12)), (1.0, 0.0));
    assert!(g.eval(f64::NAN).is_nan());
    assert_eq!(Tolerance::new(1.0, 0.0, 1.0, Sigmoid::Gaussian, 0.1), Err(ToleranceError::Bounds));
    assert_eq!(Tolerance::new(f64::NAN, 0.0, 1.0, Sigmoid::Gaussian, 0.1), Err(ToleranceError::Bounds));
    assert_eq!(Tolerance::new(0.0, 0.0, -1.0, Sigmoid::Gaussian, 0.1), Err(ToleranceError::Margin));
    assert_eq!(Tolerance::new(0.0, 0.0, 1.0, Sigmoid::Gaussian, 0.0), Err(ToleranceError::ValueAtMargin));
    assert_eq!(Tolerance::new(0.0, 0.0, 1.0, Sigmoid::Quadratic, 1.0), Err(ToleranceError::ValueAtMargin));
}

#[test]
fn swingup_pole_turns_freely_and_the_rail_stops_the_cart() {
    let system = cartpole_swingup();
    assert_eq!(system.rail_half_length, Some(SWINGUP_RAIL_HALF_LENGTH));
    let mut env = Env::new(system).expect("env");
    // The reset hangs the pole down: θ = π + 0.01 N.
    let obs = env.reset(3).expect("reset");
    assert!((env.qpos()[1] - PI).abs() < 0.05 && obs[1] < -0.99, "{obs:?}");
    // The reward is of the state after the step and the action given (unclamped).
    let step = env.step(&[1.5]).expect("step");
    assert_eq!(step.reward, env_reward(&env, 1.5));
    assert_eq!(
        step.obs,
        vec![env.qpos()[0], env.qpos()[1].cos(), env.qpos()[1].sin(), env.qvel()[0], env.qvel()[1]]
    );
    // Released 0.1 rad from upright, the (nearly undamped) pole swings through the bottom and
    // up the other side to about 2π − 0.1: no hinge limit stops it.
    env.reset_to(&[0.0, 0.1], &[0.0, 0.0]).expect("reset");
    let mut max_theta = 0.0f64;
    for _ in 0..400 {
        env.step(&[0.0]).expect("step");
        max_theta = max_theta.max(env.qpos()[1]);
    }
    assert!(max_theta > 2.0 * PI - 0.3, "max θ {max_theta}");
    // Full force to the right for 3 s (free, the cart would be 40 m away): the travel ends at
    // the rail's end, which the soft limit (solreflimit 0.08 s, dm_control's) lets the cart
    // overshoot by less than 0.2 m.
    env.reset_to(&[0.0, PI], &[0.0, 0.0]).expect("reset");
    let mut max_x = 0.0f64;
    for _ in 0..300 {
        env.step(&[1.0]).expect("step");
        max_x = max_x.max(env.qpos()[0]);
    }
    eprintln!("swing-up: max θ {max_theta}, max x under full force {max_x}, at 3 s {}", env.qpos()[0]);
    let rail = SWINGUP_RAIL_HALF_LENGTH;
    assert!(max_x > rail && max_x < rail + 0.2, "max x {max_x}");
    assert!(env.qpos()[0] < rail + 0.2 && env.qvel()[0].abs() < 0.1, "held at the end");
}

/// The reward of the env's current state under action `u`.
fn env_reward(env: &Env, u: f64) -> f64 {
    swingup_reward(env.qpos()[0], env.qpos()[1].cos(), env.qvel()[1], u)
}

#[test]
fn reset_draws_the_described_distribution() {
    let system = half_cheetah();
    assert_eq!(system.reset.qpos_noise, Noise::Uniform { half_width: 0.1 });
    assert_eq!(system.reset.qvel_noise, Noise::Normal { std: 0.1 });
    let (mut n, mut sum, mut sum_sq, mut max_q) = (0.0, 0.0, 0.0, 0.0f64);
    for seed in 0..2000 {
        let (q, v) = system.reset.draw(seed);
        assert_eq!(system.reset.draw(seed), (q.clone(), v.clone()), "a seed is one start");
        max_q = q.iter().fold(max_q, |m, x| m.max(x.abs()));
        for x in v {
            n += 1.0;
            sum += x;
            sum_sq += x * x;
        }
    }
    let (mean, std) = (sum / n, (sum_sq / n - (sum / n).powi(2)).sqrt());
    // 18 000 normal draws: the mean within 4 standard errors, the deviation within 3 %.
    assert!(mean.abs() < 4.0 * 0.1 / n.sqrt() && (std - 0.1).abs() < 0.003, "{mean} {std}");
    assert!(max_q <= 0.1 && max_q > 0.099, "{max_q}");
}

#[test]
fn misuse_and_divergence_are_typed_errors() {
    let mut env = Env::new(half_cheetah()).expect("env");
    let a = [0.0; 6];
    assert_eq!(env.step(&a), Err(SystemError::NotReset));
    env.reset(1).expect("reset");
    let before = (env.qpos().to_vec(), env.qvel().to_vec());
    assert_eq!(env.step(&[0.0; 5]), Err(SystemError::ActionLength { expected: 6, got: 5 }));
    assert_eq!(
        env.step(&[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0]),
        Err(SystemError::ActionNonFinite { index: 2 })
    );
    assert_eq!(
        env.step(&[0.0, 0.0, 0.0, 0.0, 0.0, f64::INFINITY]),
        Err(SystemError::ActionNonFinite { index: 5 })
    );
    assert_eq!((env.qpos().to_vec(), env.qvel().to_vec()), before, "refused steps change nothing");
    assert_eq!(env.steps(), 0);
    assert!(matches!(
        env.reset_to(&[0.0; 8], &[0.0; 9]),
        Err(SystemError::Engine(EngineError::Length { field: "qpos", expected: 9, got: 8 }))
    ));
    // A state far beyond MuJoCo's bound diverges: an error, then a reset is needed.
    env.reset_to(&[0.0; 9], &[1e12; 9]).expect("finite state");
    assert!(matches!(env.step(&a), Err(SystemError::Diverged { step: 1, .. })));
    assert_eq!(env.step(&a), Err(SystemError::NotReset));
    env.reset(2).expect("usable after a reset");
    env.step(&a).expect("step");
    // A description that does not fit its model, and a model that does not compile.
    let mut wrong = inverted_pendulum();
    wrong.nu = 2;
    assert!(matches!(Env::new(wrong), Err(SystemError::Model { what: "nu", expected: 2, got: 1, .. })));
    let mut wrong = inverted_pendulum();
    wrong.reset.qvel_center = vec![0.0];
    assert!(matches!(Env::new(wrong), Err(SystemError::Model { what: "reset.qvel_center", .. })));
    let mut wrong = half_cheetah();
    wrong.obs_size = 18;
    assert!(matches!(
        Env::new(wrong),
        Err(SystemError::Model { what: "obs_size", expected: 17, got: 18, .. })
    ));
    let mut wrong = cartpole_swingup();
    wrong.frame_skip = 0;
    assert!(matches!(Env::new(wrong), Err(SystemError::Model { what: "frame_skip", .. })));
    let mut broken = cartpole_swingup();
    broken.mjcf = "<mujoco><worldbody><body></mujoco>";
    assert!(matches!(Env::new(broken), Err(SystemError::Engine(EngineError::Load { .. }))));
}
