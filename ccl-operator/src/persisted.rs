//! The operator's state file (`ccl-state.json`): what it is, how it is written so that a
//! crash at any moment leaves either the old or the new state whole, and what happens to
//! one that cannot be read.
//!
//! - Written to `<file>.tmp`, which is synced, then renamed over the file, and the
//!   directory synced: after a kill (or a power cut once the save returned) the file is
//!   one complete state.
//! - Both are the run directory's files ([`fluidswarm_procs::private`]): the temporary
//!   file is created 0600 and `O_EXCL` after a stale one is removed only if it is a
//!   regular file of this user's, so a link planted there is refused (and named), never
//!   written through; the state file is read only if it is a regular file, never
//!   through a link, and a FIFO in its place is refused at once instead of blocking.
//! - A file that does not parse, or holds a set the robots would refuse, is moved aside
//!   to `<file>.corrupt-<unix time>` and the operator starts from the scenario: robots
//!   that run a newer set then make it start a new epoch past theirs
//!   (`ParamState::move_past`), so no version is issued twice.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;
use fluidswarm_procs::private;
use serde::{Deserialize, Serialize};

use crate::rounds::CclState;

/// What is written to the state file: the run and the [`CclState`]'s fields. (Not a
/// `#[serde(flatten)]`: flattening buffers the numbers and then refuses the u32 epoch.)
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Persisted {
    pub run: String,
    pub params: crate::state::ParamState,
    pub deploy: crate::deploy::DeployState,
    /// Index of the next `[[ccl.at]]` change to apply.
    pub timed_next: usize,
}

/// Why a state file could not be taken up.
#[derive(Debug)]
pub enum LoadError {
    /// It could not be read (permissions, I/O): left where it is.
    Io(anyhow::Error),
    /// It was read but is not a state: it may be set aside.
    Corrupt(String),
}

impl Persisted {
    pub fn new(run: &str, state: CclState) -> Persisted {
        Persisted {
            run: run.to_string(),
            params: state.params,
            deploy: state.deploy,
            timed_next: state.timed_next,
        }
    }

    pub fn into_state(self) -> CclState {
        CclState {
            params: self.params,
            deploy: self.deploy,
            timed_next: self.timed_next,
        }
    }

    /// Read a state file; `Ok(None)` when there is none. Anything but a regular file in
    /// its place (a link, a FIFO) is an [`LoadError::Io`] naming it, left where it is.
    pub fn load(path: &Path) -> Result<Option<Persisted>, LoadError> {
        let bytes = match private::read_regular(path, u64::MAX) {
            Ok(bytes) => bytes,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            // The error names the file and what is wrong with it.
            Err(e) => return Err(LoadError::Io(anyhow::Error::new(e))),
        };
        let text =
            String::from_utf8(bytes).map_err(|e| LoadError::Corrupt(format!("not UTF-8: {e}")))?;
        let p: Persisted =
            serde_json::from_str(&text).map_err(|e| LoadError::Corrupt(e.to_string()))?;
        // Rendering the set checks it the way the robots will.
        p.params
            .param_set()
            .map_err(|e| LoadError::Corrupt(format!("it holds an invalid set: {e}")))?;
        Ok(Some(p))
    }

    /// [`Persisted::load`], moving a corrupt file aside (with a warning naming it and
    /// what is wrong) and answering `None` for it, so the operator starts afresh.
    pub fn load_or_set_aside(path: &Path) -> anyhow::Result<Option<Persisted>> {
        match Persisted::load(path) {
            Ok(p) => Ok(p),
            Err(LoadError::Io(e)) => Err(e),
            Err(LoadError::Corrupt(why)) => {
                let aside = set_aside(path)?;
                tracing::warn!(
                    "the state file {} is corrupt ({why}): moved to {}, starting from the scenario",
                    path.display(),
                    aside.display()
                );
                Ok(None)
            }
        }
    }

    /// Write atomically and durably (see the module doc). The error names the file and
    /// the OS error.
    pub fn save(&self, path: &Path) -> anyhow::Result<()> {
        let text = serde_json::to_string_pretty(self).context("serialising the state")?;
        let tmp = path.with_extension("json.tmp");
        // A link (or anything but a stale regular file of ours) there is refused, named.
        let mut f = private::create_fresh(&tmp)?;
        f.write_all(text.as_bytes())
            .and_then(|()| f.sync_all())
            .with_context(|| format!("writing {}", tmp.display()))?;
        drop(f);
        std::fs::rename(&tmp, path)
            .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
        sync_parent(path)
    }
}

/// Sync the directory holding `path`, so a rename into it survives a power cut.
fn sync_parent(path: &Path) -> anyhow::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    File::open(dir)
        .and_then(|d| d.sync_all())
        .with_context(|| format!("syncing the directory {}", dir.display()))
}

/// Rename `path` to `<path>.corrupt-<unix time>` (with a counter should that exist).
fn set_aside(path: &Path) -> anyhow::Result<PathBuf> {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let name = |n: u32| {
        let mut s = path.as_os_str().to_owned();
        s.push(format!(".corrupt-{now}"));
        if n > 0 {
            s.push(format!(".{n}"));
        }
        PathBuf::from(s)
    };
    let aside = (0..)
        .map(name)
        .find(|p| !p.exists())
        .unwrap_or_else(|| name(0));
    std::fs::rename(path, &aside).with_context(|| {
        format!(
            "moving the corrupt state file {} aside to {}",
            path.display(),
            aside.display()
        )
    })?;
    sync_parent(path)?;
    Ok(aside)
}

#[cfg(test)]
mod tests {
    use super::*;
    use fluidswarm_fdl::Guidance;
    use fluidswarm_protocol::ParamStamp;
    use std::os::unix::fs::PermissionsExt;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("ccl-state-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("dir");
        dir
    }

    fn state() -> CclState {
        CclState {
            params: crate::state::ParamState::initial(Default::default(), Guidance::None),
            deploy: Default::default(),
            timed_next: 2,
        }
    }

    #[test]
    fn the_state_file_round_trips_with_epoch_and_injected_nodes() {
        let dir = scratch("round-trip");
        let path = dir.join("ccl-state.json");
        let mut state = state();
        state
            .params
            .move_past(ParamStamp {
                epoch: 3,
                version: 9,
            })
            .expect("epoch 4 follows");
        state.deploy.nodes.insert(
            7,
            crate::deploy::Injected {
                entrance: 0,
                t: 1.5,
                spawn: [0.8, 6.0],
                joined: Some(1.55),
                forced: true,
                given_up: false,
            },
        );
        let p = Persisted::new("run-a", state.clone());
        p.save(&path).expect("save");
        assert!(!path.with_extension("json.tmp").exists(), "renamed away");
        let back = Persisted::load(&path).expect("load").expect("present");
        assert_eq!(back, p);
        assert_eq!(back.into_state(), state);
        assert_eq!(state.params.epoch, 4, "a new epoch past the one seen");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_corrupt_state_file_is_moved_aside_and_none_is_answered() {
        let dir = scratch("corrupt");
        let path = dir.join("ccl-state.json");
        std::fs::write(&path, "{\"run\": \"a\", \"par").expect("write");
        let p = Persisted::load_or_set_aside(&path).expect("set aside");
        assert!(p.is_none());
        assert!(!path.exists(), "moved away");
        let aside: Vec<String> = std::fs::read_dir(&dir)
            .expect("dir")
            .filter_map(|e| e.ok()?.file_name().into_string().ok())
            .collect();
        assert_eq!(aside.len(), 1, "{aside:?}");
        assert!(aside[0].starts_with("ccl-state.json.corrupt-"), "{aside:?}");
        assert_eq!(
            std::fs::read_to_string(dir.join(&aside[0])).expect("kept"),
            "{\"run\": \"a\", \"par",
            "its bytes are kept for a post-mortem"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    fn mode(p: &Path) -> u32 {
        std::fs::symlink_metadata(p)
            .expect("stat")
            .permissions()
            .mode()
            & 0o7777
    }

    /// An operator's file outside the run directory holding `contents`, and a link to it
    /// at `at`.
    fn planted_link(dir: &Path, at: &Path, contents: &str) -> PathBuf {
        let target = dir.join("elsewhere.json");
        std::fs::write(&target, contents).expect("target");
        std::os::unix::fs::symlink(&target, at).expect("symlink");
        target
    }

    #[test]
    fn the_state_file_is_0600_after_a_save() {
        let dir = scratch("mode");
        let path = dir.join("ccl-state.json");
        Persisted::new("run-a", state()).save(&path).expect("save");
        assert_eq!(mode(&path), 0o600);
        // An old state file left 0644 is 0600 once saved again.
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).expect("chmod");
        Persisted::new("run-a", state()).save(&path).expect("save");
        assert_eq!(mode(&path), 0o600);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_link_at_the_temporary_file_is_not_written_through() {
        let dir = scratch("tmp-link");
        let path = dir.join("ccl-state.json");
        let tmp = path.with_extension("json.tmp");
        let target = planted_link(&dir, &tmp, "secret\n");
        let e = Persisted::new("run-a", state())
            .save(&path)
            .expect_err("refused");
        let text = format!("{e:#}");
        assert!(
            text.contains(&tmp.display().to_string()) && text.contains("symbolic link"),
            "{text}"
        );
        assert_eq!(
            std::fs::read_to_string(&target).expect("target"),
            "secret\n"
        );
        assert!(!path.exists(), "no state was saved");
        // Control: without the link the same save is made.
        std::fs::remove_file(&tmp).expect("rm link");
        Persisted::new("run-a", state()).save(&path).expect("save");
        assert!(Persisted::load(&path).expect("load").is_some());
        assert_eq!(
            std::fs::read_to_string(&target).expect("target"),
            "secret\n"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_link_at_the_state_file_is_not_read_through() {
        let dir = scratch("state-link");
        let path = dir.join("ccl-state.json");
        // A whole, valid state elsewhere: taken up through a link it would be resumed.
        let text = serde_json::to_string_pretty(&Persisted::new("run-a", state())).expect("json");
        let target = planted_link(&dir, &path, &text);
        match Persisted::load(&path) {
            Err(LoadError::Io(e)) => {
                let e = format!("{e:#}");
                assert!(
                    e.contains(&path.display().to_string()) && e.contains("symbolic link"),
                    "{e}"
                );
            }
            other => panic!("a link is not read: {other:?}"),
        }
        assert!(
            Persisted::load_or_set_aside(&path).is_err(),
            "nor set aside"
        );
        assert!(std::fs::symlink_metadata(&path)
            .expect("stat")
            .file_type()
            .is_symlink());
        assert_eq!(std::fs::read_to_string(&target).expect("target"), text);
        // Control: the same bytes as the state file itself are resumed.
        std::fs::remove_file(&path).expect("rm link");
        std::fs::write(&path, &text).expect("state");
        assert!(Persisted::load(&path).expect("load").is_some());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_fifo_at_the_state_file_is_refused_at_once() {
        let dir = scratch("fifo");
        let path = dir.join("ccl-state.json");
        let made = std::process::Command::new("mkfifo")
            .arg(&path)
            .status()
            .expect("mkfifo");
        assert!(made.success(), "mkfifo {}", path.display());
        let (tx, rx) = std::sync::mpsc::channel();
        let at = path.clone();
        std::thread::spawn(move || {
            let _ = tx.send(
                Persisted::load(&at)
                    .map(|_| ())
                    .map_err(|e| format!("{e:?}")),
            );
        });
        let e = rx
            .recv_timeout(std::time::Duration::from_secs(5))
            .expect("answered at once, not blocked on the FIFO")
            .expect_err("a FIFO is no state file");
        assert!(e.contains("FIFO"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_failed_save_names_the_file_and_the_os_error() {
        let dir = scratch("fail");
        let path = dir.join("ccl-state.json");
        // A directory where the file should be: the rename over it fails.
        std::fs::create_dir_all(path.join("x")).expect("dir in the way");
        let e = Persisted::new("run-a", state())
            .save(&path)
            .expect_err("fails");
        let text = format!("{e:#}");
        assert!(text.contains("ccl-state.json"), "{text}");
        assert!(text.contains("os error"), "{text}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
