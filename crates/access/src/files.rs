//! Files that hold secrets: created owner-only (0600, directories 0700), never widened.

use std::fs::{DirBuilder, OpenOptions};
use std::io::Write;
use std::os::unix::fs::{DirBuilderExt, OpenOptionsExt, PermissionsExt};
use std::path::Path;

use anyhow::{bail, Context};

/// Create `dir` (and its parents) readable by the owner only.
pub fn private_dir(dir: &Path) -> anyhow::Result<()> {
    DirBuilder::new()
        .recursive(true)
        .mode(0o700)
        .create(dir)
        .with_context(|| format!("creating {}", dir.display()))?;
    // An existing directory keeps its mode; make sure it is not open to others.
    let mode = std::fs::metadata(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .permissions()
        .mode();
    if mode & 0o077 != 0 {
        std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700))
            .with_context(|| format!("restricting {} to its owner", dir.display()))?;
    }
    Ok(())
}

/// Write `contents` to a new file `path`, mode 0600. An existing file is an error: a
/// secret is never overwritten in place (a reader could see half of it). Not fsynced:
/// a directory cut short by a crash belongs to a run that never started.
pub fn write_secret(path: &Path, contents: &str) -> anyhow::Result<()> {
    let mut f = OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)
        .with_context(|| format!("creating {}", path.display()))?;
    f.write_all(contents.as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}

/// Refuse a secret file that others can read (as ssh does with its keys).
pub fn check_private(path: &Path) -> anyhow::Result<()> {
    let mode = std::fs::metadata(path)
        .with_context(|| format!("reading {}", path.display()))?
        .permissions()
        .mode();
    if mode & 0o077 != 0 {
        bail!(
            "{} is readable by others (mode {:o}); chmod 600 it",
            path.display(),
            mode & 0o777
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn secrets_are_owner_only_and_never_overwritten() -> anyhow::Result<()> {
        let dir = std::env::temp_dir().join(format!("fluidswarm-files-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        private_dir(&dir.join("a"))?;
        let mode = std::fs::metadata(dir.join("a"))?.permissions().mode();
        assert_eq!(mode & 0o777, 0o700);
        let f = dir.join("a/s.txt");
        write_secret(&f, "x:y\n")?;
        assert_eq!(std::fs::metadata(&f)?.permissions().mode() & 0o777, 0o600);
        check_private(&f)?;
        assert!(write_secret(&f, "z").is_err(), "an existing secret is kept");
        assert_eq!(std::fs::read_to_string(&f)?, "x:y\n");
        std::fs::set_permissions(&f, std::fs::Permissions::from_mode(0o644))?;
        let e = check_private(&f)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("readable by others"), "{e}");
        std::fs::remove_dir_all(&dir)?;
        Ok(())
    }
}
