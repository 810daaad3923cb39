//! `hcmpc-train evaluate --run DIR`: closed-loop episodes of a trained run's controllers,
//! no learning ([`hcmpc_train::evaluate`]).

use super::parse;
use hcmpc_core::safety::SweepConfig;
use hcmpc_train::config::{PlantScale, Scenario};
use hcmpc_train::evaluate::{self, Options, Which};
use hcmpc_train::run::RunDir;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The run directory (its config.toml and checkpoints).
    #[arg(long)]
    run: PathBuf,
    /// hcmpc (stage 3's final controller, deployed mode), imitation (stage 2's policy,
    /// unfiltered and filtered), safe-mpc (stage 1's model, safe MPC); repeatable or
    /// comma-separated.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "hcmpc")]
    controller: Vec<Which>,
    /// The evaluation arm: factors on Reacher-v5's parameters, e.g.
    /// `mass=1.2,damping=0.8,gear=0.8,armature=1.2,l2=1.05`, per joint `gear1`, `gear2`,
    /// `damping1`, `damping2`, `armature1`, `armature2`, link 1 `l1`, the capsules' `radius`,
    /// and the real obstacle's offset in metres `obstacle_dx`, `obstacle_dy` (|value| ≤ 0.05)
    /// [default: the arm the run trained on]. The controller keeps its trained model and is
    /// told the nominal arm and the stated obstacle.
    #[arg(long)]
    plant: Option<String>,
    /// Episodes per controller.
    #[arg(long, default_value_t = 100)]
    episodes: usize,
    /// Scenario [default: the run's].
    #[arg(long, value_enum)]
    scenario: Option<Scenario>,
    /// Safe MPC's K, random sequences per step [default: stage1.mpc.candidates].
    #[arg(long)]
    candidates: Option<usize>,
    /// The deployed configuration, a core preset (`hcmpc_core::preset`): reacher-f32 (the
    /// one the firmware ships) or reacher-i16-round (both networks in int16, a whole round of
    /// K per step) [default: the shipped one]. The flags below override its fields.
    #[arg(long)]
    deploy: Option<String>,
    /// Candidates per step at most, a multiple of 32 [default: the preset's; twice that when
    /// `--rescue` adds a rescue, which shares it with the new plan].
    #[arg(long)]
    budget: Option<u32>,
    /// The deployment Σ, `s` or `s1,s2` [default: the preset's].
    #[arg(long)]
    std: Option<String>,
    /// Online gain adaptation, on or off [default: the preset's].
    #[arg(long)]
    adapt: Option<String>,
    /// The plant-set shield (every certified action also admitted for every arm within the
    /// plant bounds), on or off [default: the preset's].
    #[arg(long)]
    shield: Option<String>,
    /// An end-effector measurement (a marker) with this error bound, in metres: every step
    /// the supervisor is given the real fingertip and stops the arm when it is farther
    /// than the bound and the geometry tolerance from where the joint angles put it.
    #[arg(long)]
    marker: Option<f64>,
    /// The rescue's Σ (`s`), or off [default: the preset's].
    #[arg(long)]
    rescue: Option<String>,
    /// The filter's sweep: deployed (first order, 32 checks per candidate), round (with the
    /// bound of second order) or default (256 checks) [default: the preset's].
    #[arg(long)]
    sweep: Option<String>,
    /// Extra filter checks a step's candidates share, or none (each candidate its own only)
    /// [default: the preset's].
    #[arg(long)]
    check_budget: Option<String>,
    /// Draw the first N episodes, and every episode with a violation or a fallback step,
    /// as `evaluation/<label>_epNNN.png`.
    #[arg(long, default_value_t = 0)]
    render: usize,
    /// File stem of the outputs [default: `<controller>_<plant>_<scenario>`].
    #[arg(long)]
    label: Option<String>,
    /// Print the summary as one JSON object per controller (no table).
    #[arg(long)]
    json: bool,
    /// No table.
    #[arg(long, short)]
    quiet: bool,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    // Every argument is checked before the run is opened or anything is written.
    let plant = a.plant.as_deref().map(|l| PlantScale::parse(l, "--plant")).transpose()?;
    let std = match a.std.as_deref() {
        None => None,
        Some(s) if !s.contains(',') => {
            let [v] = parse::numbers::<1>(s, "--std")?;
            Some([v, v])
        }
        Some(s) => Some(parse::numbers::<2>(s, "--std (s1,s2)")?),
    };
    let adapt = match a.adapt.as_deref() {
        None => None,
        Some("on") => Some(true),
        Some("off") => Some(false),
        Some(v) => anyhow::bail!("--adapt {v:?}: expected on or off"),
    };
    let shield = match a.shield.as_deref() {
        None => None,
        Some("on") => Some(true),
        Some("off") => Some(false),
        Some(v) => anyhow::bail!("--shield {v:?}: expected on or off"),
    };
    if let Some(m) = a.marker
        && !(m.is_finite() && (0.0..1.0).contains(&m))
    {
        anyhow::bail!("--marker {m}: expected an error bound in metres, 0 <= m < 1");
    }
    let rescue = match a.rescue.as_deref() {
        None => None,
        Some("off") => Some(None),
        Some(s) => {
            let [v] = parse::numbers::<1>(s, "--rescue")?;
            if !(v.is_finite() && v > 0.0 && v <= 10.0) {
                anyhow::bail!("--rescue {s}: expected a Σ in (0, 10] or off");
            }
            Some(Some([v, v]))
        }
    };
    let sweep = match a.sweep.as_deref() {
        None => None,
        Some("deployed") => Some(SweepConfig::DEPLOYED),
        Some("round") => Some(SweepConfig::ROUND),
        Some("default") => Some(SweepConfig::DEFAULT),
        Some(v) => anyhow::bail!("--sweep {v:?}: expected deployed, round or default"),
    };
    let check_budget = match a.check_budget.as_deref() {
        None => None,
        Some("none") => Some(u32::MAX),
        Some(v) => match v.parse::<u32>() {
            Ok(n) if n < u32::MAX => Some(n),
            _ => anyhow::bail!("--check-budget {v:?}: expected a count of checks or none"),
        },
    };
    if let Some(n) = &a.deploy
        && hcmpc_core::preset::by_name(n).is_none()
    {
        let names: Vec<&str> = hcmpc_core::preset::PRESETS.iter().map(|p| p.name).collect();
        anyhow::bail!("--deploy {n:?}: no such preset (the presets: {})", names.join(", "));
    }
    let dir = RunDir::new(&a.run);
    let cfg = hcmpc_train::run::existing(&dir)?;
    let opts = Options {
        controllers: a.controller,
        plant,
        episodes: a.episodes,
        scenario: a.scenario,
        candidates: a.candidates,
        budget: a.budget,
        std,
        deploy: a.deploy,
        adapt,
        shield,
        marker: a.marker,
        rescue,
        sweep,
        check_budget,
        render: a.render,
        label: a.label,
    };
    let summaries = evaluate::run(&dir, &cfg, &opts)?;
    if a.json {
        for s in &summaries {
            println!("{}", s.json());
        }
    } else if !a.quiet {
        print!("{}", evaluate::table(&summaries));
        for s in &summaries {
            println!("{}: {}/evaluation/{}.csv, .json", s.controller, dir.root.display(), s.label);
        }
    }
    Ok(())
}
