//! Trajectories as CSV, the format of `hcmpc-train simulate`:
//! header `t,q1,q2,qd1,qd2,a1,a2`; row k holds the state at `t = k dt` and the action held
//! until row k+1 (the last row's action is 0, as nothing follows it).
//!
//! Action files are either that format (its first row's state is the start, the last row's
//! action is ignored) or plain `a1,a2` rows. Headers are optional; blank lines and lines
//! starting with `#` are skipped. Errors name the 1-based line.

use crate::sim::{Arm, ArmState};
use std::fmt::Write as _;

/// Header of a trajectory CSV.
pub const HEADER: &str = "t,q1,q2,qd1,qd2,a1,a2";
const ACTION_HEADER: &str = "a1,a2";
const TRAJ_COLS: [&str; 7] = ["t", "q1", "q2", "qd1", "qd2", "a1", "a2"];

/// One row: time, state, and the action held from this row to the next.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Row {
    /// Time of the row, s.
    pub t: f64,
    /// The state at `t`.
    pub state: ArmState,
    /// The action held until the next row.
    pub action: [f64; 2],
}

/// A parse error, naming the line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CsvError {
    /// 1-based line of the error.
    pub line: usize,
    /// What is wrong with it.
    pub message: String,
}

impl std::fmt::Display for CsvError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "line {}: {}", self.line, self.message)
    }
}

impl std::error::Error for CsvError {}

/// What an action file held.
#[derive(Clone, Debug, PartialEq)]
pub enum ActionFile {
    /// Plain `a1,a2` rows.
    Actions(Vec<[f64; 2]>),
    /// A trajectory: its first row's state is the start; actions are all rows but the last.
    Trajectory(Vec<Row>),
}

impl ActionFile {
    /// The start state the file implies, if it is a trajectory.
    pub fn start(&self) -> Option<ArmState> {
        match self {
            ActionFile::Actions(_) => None,
            ActionFile::Trajectory(rows) => rows.first().map(|r| r.state),
        }
    }

    /// The actions to apply, in order.
    pub fn actions(&self) -> Vec<[f64; 2]> {
        match self {
            ActionFile::Actions(a) => a.clone(),
            ActionFile::Trajectory(rows) => {
                rows[..rows.len().saturating_sub(1)].iter().map(|r| r.action).collect()
            }
        }
    }
}

/// Parses numeric CSV whose rows must all have `cols.len()` fields (`cols` names them for
/// errors); a first line equal to the header is skipped.
fn parse_table(text: &str, header: &str, cols: &[&str]) -> Result<Vec<Vec<f64>>, CsvError> {
    let mut out = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.trim();
        let n = i + 1;
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        if out.is_empty() && normalise(line) == header {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != cols.len() {
            return Err(CsvError {
                line: n,
                message: format!(
                    "expected {} columns ({}), got {}",
                    cols.len(),
                    cols.join(","),
                    fields.len()
                ),
            });
        }
        let mut row = Vec::with_capacity(cols.len());
        for (f, name) in fields.iter().zip(cols) {
            let v: f64 = f
                .parse()
                .map_err(|_| CsvError { line: n, message: format!("column {name}: not a number: {f:?}") })?;
            if !v.is_finite() {
                return Err(CsvError { line: n, message: format!("column {name}: non-finite number {f:?}") });
            }
            row.push(v);
        }
        out.push(row);
    }
    Ok(out)
}

fn normalise(line: &str) -> String {
    line.split(',').map(str::trim).collect::<Vec<_>>().join(",")
}

/// Number of fields of the first data line (or of the header), to tell the formats apart.
fn first_width(text: &str) -> Option<(usize, usize)> {
    text.lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .find(|(_, l)| !l.is_empty() && !l.starts_with('#'))
        .map(|(n, l)| (n, l.split(',').count()))
}

/// Parses a trajectory in the `t,q1,q2,qd1,qd2,a1,a2` format.
pub fn parse_trajectory(text: &str) -> Result<Vec<Row>, CsvError> {
    let rows = parse_table(text, HEADER, &TRAJ_COLS)?;
    if rows.is_empty() {
        return Err(CsvError { line: text.lines().count().max(1), message: "no rows".into() });
    }
    Ok(rows
        .into_iter()
        .map(|r| Row { t: r[0], state: ArmState::new(r[1], r[2], r[3], r[4]), action: [r[5], r[6]] })
        .collect())
}

/// Parses an action file in either format, told apart by the first line's width.
pub fn parse_actions(text: &str) -> Result<ActionFile, CsvError> {
    match first_width(text) {
        None => Err(CsvError { line: 1, message: "empty file".into() }),
        Some((_, 7)) => parse_trajectory(text).map(ActionFile::Trajectory),
        Some((_, 2)) => Ok(ActionFile::Actions(
            parse_table(text, ACTION_HEADER, &["a1", "a2"])?.into_iter().map(|r| [r[0], r[1]]).collect(),
        )),
        Some((line, w)) => {
            Err(CsvError { line, message: format!("expected 2 columns (a1,a2) or 7 ({HEADER}), got {w}") })
        }
    }
}

/// Simulates from `start` under `actions`: `actions.len() + 1` rows, the last with action 0.
pub fn simulate(arm: &Arm, start: ArmState, actions: &[[f64; 2]]) -> Vec<Row> {
    let dt = arm.params().env_dt();
    let mut s = start;
    let mut rows = Vec::with_capacity(actions.len() + 1);
    for (k, &a) in actions.iter().enumerate() {
        rows.push(Row { t: time(k, dt), state: s, action: a });
        arm.step(&mut s, a);
    }
    rows.push(Row { t: time(actions.len(), dt), state: s, action: [0.0, 0.0] });
    rows
}

/// `k dt` rounded to 1e-12 s so that it prints as 0.06, not 0.06000000000000001.
fn time(k: usize, dt: f64) -> f64 {
    (k as f64 * dt * 1e12).round() / 1e12
}

/// Writes rows as CSV with the header; numbers in shortest round-trip form (exponent
/// notation for the very small and very large).
pub fn to_csv(rows: &[Row]) -> String {
    let mut out = String::with_capacity(64 * (rows.len() + 1));
    out.push_str(HEADER);
    out.push('\n');
    for r in rows {
        let [q1, q2, qd1, qd2] = r.state.to_array();
        for (i, v) in [r.t, q1, q2, qd1, qd2, r.action[0], r.action[1]].into_iter().enumerate() {
            if i > 0 {
                out.push(',');
            }
            let a = v.abs();
            let _ = if a != 0.0 && !(1e-4..1e15).contains(&a) {
                write!(out, "{v:e}")
            } else {
                write!(out, "{v}")
            };
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_replay() {
        let arm = Arm::default();
        let actions = [[1.0, -0.5], [0.25, 0.75], [-1.0, 0.0]];
        let rows = simulate(&arm, ArmState::new(0.1, -0.2, 0.3, 0.0), &actions);
        assert_eq!(rows.len(), 4);
        assert_eq!(rows[3].action, [0.0, 0.0]);
        let text = to_csv(&rows);
        assert!(text.starts_with("t,q1,q2,qd1,qd2,a1,a2\n0,0.1,-0.2,0.3,0,1,-0.5\n0.02,"));
        assert!(text.contains("\n0.06,"));
        let tiny = to_csv(&simulate(&arm, ArmState::default(), &[[0.3, 0.0]]));
        assert!(tiny.contains(",-4.767344740270453e-6,"), "exponent form: {tiny}");
        assert_eq!(parse_trajectory(&tiny).unwrap()[1].state.q[1], -4.767344740270453e-6);
        assert_eq!(parse_trajectory(&text).unwrap(), rows);
        // A trajectory used as an action file reproduces itself.
        let file = parse_actions(&text).unwrap();
        assert_eq!(file.start(), Some(rows[0].state));
        assert_eq!(simulate(&arm, file.start().unwrap(), &file.actions()), rows);
    }

    #[test]
    fn plain_action_files() {
        let f = parse_actions("a1,a2\n0.5,-1\n\n# comment\n1, 0\n").unwrap();
        assert_eq!(f, ActionFile::Actions(vec![[0.5, -1.0], [1.0, 0.0]]));
        assert_eq!(parse_actions("0.5,-1\n").unwrap().actions(), vec![[0.5, -1.0]]);
    }

    #[test]
    fn errors_name_the_line() {
        let e = parse_actions("a1,a2\n0.5,-1\n1,2,3\n").unwrap_err();
        assert_eq!(e.line, 3);
        assert!(e.message.contains("expected 2 columns"), "{e}");
        let e = parse_actions("a1,a2\n0.5,NaN\n").unwrap_err();
        assert_eq!((e.line, e.message.contains("non-finite")), (2, true), "{e}");
        let e = parse_actions("a1,a2\n0.5,inf\n").unwrap_err();
        assert!(e.message.contains("column a2: non-finite"), "{e}");
        let e = parse_actions("a1,a2\n\n0.5,abc\n").unwrap_err();
        assert_eq!(e.to_string(), "line 3: column a2: not a number: \"abc\"");
        let e = parse_actions("1,2,3\n").unwrap_err();
        assert!(e.message.contains("expected 2 columns (a1,a2) or 7"), "{e}");
        let e = parse_trajectory(&format!("{HEADER}\n0,0,0,0,0,0\n")).unwrap_err();
        assert_eq!(e.line, 2);
        assert!(parse_actions("").is_err());
        assert!(parse_trajectory(HEADER).is_err());
    }
}
