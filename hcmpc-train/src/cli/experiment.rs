//! `hcmpc-train experiment NAME` and `hcmpc-train merge NAME`: the thesis' chapter-3
//! experiments over trials (seeds) in parallel ([`hcmpc_train::experiment`]).

use anyhow::bail;
use hcmpc_train::config::{Config, Profile, Scenario};
use hcmpc_train::experiment::{self, Experiment, Lengths};
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// std, boundary-layer, std-vs-delta, failure, step-size, vs-trpo (the thesis' fig. 3.2-3.10),
    /// model-uncertainty (δ, an ensemble, a per-step δ), plant-mismatch (the trained
    /// controllers evaluated on arms ±20 % off) or vs-safe-mpc (HCMPC's final controller
    /// against safe MPC at K = 1000 and at HCMPC's K, fixed and random scenarios; all three
    /// beyond the thesis).
    name: Experiment,
    /// Configuration file (TOML) laid over the profile.
    #[arg(long)]
    config: Option<PathBuf>,
    #[arg(long, value_enum)]
    profile: Option<Profile>,
    /// Base seed: trial i uses seed + i.
    #[arg(long)]
    seed: Option<u64>,
    /// Trials (seeds).
    #[arg(long, default_value_t = 10)]
    trials: usize,
    /// Run only this trial (0-based), e.g. one per machine; then `merge`.
    #[arg(long)]
    trial: Option<usize>,
    /// HCMPC iterations [default: the configuration's stage3.iterations].
    #[arg(long)]
    iterations: Option<usize>,
    /// TRPO-baseline iterations [default: 4 x the HCMPC iterations].
    #[arg(long)]
    trpo_iterations: Option<usize>,
    /// Held-out evaluation episodes per controller and arm (plant-mismatch, default 20) or per
    /// controller and scenario (vs-safe-mpc, default 100).
    #[arg(long)]
    episodes: Option<usize>,
    /// Trials run at once [default: the available cores].
    #[arg(long, short)]
    jobs: Option<usize>,
    /// Where experiments live.
    #[arg(long, default_value = "experiments")]
    out: PathBuf,
    #[arg(long, short)]
    quiet: bool,
}

/// The configuration on `scenario` (`None`: the file's): the random scenario's defaults under
/// the file's keys, as `pipeline --scenario` lays them.
fn config_for(a: &Args, scenario: Option<Scenario>) -> anyhow::Result<Config> {
    let mut cfg = match &a.config {
        Some(p) => Config::load_for(p, a.profile, scenario)?,
        None => Config::parse_for("", a.profile, scenario, "defaults")?,
    };
    if let Some(s) = a.seed {
        cfg.seed = s;
    }
    Ok(cfg)
}

fn resolve(a: &Args) -> anyhow::Result<(Config, Lengths)> {
    let cfg = config_for(a, None)?;
    let hcmpc = a.iterations.unwrap_or(cfg.stage3.iterations);
    if hcmpc == 0 || a.trials == 0 {
        bail!("--iterations and --trials must be >= 1");
    }
    let episodes = a.episodes.unwrap_or(a.name.default_episodes());
    if episodes == 0 {
        bail!("--episodes must be >= 1");
    }
    Ok((cfg, Lengths { hcmpc, trpo: a.trpo_iterations.unwrap_or(4 * hcmpc), episodes }))
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let (cfg, len) = resolve(&a)?;
    // Per scenario (vs-safe-mpc trains on both): the file's keys over each one's defaults.
    let by_scenario = [config_for(&a, Some(Scenario::Fixed))?, config_for(&a, Some(Scenario::Random))?];
    let t0 = std::time::Instant::now();
    let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
    let trials: Vec<usize> = match a.trial {
        Some(i) => vec![i],
        None => (0..a.trials).collect(),
    };
    let jobs = a.jobs.unwrap_or(cores).clamp(1, trials.len());
    // Trials in parallel; the leftover cores go to each trial's episodes.
    let threads = (cores / jobs).max(1);
    if !a.quiet {
        println!(
            "experiment {}: {} trial(s), {jobs} at a time, {} HCMPC / {} TRPO iterations -> {}",
            a.name,
            trials.len(),
            len.hcmpc,
            len.trpo,
            experiment::dir(&a.out, a.name).display()
        );
    }
    let results = hcmpc_train::deploy::episodes::par_map(trials.len(), jobs, |k| {
        let i = trials[k];
        let t = std::time::Instant::now();
        let r = experiment::run_trial(&a.out, a.name, &cfg, &by_scenario, len, i, threads);
        if !a.quiet {
            match &r {
                Ok(()) => println!("trial {i}: done in {:.1} s", t.elapsed().as_secs_f64()),
                Err(e) => println!("trial {i}: failed: {e:#}"),
            }
        }
        r
    });
    for r in results {
        r?;
    }
    let wall = t0.elapsed().as_secs_f64();
    if a.trial.is_none() {
        let p = experiment::merge(&a.out, a.name, &cfg, len, Some(wall))?;
        if !a.quiet {
            println!("done in {wall:.1} s: {}", p.display());
        }
    } else if !a.quiet {
        println!("trial done in {wall:.1} s; aggregate with `hcmpc-train merge {}`", a.name);
    }
    Ok(())
}

/// `merge`: aggregate whatever trials are on disk.
pub fn merge(a: Args) -> anyhow::Result<()> {
    let (cfg, len) = resolve(&a)?;
    let p = experiment::merge(&a.out, a.name, &cfg, len, None)?;
    if !a.quiet {
        println!("{}", p.display());
    }
    Ok(())
}
