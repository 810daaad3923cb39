//! Alg. 1's hyperparameters per system, in one place (shown in `docs/systems.md`).

/// A system Alg. 1 runs on (`--system`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SystemName {
    /// gymnasium's InvertedPendulum-v5 (the thesis' cart-pole, fig. A.1).
    CartPole,
    /// gymnasium's HalfCheetah-v5 (fig. A.2).
    HalfCheetah,
    /// dm_control's cart-pole swing-up.
    CartPoleSwingup,
    /// The swing-up with the cart kept on a rail of half length
    /// [`SWINGUP_RAIL`](super::spec::SWINGUP_RAIL) by the core's rail shield (`docs/rail.md`).
    CartPoleSwingupRail,
}

impl SystemName {
    /// The name on the command line and in run directories.
    pub fn name(self) -> &'static str {
        match self {
            Self::CartPole => "cart-pole",
            Self::HalfCheetah => "half-cheetah",
            Self::CartPoleSwingup => "cart-pole-swingup",
            Self::CartPoleSwingupRail => "cart-pole-swingup-rail",
        }
    }
}

/// A profile's name (`--profile`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ProfileName {
    /// Two tiny iterations, seconds: the end-to-end check.
    Smoke,
    /// The system's appendix A.2 run.
    Default,
}

impl ProfileName {
    /// The name on the command line and in run directories.
    pub fn name(self) -> &'static str {
        match self {
            Self::Smoke => "smoke",
            Self::Default => "default",
        }
    }
}

/// The hidden sizes a model can have (the core's networks are const-generic).
pub const HIDDEN_MENU: [[usize; 2]; 6] = [[16, 16], [32, 32], [64, 64], [128, 128], [250, 250], [500, 500]];

/// Everything Alg. 1 needs besides the system and the seed.
#[derive(Clone, Debug, PartialEq)]
pub struct Profile {
    /// f_θ's hidden sizes (ReLU), one of [`HIDDEN_MENU`].
    pub hidden: [usize; 2],
    /// D_RAND: rollouts of π_RAND (uniform actions), each until the episode ends or
    /// `rand_steps`.
    pub rand_rollouts: usize,
    /// Longest D_RAND rollout, env steps.
    pub rand_steps: usize,
    /// Share of D_RAND's (and each iteration's MPC) trajectories held out for validation.
    pub val_fraction: f64,
    /// Iterations of fit, MPC episodes, aggregation.
    pub iterations: usize,
    /// Epochs of the first fit.
    pub epochs_initial: usize,
    /// Epochs of every later fit (warm start).
    pub epochs: usize,
    /// Minibatch size.
    pub batch_size: usize,
    /// Adam's step size.
    pub learning_rate: f64,
    /// ε of the normalization (eq. 2.3).
    pub epsilon: f64,
    /// K: candidate sequences per MPC step.
    pub candidates: usize,
    /// H: their length, env steps.
    pub horizon: usize,
    /// Env steps each drawn action of a candidate is held (1: white noise).
    pub hold: usize,
    /// MPC episodes per iteration (aggregated into D_RL).
    pub mpc_episodes: usize,
    /// Longest MPC episode, env steps (at most the system's episode length).
    pub mpc_steps: usize,
    /// π_RAND episodes per iteration, for reference (not aggregated).
    pub random_episodes: usize,
    /// Threads the episodes run on (results do not depend on it).
    pub threads: usize,
    /// Stages 2 and 3 after Alg. 1 (imitation and HCMPC), when the system has them.
    pub hybrid: Option<HybridProfile>,
}

/// Stages 2 (imitation, eq. 2.8, with DAgger) and 3 (Alg. 2: TRPO proposing imagined
/// trajectories through the final f_θ, filtered by the system's constraint), and the held-out
/// evaluation of the three stages' controllers.
#[derive(Clone, Debug, PartialEq)]
pub struct HybridProfile {
    /// Episodes of the stage-1 MPC expert that make D*.
    pub expert_episodes: usize,
    /// DAgger rounds after the first fit: policy episodes, each visited state labelled by
    /// the expert.
    pub dagger_rounds: usize,
    /// Policy episodes per DAgger round.
    pub dagger_episodes: usize,
    /// Epochs of the first fit of μ_φ (later rounds: half, warm).
    pub bc_epochs: usize,
    /// Minibatch of the fits.
    pub bc_batch: usize,
    /// Adam's step size of the fits.
    pub bc_learning_rate: f64,
    /// Alg. 2's iterations (a TRPO update each).
    pub iterations: usize,
    /// N_ep: episodes per iteration.
    pub episodes: usize,
    /// Longest episode, env steps.
    pub steps: usize,
    /// Σ's standard deviation per action (the thesis' hand-set exploration).
    pub std: f64,
    /// K imagined trajectories per set.
    pub candidates: usize,
    /// Their horizon H.
    pub horizon: usize,
    /// N_r: sets drawn again when none was safe.
    pub resample_rounds: usize,
    /// ρ at the first iteration: the share of steps whose trajectories π_primary draws.
    pub rho: f64,
    /// ρ's decrease per iteration (down to 0).
    pub rho_decrement: f64,
    /// Reward added on the step of a failure (Alg. 2, line 19), which ends the episode.
    pub failure_cost: f64,
    /// TRPO's KL bound.
    pub max_kl: f64,
    /// Discount γ.
    pub gamma: f64,
    /// GAE's λ.
    pub lambda: f64,
    /// Held-out episodes each stage's controller is evaluated on.
    pub eval_episodes: usize,
    /// Of them, the first ones the MPC expert is evaluated on (its step costs K × H
    /// predictions, a policy's about H).
    pub eval_mpc_episodes: usize,
}

impl HybridProfile {
    /// The settings as `key = value` lines (the run's `hybrid.toml`).
    pub fn to_toml(&self) -> String {
        format!(
            "expert_episodes = {}\ndagger_rounds = {}\ndagger_episodes = {}\nbc_epochs = {}\nbc_batch = {}\nbc_learning_rate = {:?}\niterations = {}\nepisodes = {}\nsteps = {}\nstd = {:?}\ncandidates = {}\nhorizon = {}\nresample_rounds = {}\nrho = {:?}\nrho_decrement = {:?}\nfailure_cost = {:?}\nmax_kl = {:?}\ngamma = {:?}\nlambda = {:?}\neval_episodes = {}\neval_mpc_episodes = {}\n",
            self.expert_episodes,
            self.dagger_rounds,
            self.dagger_episodes,
            self.bc_epochs,
            self.bc_batch,
            self.bc_learning_rate,
            self.iterations,
            self.episodes,
            self.steps,
            self.std,
            self.candidates,
            self.horizon,
            self.resample_rounds,
            self.rho,
            self.rho_decrement,
            self.failure_cost,
            self.max_kl,
            self.gamma,
            self.lambda,
            self.eval_episodes,
            self.eval_mpc_episodes,
        )
    }
}

impl Profile {
    /// The profile `name` of `system`.
    pub fn of(system: SystemName, name: ProfileName) -> Self {
        let smoke = Self {
            hidden: [16, 16],
            rand_rollouts: 6,
            rand_steps: 30,
            val_fraction: 0.2,
            iterations: 2,
            epochs_initial: 5,
            epochs: 2,
            batch_size: 64,
            learning_rate: 1e-3,
            epsilon: 1e-8,
            candidates: 32,
            horizon: 5,
            hold: 1,
            mpc_episodes: 2,
            mpc_steps: 20,
            random_episodes: 2,
            threads: 2,
            hybrid: None,
        };
        let hybrid_smoke = HybridProfile {
            expert_episodes: 2,
            dagger_rounds: 1,
            dagger_episodes: 1,
            bc_epochs: 4,
            bc_batch: 64,
            bc_learning_rate: 1e-3,
            iterations: 2,
            episodes: 2,
            steps: 20,
            std: 0.3,
            candidates: 8,
            horizon: 5,
            resample_rounds: 1,
            rho: 0.5,
            rho_decrement: 0.25,
            failure_cost: -10.0,
            max_kl: 0.01,
            gamma: 0.99,
            lambda: 0.97,
            eval_episodes: 2,
            eval_mpc_episodes: 2,
        };
        match (system, name) {
            (SystemName::CartPoleSwingupRail, ProfileName::Smoke) => {
                Self { hybrid: Some(hybrid_smoke), ..smoke }
            }
            (_, ProfileName::Smoke) => smoke,
            // π_RAND's episodes end after about 5 steps: many short rollouts. The reward is
            // only "alive", so every candidate that stays up for H steps ties; a long horizon
            // (1.2 s) lets the model see the rail's end coming.
            (SystemName::CartPole, ProfileName::Default) => Self {
                hidden: [64, 64],
                rand_rollouts: 200,
                rand_steps: 1000,
                iterations: 10,
                epochs_initial: 60,
                epochs: 30,
                batch_size: 256,
                candidates: 500,
                horizon: 30,
                mpc_episodes: 4,
                mpc_steps: 1000,
                random_episodes: 10,
                ..smoke
            },
            // 10 ms steps: a 50-step horizon sees 0.5 s. The rail's run sees 0.8 s in 10 held
            // pushes of 80 ms (seed 0: MPC returns of about 700 from the second iteration, where
            // white noise over 0.5 s stayed near 350-400), and goes on through stages 2 and 3:
            // Σ of 0.3 on a [−1, 1] force, a 0.3 s imagined horizon; the MPC expert is evaluated
            // on the first 20 of the 100 held-out episodes (20 ms a step).
            (SystemName::CartPoleSwingup | SystemName::CartPoleSwingupRail, ProfileName::Default) => Self {
                hidden: [64, 64],
                rand_rollouts: 20,
                rand_steps: 1000,
                iterations: 6,
                epochs_initial: 40,
                epochs: 20,
                batch_size: 512,
                candidates: 200,
                horizon: if system == SystemName::CartPoleSwingupRail { 80 } else { 50 },
                hold: if system == SystemName::CartPoleSwingupRail { 8 } else { 1 },
                mpc_episodes: 4,
                mpc_steps: 1000,
                random_episodes: 4,
                hybrid: (system == SystemName::CartPoleSwingupRail).then_some(HybridProfile {
                    expert_episodes: 8,
                    dagger_rounds: 3,
                    dagger_episodes: 4,
                    bc_epochs: 60,
                    bc_batch: 256,
                    steps: 1000,
                    iterations: 10,
                    episodes: 8,
                    candidates: 32,
                    horizon: 30,
                    resample_rounds: 2,
                    rho: 0.5,
                    rho_decrement: 0.05,
                    failure_cost: -100.0,
                    eval_episodes: 100,
                    eval_mpc_episodes: 20,
                    ..hybrid_smoke
                }),
                ..smoke
            },
            // Nagabandi et al. (2017)'s sizes: f_θ 2 × 500, K = 1000, H = 10, full 1000-step
            // MPC episodes; about 0.1-0.15 s per MPC step on one core, 4-5 min per iteration
            // on 2 (docs/systems.md).
            (SystemName::HalfCheetah, ProfileName::Default) => Self {
                hidden: [500, 500],
                rand_rollouts: 10,
                rand_steps: 1000,
                iterations: 4,
                epochs_initial: 60,
                epochs: 30,
                batch_size: 512,
                candidates: 1000,
                horizon: 10,
                mpc_episodes: 2,
                mpc_steps: 1000,
                random_episodes: 2,
                ..smoke
            },
        }
    }

    /// The profile as `key = value` lines (the run's `alg1.toml`, compared on resume).
    pub fn to_toml(&self) -> String {
        format!(
            "hidden = [{}, {}]\nrand_rollouts = {}\nrand_steps = {}\nval_fraction = {:?}\niterations = {}\nepochs_initial = {}\nepochs = {}\nbatch_size = {}\nlearning_rate = {:?}\nepsilon = {:?}\ncandidates = {}\nhorizon = {}\nmpc_episodes = {}\nmpc_steps = {}\nrandom_episodes = {}\n{}",
            self.hidden[0],
            self.hidden[1],
            self.rand_rollouts,
            self.rand_steps,
            self.val_fraction,
            self.iterations,
            self.epochs_initial,
            self.epochs,
            self.batch_size,
            self.learning_rate,
            self.epsilon,
            self.candidates,
            self.horizon,
            self.mpc_episodes,
            self.mpc_steps,
            self.random_episodes,
            // Written only when it is not 1, so that runs from before the hold keep their file.
            if self.hold == 1 { String::new() } else { format!("hold = {}\n", self.hold) },
        )
    }
}
