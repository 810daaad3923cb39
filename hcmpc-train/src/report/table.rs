//! The CSV tables every run, evaluation and experiment writes and reads back: numbers in
//! shortest round-trip form (so a table read back is the same bits), text key columns first.

/// Reads a CSV that [`csv`]-style writers produce with `keys` text columns first: checks the
/// header against `columns` (`what` names the file kind in errors) and every row's width;
/// returns each row's key fields and its numbers.
pub fn read_keyed(
    p: &std::path::Path,
    columns: &[&str],
    keys: usize,
    what: &str,
) -> anyhow::Result<Vec<(Vec<String>, Vec<f64>)>> {
    use anyhow::{Context, anyhow, bail};
    let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
    let mut lines = text.lines();
    if lines.next() != Some(columns.join(",").as_str()) {
        bail!("{}: not a {what} (header)", p.display());
    }
    lines
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            if f.len() != columns.len() {
                bail!("{}: a row of {} fields", p.display(), f.len());
            }
            let (k, v) = f.split_at(keys.min(f.len()));
            let v = v
                .iter()
                .map(|x| x.parse::<f64>().map_err(|_| anyhow!("{}: bad number {x:?}", p.display())))
                .collect::<anyhow::Result<Vec<f64>>>()?;
            Ok((k.iter().map(|s| s.to_string()).collect(), v))
        })
        .collect()
}

/// A CSV table: header and rows of numbers in shortest round-trip form.
pub fn csv(header: &[&str], rows: impl IntoIterator<Item = Vec<f64>>) -> String {
    let mut s = header.join(",");
    s.push('\n');
    for r in rows {
        let line: Vec<String> = r.iter().map(|v| format!("{v}")).collect();
        s.push_str(&line.join(","));
        s.push('\n');
    }
    s
}
