//! A run directory's files: its user's alone, never opened through a link.
//!
//! A run directory holds the run's credentials (`access/`), its state and its
//! recordings, and the processes of the run trust what they read back from it. So:
//!
//! - [`dir`] creates a directory 0700, or takes up an existing one only if it is a real
//!   directory (not a link), owned by this user, closed to group and others, and in a
//!   parent that nobody else can swap it out of (not writable by others, or sticky).
//!   Anything else is refused with the path and what is wrong: someone else could plant
//!   or rename files in it.
//! - Every file is opened with `O_NOFOLLOW` (a link in its place is refused, never
//!   written through) and `O_NONBLOCK` (a FIFO in its place cannot hang the open), then
//!   checked with `fstat` to be a regular file; a file that is written must be this
//!   user's, is created 0600 and narrowed to 0600 if it was wider. Truncating comes
//!   after the checks, so a refused file is left as it was.
//! - [`replace`] writes a file whole through `<name>.part`, created `O_EXCL`, and renames
//!   it over the old one (which replaces a link there instead of following it). A stale
//!   `.part` is removed only if it is a regular file of this user's.
//! - [`read_regular`] reads a file only if it is a regular file, never through a link,
//!   without blocking on a FIFO: for an async loop that watches a file another process
//!   writes.
//!
//! Only the last component of a path is opened without following links: the directories
//! above it are the run directory's, which [`dir`] checked.

use std::ffi::OsString;
use std::fs::{DirBuilder, File, Metadata, OpenOptions};
use std::io::{self, Read, Write};
use std::os::fd::AsRawFd;
use std::os::unix::fs::{DirBuilderExt, MetadataExt, OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};

/// Mode of every file written into a run directory.
pub const FILE_MODE: u32 = 0o600;
/// Mode of every directory of a run directory.
pub const DIR_MODE: u32 = 0o700;

/// The user this process acts as (whose files it creates).
pub fn euid() -> u32 {
    // SAFETY: geteuid has no side effects and cannot fail.
    unsafe { libc::geteuid() }
}

fn refused(path: &Path, why: impl std::fmt::Display) -> io::Error {
    io::Error::new(
        io::ErrorKind::PermissionDenied,
        format!("refusing {}: {why}", path.display()),
    )
}

/// `e` from `doing` `path`, said in the terms of this module.
fn failed(path: &Path, doing: &str, e: io::Error) -> io::Error {
    let why = match e.raw_os_error() {
        Some(libc::ELOOP) => "it is a symbolic link, which is not followed".to_string(),
        Some(libc::ENXIO) => "it is a FIFO or a socket, not a regular file".to_string(),
        _ => e.to_string(),
    };
    io::Error::new(e.kind(), format!("{doing} {}: {why}", path.display()))
}

fn kind(meta: &Metadata) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    let t = meta.file_type();
    if t.is_symlink() {
        "a symbolic link"
    } else if t.is_dir() {
        "a directory"
    } else if t.is_fifo() {
        "a FIFO"
    } else if t.is_socket() {
        "a socket"
    } else if t.is_char_device() || t.is_block_device() {
        "a device"
    } else {
        "not a regular file"
    }
}

/// Create the directory `path` (its parents as the umask makes them) with mode 0700, or
/// take up an existing one if [`check_dir`] finds it private.
pub fn dir(path: &Path) -> io::Result<()> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| failed(parent, "creating", e))?;
    }
    match DirBuilder::new().mode(DIR_MODE).create(path) {
        Ok(()) => {}
        Err(e) if e.kind() == io::ErrorKind::AlreadyExists => {}
        Err(e) => return Err(failed(path, "creating", e)),
    }
    check_dir(path)
}

/// An existing directory that only this user can use: not a symbolic link, owned by this
/// user, no permission for group or others, and a parent that others cannot write to
/// (or that is sticky, as /tmp is), so nobody else can plant, replace or rename what is
/// in it.
pub fn check_dir(path: &Path) -> io::Result<()> {
    let meta = std::fs::symlink_metadata(path).map_err(|e| failed(path, "reading", e))?;
    if !meta.is_dir() {
        return Err(refused(
            path,
            format_args!("it is {}, not a directory", kind(&meta)),
        ));
    }
    let me = euid();
    if meta.uid() != me {
        return Err(refused(
            path,
            format_args!(
                "the directory belongs to uid {}, not to this user (uid {me}); use a directory of your own",
                meta.uid()
            ),
        ));
    }
    let mode = meta.mode() & 0o7777;
    if mode & 0o077 != 0 {
        return Err(refused(
            path,
            format_args!(
                "the directory is open to group or others (mode {mode:o}); it must be its owner's alone (chmod 700 it, or name a directory that does not exist yet)"
            ),
        ));
    }
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    // The parent may be reached through links (/tmp on some systems is one).
    let up = std::fs::metadata(parent).map_err(|e| failed(parent, "reading", e))?;
    let up_mode = up.mode() & 0o7777;
    if up_mode & 0o022 != 0 && up_mode & 0o1000 == 0 {
        return Err(refused(
            path,
            format_args!(
                "its parent {} can be written by others (mode {up_mode:o}, not sticky), who could swap the directory",
                parent.display()
            ),
        ));
    }
    Ok(())
}

/// Open `path` with `options` (which must not truncate), not through a link and without
/// blocking on a FIFO; then check it is a regular file, and with `ours` that it is this
/// user's, narrowing its mode to 0600.
fn open(path: &Path, options: &mut OpenOptions, ours: bool, doing: &str) -> io::Result<File> {
    let file = options
        .mode(FILE_MODE)
        .custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK)
        .open(path)
        .map_err(|e| failed(path, doing, e))?;
    let meta = file.metadata().map_err(|e| failed(path, doing, e))?;
    if !meta.is_file() {
        return Err(refused(path, format_args!("it is {}", kind(&meta))));
    }
    if ours {
        let me = euid();
        if meta.uid() != me {
            return Err(refused(
                path,
                format_args!(
                    "it belongs to uid {}, not to this user (uid {me})",
                    meta.uid()
                ),
            ));
        }
        if meta.mode() & 0o077 != 0 {
            file.set_permissions(std::fs::Permissions::from_mode(FILE_MODE))
                .map_err(|e| failed(path, "narrowing the mode of", e))?;
        }
    }
    // Blocking from here on, as any file: O_NONBLOCK was only for the open.
    // SAFETY: fcntl on a descriptor we own; F_GETFL/F_SETFL touch no memory.
    let fd = file.as_raw_fd();
    let flags = unsafe { libc::fcntl(fd, libc::F_GETFL) };
    if flags == -1 || unsafe { libc::fcntl(fd, libc::F_SETFL, flags & !libc::O_NONBLOCK) } == -1 {
        return Err(failed(path, doing, io::Error::last_os_error()));
    }
    Ok(file)
}

/// `path` for writing from its start: created 0600, or an existing file of this user's
/// emptied (after the checks of this module, so a refused file is left as it was).
pub fn create(path: &Path) -> io::Result<File> {
    let file = open(
        path,
        OpenOptions::new().write(true).create(true).truncate(false),
        true,
        "creating",
    )?;
    file.set_len(0).map_err(|e| failed(path, "emptying", e))?;
    Ok(file)
}

/// A new file `path` (an existing one, or a link there, is an error), 0600.
pub fn create_new(path: &Path) -> io::Result<File> {
    open(
        path,
        OpenOptions::new().write(true).create_new(true),
        true,
        "creating",
    )
}

/// A new file `path`, after removing a stale one only if it is a regular file of this
/// user's (anything else there is refused): for files written aside and renamed.
pub fn create_fresh(path: &Path) -> io::Result<File> {
    match std::fs::symlink_metadata(path) {
        Ok(meta) if meta.is_file() && meta.uid() == euid() => {
            std::fs::remove_file(path).map_err(|e| failed(path, "removing the stale", e))?;
        }
        Ok(meta) => {
            return Err(refused(
                path,
                format_args!(
                    "something else is in its place ({}, uid {}); remove it by hand",
                    kind(&meta),
                    meta.uid()
                ),
            ));
        }
        Err(e) if e.kind() == io::ErrorKind::NotFound => {}
        Err(e) => return Err(failed(path, "reading", e)),
    }
    create_new(path)
}

/// `path` for appending, created 0600 if it is missing.
pub fn append(path: &Path) -> io::Result<File> {
    open(
        path,
        OpenOptions::new().append(true).create(true),
        true,
        "opening",
    )
}

/// `path` for reading and writing in place, created 0600 if it is missing; its contents
/// are kept.
pub fn open_rw(path: &Path) -> io::Result<File> {
    open(
        path,
        OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false),
        true,
        "opening",
    )
}

/// Write `contents` to `path` ([`create`]).
pub fn write(path: &Path, contents: impl AsRef<[u8]>) -> io::Result<()> {
    create(path)?
        .write_all(contents.as_ref())
        .map_err(|e| failed(path, "writing", e))
}

/// The file [`replace`] writes before it renames it: `<name>.part` beside `path`.
pub fn part_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().map(OsString::from).unwrap_or_default();
    name.push(".part");
    path.with_file_name(name)
}

/// Replace `path` whole with `contents`: written to [`part_path`] ([`create_fresh`]),
/// then renamed over `path`, so a reader sees the old file or the new one, and a link
/// or a FIFO at `path` is replaced, not written through. Not fsynced.
pub fn replace(path: &Path, contents: impl AsRef<[u8]>) -> io::Result<()> {
    let part = part_path(path);
    create_fresh(&part)?
        .write_all(contents.as_ref())
        .map_err(|e| failed(&part, "writing", e))?;
    std::fs::rename(&part, path).map_err(|e| {
        let _ = std::fs::remove_file(&part);
        failed(path, &format!("renaming {} to", part.display()), e)
    })
}

/// `path` for reading if it is a regular file: never through a link, and without
/// blocking on a FIFO (refused) — safe to call from an async loop.
pub fn open_regular(path: &Path) -> io::Result<File> {
    open(path, OpenOptions::new().read(true), false, "opening")
}

/// At most `max` bytes from the start of the regular file `path` ([`open_regular`]).
pub fn read_regular(path: &Path, max: u64) -> io::Result<Vec<u8>> {
    let mut bytes = Vec::new();
    open_regular(path)?
        .take(max)
        .read_to_end(&mut bytes)
        .map_err(|e| failed(path, "reading", e))?;
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ffi::CString;
    use std::os::unix::ffi::OsStrExt;
    use std::time::{Duration, Instant};

    fn scratch(name: &str) -> PathBuf {
        let d =
            std::env::temp_dir().join(format!("fluidswarm-private-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    fn mode(p: &Path) -> u32 {
        std::fs::symlink_metadata(p).expect("stat").mode() & 0o7777
    }

    fn mkfifo(p: &Path) {
        let c = CString::new(p.as_os_str().as_bytes()).expect("path");
        // SAFETY: mkfifo reads the NUL-terminated path we pass.
        assert_eq!(
            unsafe { libc::mkfifo(c.as_ptr(), 0o600) },
            0,
            "mkfifo {}",
            p.display()
        );
    }

    type Opener = fn(&Path) -> io::Result<File>;

    /// An operator's file outside the run directory, and a link to it at `at`.
    fn planted_link(base: &Path, at: &Path) -> PathBuf {
        let target = base.join("operator-secret");
        std::fs::write(&target, "secret\n").expect("target");
        std::fs::set_permissions(&target, std::fs::Permissions::from_mode(0o600)).expect("chmod");
        std::os::unix::fs::symlink(&target, at).expect("symlink");
        target
    }

    #[test]
    fn a_fresh_directory_is_made_0700_and_its_files_0600() {
        let base = scratch("fresh");
        let run = base.join("runs/a");
        dir(&run).expect("created");
        assert_eq!(mode(&run), 0o700);
        write(&run.join("metrics.csv"), "t\n").expect("write");
        append(&run.join("log")).expect("append");
        open_rw(&run.join("poses.csv")).expect("rw");
        create_new(&run.join("new")).expect("new");
        replace(&run.join("join.json"), "{}").expect("replace");
        for f in ["metrics.csv", "log", "poses.csv", "new", "join.json"] {
            assert_eq!(mode(&run.join(f)), 0o600, "{f}");
        }
        assert!(!part_path(&run.join("join.json")).exists());
        // Taken up again as it is; an old file of ours that was 0644 is narrowed.
        dir(&run).expect("ours and private");
        let old = run.join("old.csv");
        std::fs::write(&old, "x,y\n1,2\n").expect("old");
        std::fs::set_permissions(&old, std::fs::Permissions::from_mode(0o644)).expect("chmod");
        write(&old, "x\n").expect("rewrite");
        assert_eq!(mode(&old), 0o600);
        assert_eq!(std::fs::read_to_string(&old).expect("read"), "x\n");
        std::fs::remove_dir_all(&base).expect("cleanup");
    }

    #[test]
    fn an_existing_directory_open_to_others_or_a_link_is_refused_naming_it() {
        let base = scratch("open");
        std::fs::create_dir_all(&base).expect("base");
        let run = base.join("run");
        std::fs::create_dir(&run).expect("dir");
        std::fs::set_permissions(&run, std::fs::Permissions::from_mode(0o777)).expect("chmod");
        let e = dir(&run).expect_err("0777 is refused").to_string();
        assert!(
            e.contains(&run.display().to_string()) && e.contains("mode 777"),
            "{e}"
        );
        std::fs::set_permissions(&run, std::fs::Permissions::from_mode(0o750)).expect("chmod");
        let e = dir(&run).expect_err("0750 is refused").to_string();
        assert!(e.contains("mode 750"), "{e}");
        assert_eq!(mode(&run), 0o750, "a refused directory is left as it was");
        // Control: the same directory once private.
        std::fs::set_permissions(&run, std::fs::Permissions::from_mode(0o700)).expect("chmod");
        dir(&run).expect("private");

        let link = base.join("link");
        std::os::unix::fs::symlink(&run, &link).expect("symlink");
        let e = dir(&link).expect_err("a link is refused").to_string();
        assert!(
            e.contains(&link.display().to_string()) && e.contains("symbolic link"),
            "{e}"
        );

        let file = base.join("file");
        std::fs::write(&file, "").expect("file");
        let e = dir(&file).expect_err("a file is refused").to_string();
        assert!(e.contains("not a directory"), "{e}");

        // A parent anyone may write to (no sticky bit) could swap the directory.
        let open = base.join("open");
        std::fs::create_dir(&open).expect("open");
        std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o777)).expect("chmod");
        let inside = open.join("run");
        let e = dir(&inside)
            .expect_err("a swappable parent is refused")
            .to_string();
        assert!(e.contains("can be written by others"), "{e}");
        std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o1777)).expect("chmod");
        dir(&inside).expect("a sticky parent, as /tmp");
        std::fs::remove_dir_all(&base).expect("cleanup");
    }

    #[test]
    fn a_directory_of_another_user_is_refused() {
        let base = scratch("owner");
        std::fs::create_dir_all(&base).expect("base");
        let (theirs, uid) = if euid() == 0 {
            // As root (CI), give a private directory to nobody.
            let d = base.join("theirs");
            std::fs::create_dir(&d).expect("dir");
            std::fs::set_permissions(&d, std::fs::Permissions::from_mode(0o700)).expect("chmod");
            std::os::unix::fs::chown(&d, Some(65534), Some(65534)).expect("chown");
            (d, 65534)
        } else {
            // As anyone else, the root directory is root's.
            (PathBuf::from("/"), 0)
        };
        let e = check_dir(&theirs).expect_err("not ours").to_string();
        assert!(
            e.contains(&theirs.display().to_string())
                && e.contains(&format!("belongs to uid {uid}, not to this user")),
            "{e}"
        );
        std::fs::remove_dir_all(&base).expect("cleanup");
    }

    #[test]
    fn a_link_planted_at_a_file_is_never_written_through() {
        let base = scratch("link");
        let run = base.join("run");
        dir(&run).expect("run");
        let metrics = run.join("metrics.csv");
        let target = planted_link(&base, &metrics);
        let openers: [(&str, Opener); 5] = [
            ("create", create),
            ("create_new", create_new),
            ("create_fresh", create_fresh),
            ("append", append),
            ("open_rw", open_rw),
        ];
        for (name, f) in openers {
            let e = f(&metrics).expect_err(name).to_string();
            assert!(e.contains(&metrics.display().to_string()), "{name}: {e}");
        }
        let e = write(&metrics, "t,tick\n").expect_err("write").to_string();
        assert!(e.contains("symbolic link"), "{e}");
        assert!(open_regular(&metrics).is_err(), "nor read through");
        assert_eq!(
            std::fs::read_to_string(&target).expect("target"),
            "secret\n"
        );
        assert_eq!(mode(&target), 0o600);

        // A link at the .part of a file written aside: refused, the target unchanged.
        let join = run.join("join.json");
        let part = part_path(&join);
        std::fs::remove_file(&target).expect("rm");
        let target = planted_link(&base, &part);
        let e = replace(&join, "{\"joined\":1}")
            .expect_err("refused")
            .to_string();
        assert!(e.contains(&part.display().to_string()), "{e}");
        assert_eq!(
            std::fs::read_to_string(&target).expect("target"),
            "secret\n"
        );
        assert!(!join.exists());
        // Control: a stale .part of our own is removed and the file written.
        std::fs::remove_file(&part).expect("rm link");
        std::fs::write(&part, "stale").expect("stale part");
        replace(&join, "{\"joined\":1}").expect("replaced");
        assert_eq!(
            std::fs::read_to_string(&join).expect("join"),
            "{\"joined\":1}"
        );
        // A link at the file itself is replaced by the rename, not followed.
        std::fs::remove_file(&join).expect("rm");
        std::os::unix::fs::symlink(&target, &join).expect("symlink");
        replace(&join, "{\"joined\":2}").expect("replaced");
        assert!(!std::fs::symlink_metadata(&join).expect("stat").is_symlink());
        assert_eq!(
            std::fs::read_to_string(&target).expect("target"),
            "secret\n"
        );
        std::fs::remove_dir_all(&base).expect("cleanup");
    }

    #[test]
    fn a_fifo_in_place_of_a_file_is_refused_at_once() {
        let base = scratch("fifo");
        let run = base.join("run");
        dir(&run).expect("run");
        let fifo = run.join("join.json");
        mkfifo(&fifo);
        let started = Instant::now();
        let e = read_regular(&fifo, 4096)
            .expect_err("a FIFO is no file")
            .to_string();
        assert!(
            e.contains(&fifo.display().to_string()) && e.contains("FIFO"),
            "{e}"
        );
        let e = create(&fifo).expect_err("nor written").to_string();
        assert!(e.contains("FIFO"), "{e}");
        assert!(
            started.elapsed() < Duration::from_secs(1),
            "{:?}",
            started.elapsed()
        );
        // Control: a regular file there is read.
        std::fs::remove_file(&fifo).expect("rm");
        replace(&fifo, "{\"joined\":3}").expect("write");
        assert_eq!(read_regular(&fifo, 4096).expect("read"), b"{\"joined\":3}");
        assert_eq!(read_regular(&fifo, 3).expect("read"), b"{\"j");
        std::fs::remove_dir_all(&base).expect("cleanup");
    }
}
