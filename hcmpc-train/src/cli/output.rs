//! Output files appear whole or not at all: everything is written to temporary files in the
//! target directories first and renamed into place only when all of them succeeded.

use anyhow::{Context, bail};
use std::path::{Path, PathBuf};

/// Writes one output to the temporary path it is given.
pub type Writer<'a> = Box<dyn FnOnce(&Path) -> anyhow::Result<()> + 'a>;

/// Temporary sibling of `path`, keeping its extension (plotters picks the format from it).
fn temp_path(path: &Path) -> anyhow::Result<PathBuf> {
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .with_context(|| format!("not a file path: {}", path.display()))?;
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("tmp");
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    if !dir.is_dir() {
        bail!("directory does not exist: {}", dir.display());
    }
    Ok(dir.join(format!(".{name}.{}.tmp.{ext}", std::process::id())))
}

/// Writes every `(path, writer)` via a temporary file and renames them all at the end; on
/// any failure removes the temporaries and leaves the targets untouched.
pub fn write_all(jobs: Vec<(PathBuf, Writer<'_>)>) -> anyhow::Result<()> {
    let mut temps: Vec<(PathBuf, PathBuf)> = Vec::new();
    let cleanup = |temps: &[(PathBuf, PathBuf)]| {
        for (t, _) in temps {
            let _ = std::fs::remove_file(t);
        }
    };
    for (path, write) in jobs {
        let tmp = match temp_path(&path) {
            Ok(t) => t,
            Err(e) => {
                cleanup(&temps);
                return Err(e);
            }
        };
        temps.push((tmp.clone(), path.clone()));
        if let Err(e) = write(&tmp) {
            cleanup(&temps);
            return Err(e.context(format!("writing {}", path.display())));
        }
    }
    for (i, (tmp, path)) in temps.iter().enumerate() {
        if let Err(e) = std::fs::rename(tmp, path) {
            cleanup(&temps[i..]);
            return Err(e).with_context(|| format!("cannot write {}", path.display()));
        }
    }
    Ok(())
}

/// Writes `text` to `path` whole or not at all.
pub fn write_text(path: &Path, text: &str) -> anyhow::Result<()> {
    let text = text.to_owned();
    write_all(vec![(
        path.to_path_buf(),
        Box::new(move |tmp: &Path| {
            std::fs::write(tmp, text).with_context(|| format!("cannot write {}", tmp.display()))
        }),
    )])
}
