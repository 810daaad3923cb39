//! `hcmpc-train pipeline | model | imitate | export | hcmpc | baseline`: the training stages,
//! and the TRPO baseline, on a run directory.

use anyhow::bail;
use hcmpc_train::config::{Config, PlantScale, Profile, Scenario};
use hcmpc_train::pipeline::{self, Stages};
use hcmpc_train::run::{Ctx, RunDir, Stopped};
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Configuration file (TOML) laid over the profile; only the keys it changes.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Defaults to start from [default: the file's `profile` key, else embedded]; with
    /// `pipeline --system`: `smoke` or `default` [default: default].
    #[arg(long, value_enum)]
    profile: Option<ProfileArg>,
    /// Run name: the run lives in `<runs-dir>/<name>/` [default: the profile's name, with
    /// `-random` appended on the random scenario].
    #[arg(long)]
    name: Option<String>,
    /// Master seed (overrides the file's `seed`).
    #[arg(long)]
    seed: Option<u64>,
    /// Train on a mismatched arm: factors on Reacher-v5's parameters, e.g.
    /// `mass=1.2,damping=0.8,gear=0.8,armature=1.2,l2=1.05` (per joint `gear1`, `damping2`,
    /// …, link 1 `l1`, the capsules' `radius`; the real obstacle's offset `obstacle_dx`,
    /// `obstacle_dy` in metres) (overrides the file's `[plant]`).
    #[arg(long)]
    plant: Option<String>,
    /// Train on the fixed scenario (fig. 3.1) or on random ones (goal and obstacle drawn per
    /// episode) (overrides the file's `task.scenario`).
    #[arg(long, value_enum)]
    scenario: Option<Scenario>,
    /// Directory that holds the runs.
    #[arg(long, default_value = "runs")]
    runs_dir: PathBuf,
    /// An existing run directory (instead of --name; its config.toml is used).
    #[arg(long, conflicts_with_all = ["config", "profile", "name", "seed", "plant", "scenario", "runs_dir"])]
    run: Option<PathBuf>,
    /// No progress bars or summary lines.
    #[arg(long, short)]
    quiet: bool,
    /// Test hook: stop (as if killed) after this many checkpoints were committed.
    #[arg(long, hide = true)]
    stop_after: Option<usize>,
}

/// `--profile`: the arm's profiles, and those of `pipeline --system` (docs/systems.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ProfileArg {
    /// The arm's embedded profile.
    Embedded,
    /// The arm's thesis profile.
    Thesis,
    /// `--system` only: two tiny iterations, seconds.
    Smoke,
    /// `--system` only: the system's appendix A.2 run.
    Default,
}

impl ProfileArg {
    /// The arm's profile, or why this one is not.
    fn arm(self) -> anyhow::Result<Profile> {
        match self {
            ProfileArg::Embedded => Ok(Profile::Embedded),
            ProfileArg::Thesis => Ok(Profile::Thesis),
            ProfileArg::Smoke | ProfileArg::Default => bail!(
                "--profile {}: a profile of `pipeline --system` (docs/systems.md); the arm's are embedded and thesis",
                if self == ProfileArg::Smoke { "smoke" } else { "default" }
            ),
        }
    }
}

fn resolve(a: &Args) -> anyhow::Result<Config> {
    let profile = a.profile.map(ProfileArg::arm).transpose()?;
    // `--scenario` is applied as the file's `task.scenario` would be: the random scenario's
    // defaults lie under the file's keys.
    let mut cfg = match &a.config {
        Some(p) => Config::load_for(p, profile, a.scenario)?,
        None => Config::parse_for("", profile, a.scenario, "defaults")?,
    };
    if let Some(s) = a.seed {
        cfg.seed = s;
    }
    if let Some(list) = &a.plant {
        cfg.plant = PlantScale::parse(list, "--plant")?;
    }
    Ok(cfg)
}

/// The run name without `--name`: the profile's, `-random` on the random scenario (so a
/// random run does not land on the fixed one's directory).
fn default_name(cfg: &Config) -> String {
    match cfg.task.scenario {
        Scenario::Fixed => cfg.profile.name().to_string(),
        Scenario::Random => format!("{}-random", cfg.profile.name()),
    }
}

#[derive(clap::Args, Debug)]
pub struct BaselineArgs {
    #[command(flatten)]
    run: Args,
    /// Cost per violating step [default: the configuration's `stage3.violation_cost`]; each
    /// cost has its own files (`metrics/baseline_c20.csv`, …) in the run.
    #[arg(long)]
    violation_cost: Option<f64>,
    /// TRPO iterations [default: 4 x stage3.iterations, as the experiments give the baseline:
    /// it starts from scratch]. A larger value continues a finished baseline.
    #[arg(long)]
    iterations: Option<usize>,
}

/// What a command does on its run directory.
#[derive(Clone, Copy, Debug)]
enum Job {
    Stages(Stages),
    Baseline(Option<f64>, Option<usize>),
}

/// `pipeline`: the arm's stages, or Alg. 1 on a MuJoCo system (`--system`).
#[derive(clap::Args, Debug)]
pub struct PipelineArgs {
    #[command(flatten)]
    run: Args,
    /// Alg. 1 (model-based RL with MPC data aggregation) on a MuJoCo system instead of the arm,
    /// into `<runs-dir>/<system>-<profile>-s<seed>/` (or `--name`); needs the `mujoco` feature
    /// (docs/mujoco.md, docs/systems.md).
    #[arg(long, value_enum, conflicts_with_all = ["config", "plant", "scenario", "run"])]
    system: Option<SystemArg>,
}

/// `--system`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SystemArg {
    /// gymnasium's InvertedPendulum-v5 (the thesis' cart-pole, fig. A.1).
    CartPole,
    /// gymnasium's HalfCheetah-v5 (fig. A.2).
    HalfCheetah,
    /// dm_control's cart-pole swing-up.
    CartPoleSwingup,
    /// The swing-up with the cart kept on a 1 m half rail by the rail shield (docs/rail.md).
    CartPoleSwingupRail,
}

/// `pipeline`: every arm stage, or Alg. 1 on `--system`.
pub fn pipeline(a: PipelineArgs) -> anyhow::Result<std::process::ExitCode> {
    match a.system {
        None => run(a.run, Stages::All),
        Some(system) => run_system(a.run, system),
    }
}

#[cfg(not(feature = "mujoco"))]
fn run_system(_: Args, system: SystemArg) -> anyhow::Result<std::process::ExitCode> {
    use clap::ValueEnum;
    let name = system.to_possible_value().map(|v| v.get_name().to_string()).unwrap_or_default();
    bail!(
        "--system {name} steps the system in MuJoCo: build with the `mujoco` feature (`cargo run --release -p hcmpc-train --features mujoco -- pipeline --system {name}`; the library's install: docs/mujoco.md)"
    )
}

#[cfg(feature = "mujoco")]
fn run_system(a: Args, system: SystemArg) -> anyhow::Result<std::process::ExitCode> {
    use hcmpc_train::mbrl::{self, Options, Profile as SystemProfile, ProfileName, SystemName};
    let system = match system {
        SystemArg::CartPole => SystemName::CartPole,
        SystemArg::HalfCheetah => SystemName::HalfCheetah,
        SystemArg::CartPoleSwingup => SystemName::CartPoleSwingup,
        SystemArg::CartPoleSwingupRail => SystemName::CartPoleSwingupRail,
    };
    let profile_name = match a.profile {
        None | Some(ProfileArg::Default) => ProfileName::Default,
        Some(ProfileArg::Smoke) => ProfileName::Smoke,
        Some(p @ (ProfileArg::Embedded | ProfileArg::Thesis)) => {
            bail!("--profile {p:?} is an arm profile; `--system` takes smoke or default (docs/systems.md)")
        }
    };
    let seed = a.seed.unwrap_or(0);
    let dir = match &a.name {
        Some(n) if n.is_empty() || n.contains(['/', '\\']) || n == "." || n == ".." => {
            bail!("--name {n:?}: a run name is one path component")
        }
        Some(n) => a.runs_dir.join(n),
        None => Options::default_dir(&a.runs_dir, system, profile_name, seed),
    };
    let o = Options {
        system,
        profile_name,
        profile: SystemProfile::of(system, profile_name),
        seed,
        dir,
        verbose: !a.quiet,
        stop_after: a.stop_after,
    };
    let t0 = std::time::Instant::now();
    match mbrl::run(&o) {
        Ok(_) => {
            if o.verbose {
                println!("done in {:.1} s: {}", t0.elapsed().as_secs_f64(), o.dir.display());
            }
            Ok(std::process::ExitCode::SUCCESS)
        }
        Err(e) if e.chain().any(|c| c.is::<Stopped>()) => {
            eprintln!("{e:#}");
            Ok(std::process::ExitCode::from(3))
        }
        Err(e) => Err(e),
    }
}

/// Runs `which` stages; returns the process exit code (3 after the stop hook).
pub fn run(a: Args, which: Stages) -> anyhow::Result<std::process::ExitCode> {
    run_job(a, Job::Stages(which))
}

/// Runs the TRPO + violation-cost baseline (no stage 1 or 2 needed).
pub fn baseline(a: BaselineArgs) -> anyhow::Result<std::process::ExitCode> {
    run_job(a.run, Job::Baseline(a.violation_cost, a.iterations))
}

fn run_job(a: Args, job: Job) -> anyhow::Result<std::process::ExitCode> {
    let creates = match job {
        Job::Stages(w) => matches!(w, Stages::All | Stages::Base | Stages::Model),
        Job::Baseline(..) => true,
    };
    let (dir, cfg) = match &a.run {
        Some(d) => {
            let dir = RunDir::new(d);
            let cfg = hcmpc_train::run::existing(&dir)?;
            (dir, cfg)
        }
        None => {
            let cfg = resolve(&a)?;
            let name = a.name.clone().unwrap_or_else(|| default_name(&cfg));
            if name.is_empty() || name.contains(['/', '\\']) || name == "." || name == ".." {
                bail!("--name {name:?}: a run name is one path component");
            }
            let dir = RunDir::new(a.runs_dir.join(&name));
            let exists = dir.config().exists();
            if !exists && !creates {
                bail!(
                    "{}: no such run; create it with `hcmpc-train pipeline` (or `model`)",
                    dir.root.display()
                );
            }
            hcmpc_train::run::open(&dir, &cfg)?;
            (dir, cfg)
        }
    };
    let mut ctx = Ctx::new(&cfg, &dir);
    ctx.verbose = !a.quiet;
    ctx.stop_after = a.stop_after;
    let t0 = std::time::Instant::now();
    let (result, label) = match job {
        Job::Stages(w) => (pipeline::run(&mut ctx, w), format!("{w:?}").to_lowercase()),
        Job::Baseline(c, n) => {
            let cost = c.unwrap_or(cfg.stage3.violation_cost);
            let iterations = n.unwrap_or(4 * cfg.stage3.iterations);
            (
                pipeline::baseline(&mut ctx, cost, iterations),
                hcmpc_train::pipeline::stage3::run::baseline_name(cost),
            )
        }
    };
    match result {
        Ok(()) => {
            let secs = t0.elapsed().as_secs_f64();
            ctx.time(&label, secs)?;
            ctx.say(&format!("done in {secs:.1} s: {}", dir.root.display()));
            Ok(std::process::ExitCode::SUCCESS)
        }
        Err(e) if e.downcast_ref::<Stopped>().is_some() || e.chain().any(|c| c.is::<Stopped>()) => {
            eprintln!("{e:#}");
            Ok(std::process::ExitCode::from(3))
        }
        Err(e) => Err(e),
    }
}
