//! `ccl-operator serve` started without swarm-launch makes its run directory itself:
//! 0700 when it is new, refused (naming it) when it exists and is not this user's
//! private directory, before anything is read, written or started.

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ccl-run-dir-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch");
    d
}

fn mode(p: &Path) -> u32 {
    std::fs::symlink_metadata(p)
        .expect("stat")
        .permissions()
        .mode()
        & 0o7777
}

/// `ccl-operator serve` of run `dir-test` with `--out out`, aimed at a port nobody
/// listens on: the directory comes before the bus.
fn serve(out: &Path, state: Option<&Path>) -> Child {
    let scenario = Path::new(env!("CARGO_MANIFEST_DIR")).join("../launch/scenarios/spread.toml");
    Command::new(env!("CARGO_BIN_EXE_ccl-operator"))
        .args(["serve", "--scenario"])
        .arg(&scenario)
        .args(["--run", "dir-test", "--mode", "client"])
        .args(["--connect", "tcp/127.0.0.1:9", "--out"])
        .arg(out)
        .args(
            state
                .map(|s| [Path::new("--state"), s])
                .into_iter()
                .flatten(),
        )
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("ccl-operator")
}

/// Wait up to 20 s for `child` to exit; `None` (and the child killed) if it did not.
fn exited(child: &mut Child) -> Option<std::process::ExitStatus> {
    let deadline = Instant::now() + Duration::from_secs(20);
    while Instant::now() < deadline {
        if let Some(status) = child.try_wait().expect("try_wait") {
            return Some(status);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = child.kill();
    let _ = child.wait();
    None
}

#[test]
fn an_existing_run_directory_open_to_others_is_refused_and_a_new_one_is_made_0700() {
    let base = scratch("open");
    let out = base.join("run");
    std::fs::create_dir(&out).expect("run dir");
    std::fs::set_permissions(&out, std::fs::Permissions::from_mode(0o777)).expect("chmod");
    let mut child = serve(&out, None);
    let status = exited(&mut child).expect("refused at once, not left running");
    let stderr = std::io::read_to_string(child.stderr.take().expect("stderr")).expect("stderr");
    assert!(!status.success(), "{stderr}");
    assert!(
        stderr.contains(&out.display().to_string()) && stderr.contains("mode 777"),
        "{stderr}"
    );
    assert_eq!(mode(&out), 0o777, "a refused directory is left as it was");
    assert!(
        std::fs::read_dir(&out).expect("read").next().is_none(),
        "nothing is written into it"
    );

    // Control: a path that does not exist yet is made, 0700, and the operator goes on
    // (to a bus nobody listens on).
    let fresh = base.join("fresh");
    let mut child = serve(&fresh, None);
    let deadline = Instant::now() + Duration::from_secs(20);
    while !fresh.is_dir() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    let made = fresh.is_dir();
    if child.try_wait().expect("try_wait").is_none() {
        let _ = child.kill();
    }
    let _ = child.wait();
    assert!(made, "{} was not made", fresh.display());
    assert_eq!(mode(&fresh), 0o700);

    // A state file elsewhere (`--state`) must be in a private directory as well.
    let open = base.join("state");
    std::fs::create_dir(&open).expect("state dir");
    std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o777)).expect("chmod");
    let mut child = serve(&fresh, Some(&open.join("ccl-state.json")));
    let status = exited(&mut child).expect("refused at once, not left running");
    let stderr = std::io::read_to_string(child.stderr.take().expect("stderr")).expect("stderr");
    assert!(!status.success(), "{stderr}");
    assert!(
        stderr.contains(&open.display().to_string()) && stderr.contains("mode 777"),
        "{stderr}"
    );
    assert!(!open.join("ccl-state.json").exists());
    std::fs::remove_dir_all(&base).expect("cleanup");
}
