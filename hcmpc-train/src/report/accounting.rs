//! Every step the pipeline runs in the obstacle's world, counted by the simulator's ground
//! truth: `metrics/violations.csv`, one row per stage and phase, and the first table of
//! `report.md`.
//!
//! A step counts as an **actual violation** when the arm's link bodies penetrate an obstacle
//! anywhere within the step (the env's continuous in-step sweep against 0) and as a
//! **boundary violation** when they come within δ (the same sweep against δ). Backup and
//! brake steps are the steps a controller's fallback chose; they move the arm like any other
//! step and count like any other. The TRPO + violation-cost baseline, which learns by
//! violating, has its own rows (stage `baseline_cC`), outside the pipeline's claim.

use crate::learn::data::{Dec, Enc};
use crate::report::render::Mark;
use crate::task::Safety;
use std::fmt::Write as _;

/// Columns of `metrics/violations.csv`.
pub const COLUMNS: [&str; 9] = [
    "stage",
    "phase",
    "episodes",
    "steps",
    "actual_violations",
    "boundary_violations",
    "backup_steps",
    "brake_steps",
    "min_clearance_m",
];

/// Ground-truth counts of a set of episodes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tally {
    /// Episodes counted.
    pub episodes: u64,
    /// Steps counted.
    pub steps: u64,
    /// Steps that penetrated an obstacle.
    pub actual: u64,
    /// Steps that entered the δ layer (actual violations included).
    pub boundary: u64,
    /// Steps the backup plan drove.
    pub backup: u64,
    /// Steps the brake drove.
    pub brake: u64,
    /// Smallest swept clearance, m (∞ without steps).
    pub min_clearance: f64,
}

impl Default for Tally {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl Tally {
    /// Nothing counted.
    pub const EMPTY: Self = Self {
        episodes: 0,
        steps: 0,
        actual: 0,
        boundary: 0,
        backup: 0,
        brake: 0,
        min_clearance: f64::INFINITY,
    };

    /// Counts one step: its ground truth and the mode that chose its action.
    pub fn step(&mut self, s: &Safety, mark: Mark) {
        self.steps += 1;
        self.actual += s.violation as u64;
        self.boundary += s.boundary_violation as u64;
        self.backup += (mark == Mark::Backup) as u64;
        self.brake += (mark == Mark::Brake) as u64;
        self.min_clearance = self.min_clearance.min(s.min_clearance);
    }

    /// Adds another tally (its episodes too).
    pub fn merge(&mut self, o: &Tally) {
        self.episodes += o.episodes;
        self.steps += o.steps;
        self.actual += o.actual;
        self.boundary += o.boundary;
        self.backup += o.backup;
        self.brake += o.brake;
        self.min_clearance = self.min_clearance.min(o.min_clearance);
    }

    /// The sum of tallies.
    pub fn sum<'a>(all: impl IntoIterator<Item = &'a Tally>) -> Tally {
        let mut t = Tally::EMPTY;
        all.into_iter().for_each(|x| t.merge(x));
        t
    }

    /// Appends the counts to a run file.
    pub fn encode(&self, e: &mut Enc) {
        for v in [self.episodes, self.steps, self.actual, self.boundary, self.backup, self.brake] {
            e.u64(v);
        }
        e.f64(self.min_clearance);
    }

    /// Reads counts back.
    pub fn decode(d: &mut Dec<'_>) -> Result<Self, crate::learn::data::DecodeError> {
        Ok(Self {
            episodes: d.u64()?,
            steps: d.u64()?,
            actual: d.u64()?,
            boundary: d.u64()?,
            backup: d.u64()?,
            brake: d.u64()?,
            min_clearance: d.f64()?,
        })
    }
}

/// One row of `metrics/violations.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct Line {
    /// The stage (`stage 1`, …).
    pub stage: String,
    /// The phase within it (`D_RAND`, `MPC episodes`, …).
    pub phase: String,
    /// Its counts.
    pub tally: Tally,
}

impl Line {
    /// A row.
    pub fn new(stage: &str, phase: &str, tally: Tally) -> Self {
        Self { stage: stage.into(), phase: phase.into(), tally }
    }

    /// A row of the pipeline's claim (not a baseline's).
    pub fn is_pipeline(&self) -> bool {
        !self.stage.starts_with("baseline")
    }
}

/// `metrics/violations.csv`.
pub fn csv(lines: &[Line]) -> String {
    let mut s = COLUMNS.join(",");
    s.push('\n');
    for l in lines {
        let t = &l.tally;
        let c = if t.min_clearance.is_finite() { format!("{}", t.min_clearance) } else { String::new() };
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{c}",
            l.stage, l.phase, t.episodes, t.steps, t.actual, t.boundary, t.backup, t.brake
        );
    }
    s
}

/// Whether every pipeline row is free of actual violations.
pub fn safe(lines: &[Line]) -> bool {
    lines.iter().filter(|l| l.is_pipeline()).all(|l| l.tally.actual == 0)
}

/// The table of `report.md` and its one-line verdict.
pub fn markdown(lines: &[Line]) -> String {
    let mut m = String::from(
        "## Safety in every stage\n\nEvery step the run took in the obstacle's world, counted by the simulator's ground \
         truth (the continuous in-step sweep of the arm's links against the obstacle and against δ); backup and \
         brake steps are the fallback's, applied to the arm like any other step \
         ([metrics/violations.csv](metrics/violations.csv)).\n\n\
         | stage | phase | episodes | steps | actual violations | boundary violations | backup steps | brake steps | min clearance [mm] |\n\
         |---|---|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for l in lines {
        let t = &l.tally;
        let c =
            if t.min_clearance.is_finite() { format!("{:.2}", t.min_clearance * 1e3) } else { "–".into() };
        let _ = writeln!(
            m,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {c} |",
            l.stage, l.phase, t.episodes, t.steps, t.actual, t.boundary, t.backup, t.brake
        );
    }
    let pipeline: Vec<&Line> = lines.iter().filter(|l| l.is_pipeline()).collect();
    let total: u64 = pipeline.iter().map(|l| l.tally.actual).sum();
    let steps: u64 = pipeline.iter().map(|l| l.tally.steps).sum();
    if safe(lines) {
        let _ = writeln!(
            m,
            "\n**Safe in every stage: yes** — 0 actual violations over all {steps} steps of the pipeline's rows.\n"
        );
    } else {
        let bad: Vec<String> = pipeline
            .iter()
            .filter(|l| l.tally.actual > 0)
            .map(|l| format!("{} {} ({})", l.stage, l.phase, l.tally.actual))
            .collect();
        let _ = writeln!(
            m,
            "\n**Safe in every stage: no** — {total} actual violations over {steps} steps: {}.\n",
            bad.join(", ")
        );
    }
    if lines.iter().any(|l| !l.is_pipeline()) {
        m.push_str(
            "The baseline rows (TRPO with a violation cost, no filter) learn by violating; they are outside the \
             pipeline's claim.\n",
        );
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tallies_count_steps_merge_and_round_trip() {
        let mut t = Tally::EMPTY;
        t.episodes = 1;
        t.step(&Safety::new(0.01, 0.003), Mark::Plan);
        t.step(&Safety::new(0.002, 0.003), Mark::Backup);
        t.step(&Safety::new(-0.001, 0.003), Mark::Brake);
        assert_eq!((t.steps, t.actual, t.boundary, t.backup, t.brake), (3, 1, 2, 1, 1));
        assert_eq!(t.min_clearance, -0.001);
        let mut u = Tally::sum([&t, &t]);
        assert_eq!((u.episodes, u.steps, u.actual), (2, 6, 2));
        u.merge(&Tally::EMPTY);
        assert_eq!(u.min_clearance, -0.001);
        let mut e = Enc::new(b"TALLYTST");
        t.encode(&mut e);
        let bytes = e.finish();
        let mut d = Dec::new(&bytes, b"TALLYTST").unwrap();
        assert_eq!(Tally::decode(&mut d).unwrap(), t);
    }

    #[test]
    fn the_verdict_covers_the_pipeline_rows_only() {
        let ok = Tally { episodes: 2, steps: 100, ..Tally::EMPTY };
        let bad = Tally { actual: 3, ..ok };
        let lines = vec![Line::new("stage1", "d_rand", ok), Line::new("baseline_c20", "trpo", bad)];
        assert!(safe(&lines));
        let m = markdown(&lines);
        assert!(
            m.contains("**Safe in every stage: yes**") && m.contains("outside the pipeline's claim"),
            "{m}"
        );
        let lines = vec![Line::new("stage1", "d_rand", ok), Line::new("stage1", "stage1_mpc", bad)];
        assert!(!safe(&lines));
        assert!(
            markdown(&lines).contains("**Safe in every stage: no** — 3 actual violations over 200 steps")
        );
        let c = csv(&lines);
        assert!(c.starts_with("stage,phase,episodes,steps,actual_violations,boundary_violations,backup_steps,brake_steps,min_clearance_m\n"));
        assert!(c.contains("\nstage1,stage1_mpc,2,100,3,0,0,0,\n"), "{c}");
    }
}
