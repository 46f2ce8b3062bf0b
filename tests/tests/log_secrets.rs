//! No secret in any log, at any level, and logs readable by their owner only.
//!
//! A short run at `RUST_LOG=debug`, where zenoh prints each process's whole
//! configuration (its user-password credentials with it). Every password of the run's
//! access directory, and the CCL's seal key, must be absent from every log and from
//! swarm-launch's own stderr and stdout; the dumps
//! themselves must be there, redacted (so the check is not passed by a quiet log); log
//! files are 0600 and `logs/` 0700.

use std::os::unix::fs::PermissionsExt;
use std::process::{Command, Stdio};
use std::time::Duration;

use fluidswarm_tests::{bin, free_port, launch_args, output_within, scratch, serial, workspace};

const ROBOTS: usize = 3;

#[test]
fn a_debug_level_run_logs_no_password_and_keeps_its_logs_private() {
    let _serial = serial();
    let dir = scratch("log-secrets");
    let out = dir.join("run");
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let count = format!("robots.count={ROBOTS}");
    let mut args = launch_args(
        &workspace().join("launch/scenarios/spread.toml"),
        &out,
        &["--no-report", "--listen", &endpoint],
        &[&count, "duration=2"],
    );
    // Not quiet: swarm-launch's own progress and end of run are part of the check.
    args.retain(|a| a != "--quiet");
    let o = output_within(
        Command::new(bin("swarm-launch"))
            .args(&args)
            .env("RUST_LOG", "debug")
            .stdin(Stdio::null()),
        Duration::from_secs(180),
    );
    assert!(
        o.status.success(),
        "the run failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );

    let access = out.join("access");
    let dictionary = std::fs::read_to_string(access.join("passwords.txt")).expect("passwords");
    let mut secrets: Vec<String> = dictionary
        .lines()
        .filter_map(|l| l.split_once(':').map(|(_, pw)| pw.to_string()))
        .collect();
    assert!(
        secrets.len() > ROBOTS + 4,
        "a password per role and robot id: {}",
        secrets.len()
    );
    let seal = std::fs::read_to_string(access.join("ccl.seal")).expect("ccl.seal");
    secrets.push(seal.trim().to_string());
    assert!(secrets.iter().all(|s| s.len() >= 32), "random secrets");

    let logs = out.join("logs");
    let mode = |p: &std::path::Path| {
        std::fs::metadata(p)
            .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
            .permissions()
            .mode()
            & 0o777
    };
    assert_eq!(mode(&logs), 0o700, "logs/ is the owner's only");
    let files: Vec<_> = std::fs::read_dir(&logs)
        .expect("logs/")
        .map(|e| e.expect("entry").path())
        .collect();
    // world-sim, ccl-operator and one per robot.
    assert!(files.len() > ROBOTS + 1, "too few logs: {files:?}");
    let mut dumps = 0;
    for f in &files {
        assert_eq!(mode(f), 0o600, "{} is readable by others", f.display());
        let text = std::fs::read_to_string(f).expect("log");
        for s in &secrets {
            assert!(
                !text.contains(s.as_str()),
                "{} holds a secret of the run",
                f.display()
            );
        }
        dumps += text
            .lines()
            .filter(|l| l.contains("Config:") && l.contains("<redacted>"))
            .count();
    }
    // swarm-launch's own output, which an operator's terminal or CI log keeps.
    let own = [
        ("stderr", String::from_utf8_lossy(&o.stderr)),
        ("stdout", String::from_utf8_lossy(&o.stdout)),
    ];
    for (what, text) in &own {
        for s in &secrets {
            assert!(
                !text.contains(s.as_str()),
                "swarm-launch's {what} holds a secret"
            );
        }
    }
    // It did speak (a silent swarm-launch would pass the check above).
    assert!(
        own[1].1.contains(out.to_string_lossy().as_ref()),
        "swarm-launch's stdout does not name its run directory: {}",
        own[1].1
    );
    // zenoh's configuration dump of every process was logged, with its secrets blanked.
    assert!(
        dumps >= ROBOTS + 2,
        "only {dumps} redacted configuration dumps in {} logs: was the run at debug level?",
        files.len()
    );
}
