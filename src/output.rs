//! Writing result files without ever leaving a half-written one behind.

use std::io::Write as _;
use std::path::Path;

use anyhow::Context as _;

/// Writes `contents` to `path` atomically (a temporary file in the same directory, then a
/// rename), or to standard output when `path` is `-`. An existing file is replaced only once
/// the new one is complete.
pub fn write_atomic(path: &Path, contents: &[u8]) -> anyhow::Result<()> {
    if path.as_os_str() == "-" {
        let mut out = std::io::stdout().lock();
        out.write_all(contents)
            .context("writing to standard output")?;
        return out.flush().context("writing to standard output");
    }
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .with_context(|| format!("{}: not a file path", path.display()))?;
    let tmp = dir.join(format!(
        ".{}.tmp{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(contents)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.with_context(|| format!("{}: cannot write", path.display()))
}

/// Checks, before any work, that a result file can be written at `path` later: `-`, or a
/// path that is not a directory, in an existing directory where a file can be created (a
/// probe file is created and removed). A long run must not fail at its very end because of a
/// typo in its output path.
pub fn check_output(path: &Path, flag: &str) -> anyhow::Result<()> {
    if path.as_os_str() == "-" {
        return Ok(());
    }
    if path.is_dir() {
        anyhow::bail!("{flag} {}: is a directory, not a file", path.display());
    }
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    check_dir_writable(dir).with_context(|| format!("{flag} {}", path.display()))
}

/// Checks that the output directory `dir` exists or can be created (it is not created) and
/// that files can be written in it.
pub fn check_output_dir(dir: &Path, flag: &str) -> anyhow::Result<()> {
    if dir.exists() && !dir.is_dir() {
        anyhow::bail!("{flag} {}: exists and is not a directory", dir.display());
    }
    let existing = dir
        .ancestors()
        .find(|a| a.as_os_str().is_empty() || a.is_dir());
    let probe_in = match existing {
        Some(a) if !a.as_os_str().is_empty() => a,
        _ => Path::new("."),
    };
    check_dir_writable(probe_in).with_context(|| format!("{flag} {}", dir.display()))
}

fn check_dir_writable(dir: &Path) -> anyhow::Result<()> {
    if !dir.is_dir() {
        anyhow::bail!("its directory {} does not exist", dir.display());
    }
    let probe = dir.join(format!(".radar-write-probe-{}", std::process::id()));
    std::fs::File::create(&probe)
        .with_context(|| format!("cannot create a file in {}", dir.display()))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Writes `value` as pretty-printed JSON to `path` with [`write_atomic`].
pub fn write_json<T: serde::Serialize + ?Sized>(path: &Path, value: &T) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(value)
        .with_context(|| format!("{}: serialising", path.display()))?;
    write_atomic(path, text.as_bytes())
}

/// Reads a whole text file, naming it in the error.
pub fn read_text(path: &Path) -> anyhow::Result<String> {
    std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))
}
