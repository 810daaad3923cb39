//! The training pipeline on one run directory, its stages in order: stage 1 (the model,
//! model-based RL, Alg. 1: [`stage1`]), stage 2 (imitation, eq. 2.8: [`stage2`]), the export
//! ([`crate::deploy::export::write_run`]), stage 3 (HCMPC with TRPO, Alg. 2: [`stage3`]) and the
//! run's report ([`report`]). The run directory itself is [`crate::run`]'s
//! ([`crate::run::open`], [`crate::run::existing`]). The network sizes are the core's const
//! generics, so the configuration's sizes pick one of the compiled instantiations
//! ([`crate::shapes::DYNAMICS_SHAPES`] x [`crate::shapes::POLICY_SHAPES`],
//! [`crate::shapes::dispatch`]).

pub mod report;
pub mod stage1;
pub mod stage2;
pub mod stage3;

use crate::deploy::export;
use crate::report::accounting::Line;
use crate::run::{Ctx, RunDir, write_atomic};
use crate::shapes::{self, AtShapes};
use anyhow::bail;

/// Which stages a command runs; the others are loaded from the run directory.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stages {
    /// Stage 1, stage 2, export, stage 3, report.
    All,
    /// Stage 1, stage 2, export, report (no stage 3: the experiments run their own).
    Base,
    /// Stage 1 only.
    Model,
    /// Stage 2 only (stage 1 must be complete).
    Imitate,
    /// Export only (stages 1 and 2 must be complete).
    Export,
    /// Stage 3 only (stages 1 and 2 must be complete).
    Hcmpc,
}

/// Runs the stages for the configuration's network sizes.
pub fn run(ctx: &mut Ctx<'_>, which: Stages) -> anyhow::Result<()> {
    struct Job<'a, 'b>(&'a mut Ctx<'b>, Stages);
    impl AtShapes for Job<'_, '_> {
        type Output = ();
        fn at<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
            self,
        ) -> anyhow::Result<()> {
            run_sized::<H1, H2, P1, P2>(self.0, self.1)
        }
    }
    let (d, p) = (ctx.cfg.dynamics.hidden, ctx.cfg.policy.hidden);
    shapes::dispatch(d, p, Job(ctx, which))
}

/// The rows of `metrics/violations.csv` from what the run holds: stage 1, stage 2 and its
/// evaluation, stage 3, and every TRPO baseline of the run (its own rows).
pub fn safety_lines(
    dir: &RunDir,
    s1: Option<&stage1::State>,
    s2: Option<&stage2::State>,
    eval: Option<&stage2::Eval>,
    s3: Option<&stage3::train::State>,
) -> anyhow::Result<Vec<Line>> {
    let mut lines = Vec::new();
    if let Some(s1) = s1 {
        lines.push(Line::new("stage1", "d_rand", s1.d_rand_tally));
        lines.push(Line::new("stage1", "stage1_mpc", s1.mpc_tally));
        lines.push(Line::new("stage1", "stage1_random", s1.random_tally));
    }
    if let Some(s2) = s2 {
        lines.push(Line::new("stage2", "stage2_expert", s2.expert_tally));
        lines.push(Line::new("stage2", "stage2_dagger", s2.dagger_tally));
        lines.push(Line::new("stage2", "stage2_policy", s2.policy_tally));
    }
    if let Some(e) = eval {
        lines.push(Line::new("stage2", "stage2_eval", e.tally));
    }
    if let Some(s3) = s3 {
        lines.push(Line::new("stage3", "stage3", s3.tally));
    }
    for (name, st) in stage3::run::baselines(dir)? {
        lines.push(Line::new(&name, "trpo", st.tally));
    }
    Ok(lines)
}

/// Rewrites `metrics/violations.csv` from the run's checkpoints (after a baseline command).
pub fn write_safety(ctx: &Ctx<'_>) -> anyhow::Result<()> {
    let s1 = stage1::load_latest(ctx)?;
    let (s2, eval) = match &s1 {
        Some(s1) => match stage2::load_latest(ctx)? {
            Some(s) if s.model_id == stage2::model_id(s1) => (Some(s), stage2::load_eval(ctx)?),
            _ => (None, None),
        },
        None => (None, None),
    };
    let s3 = if s2.is_some() { stage3::run::load_latest(ctx.dir)? } else { None };
    let lines = safety_lines(ctx.dir, s1.as_ref(), s2.as_ref(), eval.as_ref(), s3.as_ref())?;
    write_atomic(&ctx.dir.path("metrics/violations.csv"), crate::report::accounting::csv(&lines).as_bytes())
}

/// The TRPO + violation-cost baseline on the run ([`stage3::run::baseline`]).
pub fn baseline(ctx: &mut Ctx<'_>, cost: f64, iterations: usize) -> anyhow::Result<()> {
    struct Job<'a, 'b>(&'a mut Ctx<'b>, f64, usize);
    impl AtShapes for Job<'_, '_> {
        type Output = stage3::train::State;
        fn at<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
            self,
        ) -> anyhow::Result<stage3::train::State> {
            stage3::run::baseline::<P1, P2>(self.0, self.1, self.2)
        }
    }
    let (d, p) = (ctx.cfg.dynamics.hidden, ctx.cfg.policy.hidden);
    let st = shapes::dispatch(d, p, Job(ctx, cost, iterations))?;
    write_safety(ctx)?;
    let name = stage3::run::baseline_name(cost);
    if let Some(r) = st.rows.last() {
        ctx.say(&format!(
            "{name}: final return {:.3} (task {:.3}), {} actual violations over {} samples: {}/metrics/{name}.csv",
            r[3],
            r[4],
            st.violations,
            st.samples,
            ctx.dir.root.display()
        ));
    }
    Ok(())
}

fn run_sized<const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    ctx: &mut Ctx<'_>,
    which: Stages,
) -> anyhow::Result<()> {
    let cfg = ctx.cfg;
    let dir = ctx.dir.root.display().to_string();
    let s1 = if matches!(which, Stages::All | Stages::Base | Stages::Model) {
        stage1::run::<H1, H2>(ctx)?
    } else {
        match stage1::load_latest(ctx)? {
            Some(s) if s.iter == cfg.stage1.maxiter => s,
            Some(s) => bail!(
                "{dir}: stage 1 is incomplete ({} of {} iterations); run `hcmpc-train model --run {dir}` first",
                s.iter,
                cfg.stage1.maxiter
            ),
            None => bail!("{dir}: stage 1 has not run; run `hcmpc-train model --run {dir}` first"),
        }
    };
    let model = s1.model::<H1, H2>()?;
    let id = stage2::model_id(&s1);
    let (s2, eval) = match which {
        Stages::All | Stages::Base | Stages::Imitate => {
            let (s, e) = stage2::run::<H1, H2, P1, P2>(ctx, &model, id)?;
            (Some(s), Some(e))
        }
        Stages::Model => {
            // Stage-2 results of another model are not reported as this one's.
            match stage2::load_latest(ctx)? {
                Some(s) if s.model_id == id => (Some(s), stage2::load_eval(ctx)?),
                _ => (None, None),
            }
        }
        Stages::Export | Stages::Hcmpc => {
            let s = stage2::load_latest(ctx)?;
            if let Some(s) = &s {
                stage2::check_model(ctx, s, id)?;
            }
            let e = stage2::load_eval(ctx)?;
            match (&s, &e) {
                (Some(s), Some(_)) if s.round == cfg.stage2.dagger_iterations => {}
                _ => bail!("{dir}: stage 2 is incomplete; run `hcmpc-train imitate --run {dir}` first"),
            }
            (s, e)
        }
    };
    let complete2 = s2.as_ref().is_some_and(|s| s.round == cfg.stage2.dagger_iterations) && eval.is_some();
    let (info, exported) =
        if complete2 && matches!(which, Stages::All | Stages::Base | Stages::Export | Stages::Hcmpc) {
            let policy = s2.as_ref().expect("complete").policy::<P1, P2>()?;
            let (c, info) = export::write_run(ctx, &model, &policy)?;
            (Some(info), Some(c))
        } else {
            (export::existing_info::<H1, H2, P1, P2>(ctx.dir)?, None)
        };
    let s3 = match (&exported, &s2) {
        (Some(c), Some(s2)) if matches!(which, Stages::All | Stages::Hcmpc) => {
            Some(stage3::run::run::<H1, H2, P1, P2>(ctx, &s1, s2, eval.as_ref(), c)?)
        }
        // Stage-3 results are reported while they belong to this run's stages 1-2.
        _ if complete2 && which != Stages::Model => stage3::run::load_latest(ctx.dir)?,
        _ => None,
    };
    let safety = safety_lines(ctx.dir, Some(&s1), s2.as_ref(), eval.as_ref(), s3.as_ref())?;
    // ε: the final model's one-step error on the transitions it was not fitted to.
    let t0 = std::time::Instant::now();
    let eps = stage1::one_step_error_json(cfg, &*model, &s1, &stage1::d_rand(ctx)?);
    ctx.time("one_step_error", t0.elapsed().as_secs_f64())?;
    report::write(ctx.dir, cfg, &s1, &eps, s2.as_ref(), eval.as_ref(), info.as_ref(), &safety)?;
    if let Some(s3) = &s3 {
        stage3::run::write_outputs(ctx.dir, cfg, s3)?;
        stage3::run::append_report(ctx.dir, cfg, s3)?;
    }
    ctx.say(&format!("report: {dir}/report.md"));
    Ok(())
}
