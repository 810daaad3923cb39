//! A run directory `runs/<name>/` and the rules its files keep:
//!
//! * every file is written whole or not at all (temporary sibling + rename);
//! * progress is committed by checkpoints (`checkpoints/stage1_iter003.ckpt`, …), each
//!   holding the complete state after that iteration, so a killed run resumes from its last
//!   checkpoint and loses at most the iteration it was in;
//! * every random stream derives from (seed, purpose, index) ([`crate::deploy::episodes::derive`]),
//!   never from how far another stream got, so a resumed run equals an uninterrupted one bit
//!   for bit; wall-clock times go to `timing.csv` only, the one file that is not reproducible.
//!
//! | path | what |
//! |---|---|
//! | `config.toml` | the resolved configuration (every key) |
//! | `datasets/d_rand.bin`, `d_rl.bin`, `d_star.bin` | D_RAND, D_RL, D* ([`crate::learn::data`] codec) |
//! | `checkpoints/*.ckpt` | stage state after each iteration / DAgger round / evaluation / stage-3 iteration |
//! | `metrics/*.csv` | per-iteration and per-epoch figures, model error per horizon step, returns, stage 3 (`stage3.csv`) |
//! | `plots/*.png` | losses, open-loop predictions, model error, returns, stage 3 |
//! | `export/controller.blob`, `export/controller.rs` | the core's weight blob and Rust source (π_φ* of stage 2) |
//! | `export/hcmpc.blob`, `export/hcmpc.rs` | the same controller with stage 3's π_TRPO (what the firmware embeds) |
//! | `report.md` | the summary with the plots |
//! | `timing.csv` | wall time of each step (appended) |

use crate::config::{Config, first_difference};
use anyhow::{Context, anyhow, bail};
use std::path::{Path, PathBuf};

/// A run's directory.
#[derive(Clone, Debug)]
pub struct RunDir {
    /// The directory itself (`runs/<name>/`).
    pub root: PathBuf,
}

/// Raised by the `--stop-after` hook: the process stops as a kill would, right after a
/// checkpoint was committed.
#[derive(Debug)]
pub struct Stopped(pub usize);

impl std::fmt::Display for Stopped {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "stopped after {} committed checkpoint(s) (--stop-after)", self.0)
    }
}

impl std::error::Error for Stopped {}

impl RunDir {
    /// Appends `step,value` to `timing.csv` (wall times: the run's only non-reproducible
    /// file), its header first when new.
    pub fn time(&self, step: &str, value: f64) -> anyhow::Result<()> {
        use std::io::Write;
        let p = self.path("timing.csv");
        let new = !p.exists();
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&p)
            .with_context(|| format!("cannot write {}", p.display()))?;
        if new {
            writeln!(f, "step,seconds")?;
        }
        writeln!(f, "{step},{value:.3}")?;
        Ok(())
    }

    /// The run directory at `root` (nothing is created).
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }
    /// A path inside the run directory.
    pub fn path(&self, rel: &str) -> PathBuf {
        self.root.join(rel)
    }
    /// `config.toml`: the resolved configuration.
    pub fn config(&self) -> PathBuf {
        self.path("config.toml")
    }
    /// `checkpoints/<name>.ckpt`.
    pub fn checkpoint(&self, name: &str) -> PathBuf {
        self.path(&format!("checkpoints/{name}.ckpt"))
    }

    /// Creates the directory tree (idempotent) and removes temporaries a killed process
    /// left behind.
    pub fn create(&self) -> anyhow::Result<()> {
        for d in ["", "datasets", "checkpoints", "metrics", "plots", "export"] {
            let p = self.path(d);
            std::fs::create_dir_all(&p).with_context(|| format!("cannot create {}", p.display()))?;
            for e in std::fs::read_dir(&p).with_context(|| format!("cannot list {}", p.display()))?.flatten()
            {
                let name = e.file_name().to_string_lossy().into_owned();
                if name.starts_with('.') && name.contains(".tmp") {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
        Ok(())
    }

    /// Reads a file, naming it in errors.
    pub fn read(&self, path: &Path) -> anyhow::Result<Vec<u8>> {
        std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))
    }

    /// The highest-numbered checkpoint `prefix{NNN}.ckpt`, if any.
    pub fn latest(&self, prefix: &str) -> anyhow::Result<Option<(usize, PathBuf)>> {
        let dir = self.path("checkpoints");
        let mut best: Option<(usize, PathBuf)> = None;
        let rd = match std::fs::read_dir(&dir) {
            Ok(rd) => rd,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(anyhow!("cannot list {}: {e}", dir.display())),
        };
        for e in rd.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let Some(num) = name.strip_prefix(prefix).and_then(|r| r.strip_suffix(".ckpt")) else { continue };
            let Ok(k) = num.parse::<usize>() else { continue };
            if best.as_ref().is_none_or(|(b, _)| k > *b) {
                best = Some((k, e.path()));
            }
        }
        Ok(best)
    }
}

/// Writes `bytes` to `path` via a temporary sibling and a rename: readers see the old file
/// or the new one, never a part.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .with_context(|| format!("not a file path: {}", path.display()))?;
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    if !dir.is_dir() {
        bail!("directory does not exist: {}", dir.display());
    }
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let res = (|| {
        use std::io::Write;
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = res {
        let _ = std::fs::remove_file(&tmp);
        return Err(anyhow!("cannot write {}: {e}", path.display()));
    }
    Ok(())
}

/// State shared by the stages of one invocation.
pub struct Ctx<'a> {
    /// The run's configuration.
    pub cfg: &'a crate::config::Config,
    /// The run's directory.
    pub dir: &'a RunDir,
    /// Stop (as if killed) once this many checkpoints were committed by this process.
    pub stop_after: Option<usize>,
    /// Checkpoints committed by this process.
    pub committed: usize,
    /// Print the per-iteration summary lines.
    pub verbose: bool,
    /// When this invocation started.
    pub started: std::time::Instant,
}

impl<'a> Ctx<'a> {
    /// A context that prints its summary lines and never stops early.
    pub fn new(cfg: &'a crate::config::Config, dir: &'a RunDir) -> Self {
        Self { cfg, dir, stop_after: None, committed: 0, verbose: true, started: std::time::Instant::now() }
    }

    /// Commits a checkpoint, then honours the stop hook.
    pub fn commit(&mut self, name: &str, bytes: &[u8], step: &str, seconds: f64) -> anyhow::Result<()> {
        write_atomic(&self.dir.checkpoint(name), bytes)?;
        self.time(step, seconds)?;
        self.committed += 1;
        if self.stop_after.is_some_and(|n| self.committed >= n) {
            return Err(Stopped(self.committed).into());
        }
        Ok(())
    }

    /// Appends a wall time to `timing.csv` (the run's only non-reproducible file).
    pub fn time(&self, step: &str, seconds: f64) -> anyhow::Result<()> {
        self.dir.time(step, seconds)
    }

    /// Prints a summary line unless quiet.
    pub fn say(&self, line: &str) {
        if self.verbose {
            println!("{line}");
        }
    }

    /// A progress bar on stderr (hidden when stderr is not a terminal or output is quiet).
    pub fn bar(&self, len: usize, what: &str) -> indicatif::ProgressBar {
        let b = if self.verbose {
            indicatif::ProgressBar::new(len as u64)
        } else {
            indicatif::ProgressBar::hidden()
        };
        b.set_style(
            indicatif::ProgressStyle::with_template("{prefix:>12} [{bar:30}] {pos}/{len} {msg} ({elapsed})")
                .expect("valid template")
                .progress_chars("=> "),
        );
        b.set_prefix(what.to_string());
        b
    }
}

/// Opens (creating if needed) the run directory for `cfg`: a new directory gets
/// `config.toml`; an existing one must hold the same configuration.
pub fn open(dir: &RunDir, cfg: &Config) -> anyhow::Result<()> {
    let p = dir.config();
    if p.exists() {
        let stored = Config::load_run(&p)?;
        if let Some(d) = first_difference(&stored, cfg) {
            bail!(
                "{} holds a run with a different configuration (first difference: {d}); choose another --name or remove it",
                dir.root.display()
            );
        }
        dir.create()?;
        return Ok(());
    }
    dir.create()?;
    write_atomic(&p, cfg.to_toml().as_bytes())
}

/// The configuration of an existing run directory.
pub fn existing(dir: &RunDir) -> anyhow::Result<Config> {
    let p = dir.config();
    if !dir.root.is_dir() {
        bail!("{}: no such run directory", dir.root.display());
    }
    if !p.exists() {
        bail!("{}: not a run directory (no config.toml)", dir.root.display());
    }
    let c = Config::load_run(&p)?;
    dir.create()?;
    Ok(c)
}
