//! The named profiles' defaults ("embedded", the default, and "thesis"), and the random
//! scenario's defaults laid over them.

use super::schema::*;

impl Config {
    /// A profile's defaults.
    pub fn profile(p: Profile) -> Self {
        let embedded = Config {
            profile: Profile::Embedded,
            seed: 0,
            threads: 2,
            task: TaskSection { scenario: Scenario::Fixed, episode_len: 50 },
            dynamics: DynamicsSection { hidden: [64, 64], activation: Act::Relu },
            policy: PolicySection {
                hidden: [32, 32],
                activation: Act::Tanh,
                output_activation: Act::Tanh,
                std: [0.2, 0.2],
                deploy_std: [0.2, 0.2],
            },
            stage1: Stage1 {
                rand_rollouts: 200,
                rand_steps: 50,
                val_fraction: 0.1,
                epsilon: 1e-8,
                learning_rate: 1e-3,
                batch_size: 512,
                epochs_initial: 150,
                epochs: 50,
                maxiter: 6,
                episodes_per_iter: 10,
                warm_start: true,
                safe: true,
                mpc: Mpc {
                    candidates: 1000,
                    horizon: 10,
                    control_weight: 0.0,
                    brake_gain: 0.25,
                    cost: MpcCost::Distance,
                },
                eval: ModelEval { horizon: 10, segments: 200 },
            },
            stage2: Stage2 {
                expert_trajectories: 20,
                val_fraction: 0.1,
                epsilon: 1e-8,
                learning_rate: 1e-3,
                batch_size: 256,
                epochs: 100,
                dagger_iterations: 2,
                dagger_episodes: 5,
                dagger_epochs: 40,
                eval_episodes: 10,
                expert: Expert::SafeMpc,
            },
            stage3: Stage3 {
                candidates: 128,
                horizon: 10,
                resample_rounds: 2,
                delta: 0.003,
                rho: 0.0,
                rho_decay: 1.0,
                rho_decrement: 0.0,
                brake_gain: 0.25,
                brake_tail: true,
                evaluation: EvaluationMode::Lazy,
                iterations: 50,
                episodes_per_iter: 10,
                max_kl: 0.01,
                gamma: 0.99,
                gae_lambda: 0.97,
                learn_std: false,
                cg_iterations: 10,
                cg_damping: 1e-3,
                delta_calibration: DeltaCalibration::Off,
                delta_per_step: false,
                ensemble: 1,
                failure_cost_weight: 1.0,
                violation_cost: 20.0,
                on_failure: OnFailure::Physical,
                select: Select::Best,
                select_every: 1,
                select_episodes: 50,
                precision: Precision::F32,
            },
            plant: PlantScale::NOMINAL,
            safety: SafetySection {
                uncertainty: 0.25,
                v_max: 100.0,
                monitor_q: 0.012,
                monitor_qd: 3.0,
                monitor_response: MonitorResponse::KeepBackup,
                monitor_widen: 0.005,
                adapt: None,
                rescue_std: None,
            },
        };
        match p {
            Profile::Embedded => embedded,
            Profile::Thesis => {
                let mut c = embedded;
                c.profile = Profile::Thesis;
                c.dynamics.hidden = [500, 500];
                c.policy.hidden = [64, 64];
                c.stage1.epochs_initial = 60;
                c.stage1.epochs = 20;
                c.stage3.candidates = 1000;
                c.stage3.evaluation = EvaluationMode::Full;
                c
            }
        }
    }

    /// The random scenario's defaults laid over a profile's (under a file's own keys, see
    /// [`parse_for`](Self::parse_for)):
    /// - `stage1.mpc.cost = "cost-to-go"`: with the obstacle drawn on the straight way to the
    ///   goal, the distance cost leaves safe MPC (K = 1000) stalled in front of it in about
    ///   half of the episodes (success 0.41 against 0.98, seed 0, 100 held-out scenarios);
    /// - stage 2 with 200 expert trajectories and 4 DAgger rounds of 50 episodes: a policy
    ///   that generalises over goals and obstacles needs that much of the expert (20 and
    ///   2 × 5: success 0.21 deployed, against 0.99).
    pub fn random_profile(p: Profile) -> Self {
        let mut c = Self::profile(p);
        c.task.scenario = Scenario::Random;
        c.stage1.mpc.cost = MpcCost::CostToGo;
        c.stage2.expert_trajectories = 200;
        c.stage2.dagger_iterations = 4;
        c.stage2.dagger_episodes = 50;
        c
    }
}
