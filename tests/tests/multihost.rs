//! A swarm across hosts: Linux network namespaces joined by veth links stand in for
//! four machines. `swarm-launch router` runs in R with a link to each of A, B and C;
//! A runs the world side (`swarm-launch world`: world-sim and the ccl-operator as clients
//! of the router), B and C each half of the robots (`swarm-launch robots`, each with a
//! bundle of only its own robots' credentials). Access control is on: the router holds
//! the run's dictionary and role table.
//!
//! 1. Lockstep: the run's `poses.csv` is byte for byte the one-host in-process oracle's.
//! 2. C's link is cut (no FIN, no RST: `ip link set … down`) for longer than zenoh's
//!    lease, then brought back: C's robots are marked failed and removed, B's go on, and
//!    C's rejoin once the link is back — every step within the bounds docs/reliability.md
//!    states ("Lost host"), with the lease at 3 s (a base configuration every process is
//!    given) and the router's `block/wait_before_close` at 0.5 s.
//!
//! Needs root (network namespaces). Without root it is skipped with a message, unless
//! `CI` is set: then it fails.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use fluidswarm_tests::{
    bin, corridor, output_within, run_oracle, scratch, serial, summary, tail, Csv, Procs,
    COMMAND_TIMEOUT,
};

/// Robots per robot host.
const PER_HOST: u32 = 4;
const ROBOTS: u32 = 2 * PER_HOST;
/// zenoh's transport lease of every process in this test [ms]. More than two lockstep
/// deadlines: a cut in the middle of a tick costs two (the tick's robots whose answers
/// were lost, then the rest at the next tick), and a robot whose session the router drops
/// at the lease before its deadline passed is removed without being marked failed.
const LEASE_MS: u64 = 3000;
/// The lockstep deadline of run 2 [ms]: a robot silent this long is marked failed.
const LOCKSTEP_TIMEOUT_MS: u64 = 1000;
/// What marking C's robots failed may take past two deadlines: the log line's write and
/// this test's 20 ms poll, on a shared machine.
const FAIL_MARGIN: Duration = Duration::from_millis(500);
/// zenoh's SO_LINGER on a TCP link: the close of a dead link may wait this long before
/// the router lets its liveliness tokens go (docs/reliability.md, "Lost host").
const LINGER: Duration = Duration::from_secs(10);
/// What removal may take past the lease and the linger: the next metrics sample (every
/// 0.5 s of sim time) and this test's poll.
const REMOVE_MARGIN: Duration = Duration::from_secs(1);

/// `ip ARGS…`, which must succeed.
fn ip(args: &[&str]) {
    let o = output_within(Command::new("ip").args(args), COMMAND_TIMEOUT);
    assert!(
        o.status.success(),
        "ip {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The four hosts: namespaces R (router), A (world), B and C (robots), each of A, B, C
/// with a veth link to R on its own /24. Every namespace (and with it every link) is
/// deleted on drop, also when the test fails.
struct Net {
    tag: String,
}

/// The hosts with a link to R, and their subnet's third octet.
const HOSTS: [(&str, u8); 3] = [("a", 1), ("b", 2), ("c", 3)];

impl Net {
    fn new() -> Net {
        // Unique per test run: namespaces and links of a crashed earlier run stay apart.
        let tag = format!("{}", std::process::id() % 100_000);
        let net = Net { tag };
        ip(&["netns", "add", &net.ns("r")]);
        ip(&["-n", &net.ns("r"), "link", "set", "lo", "up"]);
        for (h, n) in HOSTS {
            ip(&["netns", "add", &net.ns(h)]);
            ip(&["-n", &net.ns(h), "link", "set", "lo", "up"]);
            let (host_if, router_if) = (net.host_if(h), net.router_if(h));
            ip(&[
                "link",
                "add",
                &host_if,
                "netns",
                &net.ns(h),
                "type",
                "veth",
                "peer",
                "name",
                &router_if,
                "netns",
                &net.ns("r"),
            ]);
            ip(&[
                "-n",
                &net.ns(h),
                "addr",
                "add",
                &format!("10.9.{n}.1/24"),
                "dev",
                &host_if,
            ]);
            ip(&[
                "-n",
                &net.ns("r"),
                "addr",
                "add",
                &format!("10.9.{n}.2/24"),
                "dev",
                &router_if,
            ]);
            ip(&["-n", &net.ns(h), "link", "set", &host_if, "up"]);
            ip(&["-n", &net.ns("r"), "link", "set", &router_if, "up"]);
        }
        net
    }

    fn ns(&self, host: &str) -> String {
        format!("fsw-{}-{host}", self.tag)
    }

    /// Interface names stay within the kernel's 15 characters.
    fn host_if(&self, host: &str) -> String {
        format!("fh{}{host}", self.tag)
    }

    fn router_if(&self, host: &str) -> String {
        format!("fr{}{host}", self.tag)
    }

    /// The router's endpoint as `host` reaches it.
    fn router_ep(host: &str) -> String {
        let n = HOSTS
            .iter()
            .find(|(h, _)| *h == host)
            .map_or(0, |(_, n)| *n);
        format!("tcp/10.9.{n}.2:7447")
    }

    /// The link between R and `host` down (`false`) or up.
    fn link(&self, host: &str, up: bool) {
        let state = if up { "up" } else { "down" };
        ip(&[
            "-n",
            &self.ns("r"),
            "link",
            "set",
            &self.router_if(host),
            state,
        ]);
    }

    /// `ip netns exec <ns of host> program args…`, as a child of `procs`.
    fn spawn(&self, procs: &mut Procs, name: &str, host: &str, args: &[String], log: &Path) {
        let mut all = vec![
            "netns".to_string(),
            "exec".into(),
            self.ns(host),
            bin("swarm-launch").display().to_string(),
        ];
        all.extend_from_slice(args);
        procs.spawn(name, Path::new("ip"), &all, log);
    }
}

impl Drop for Net {
    fn drop(&mut self) {
        // Deleting a namespace deletes its end of every veth, and with it the pair.
        for h in ["r", "a", "b", "c"] {
            let _ = Command::new("ip")
                .args(["netns", "del", &self.ns(h)])
                .status();
        }
    }
}

/// Whether this test can run; `false`: skip (printed). Under `CI` it must run.
fn may_run() -> bool {
    // The effective uid, second of the `Uid:` line.
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let root = status
        .lines()
        .find_map(|l| l.strip_prefix("Uid:"))
        .and_then(|u| u.split_whitespace().nth(1))
        == Some("0");
    if root {
        return true;
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "the multi-host test needs root for network namespaces, and CI is set: run CI as root"
    );
    eprintln!("skipping the multi-host test: network namespaces need root (CI is not set)");
    false
}

fn launcher(args: &[&str]) -> std::process::Output {
    let o = output_within(
        Command::new(bin("swarm-launch")).args(args),
        COMMAND_TIMEOUT,
    );
    assert!(
        o.status.success(),
        "swarm-launch {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// The run's credentials (on "host A") and a bundle for each robot host, every file on
/// top of `base`.
fn credentials(dir: &Path, base: &Path, sets: &[String]) -> PathBuf {
    let access = dir.join("access");
    let mut args = vec![
        "access".to_string(),
        "init".into(),
        corridor().display().to_string(),
        "--run".into(),
        format!("multihost-{}", std::process::id()),
        "--listen".into(),
        Net::router_ep("a"),
        "--out".into(),
        access.display().to_string(),
        "--zenoh-config".into(),
        base.display().to_string(),
        "--hosts".into(),
        "b,c".into(),
    ];
    args.extend(sets.iter().cloned());
    launcher(&args.iter().map(String::as_str).collect::<Vec<_>>());
    for host in ["b", "c"] {
        launcher(&[
            "access",
            "bundle",
            &access.display().to_string(),
            "--ids",
            bundle_ids(host),
            "--host",
            host,
            "--connect",
            &Net::router_ep(host),
            "--out",
            &dir.join(format!("host-{host}")).display().to_string(),
        ]);
    }
    access
}

/// The robots each host starts.
fn started_ids(host: &str) -> String {
    match host {
        "b" => format!("0-{}", PER_HOST - 1),
        _ => format!("{PER_HOST}-{}", ROBOTS - 1),
    }
}

/// The credentials each host holds: B also those of the ids the CCL may inject.
fn bundle_ids(host: &str) -> &'static str {
    match host {
        "b" => "0-3,8-9",
        _ => "4-7",
    }
}

/// `--set K=V` for each of `sets`.
fn set_flags(sets: &[&str]) -> Vec<String> {
    sets.iter()
        .flat_map(|s| ["--set".to_string(), s.to_string()])
        .collect()
}

/// Start the world side on A and the robots on B and C for the run directory `out`.
fn start_run(net: &Net, procs: &mut Procs, dir: &Path, out: &Path, sets: &[String]) {
    start_run_with(net, procs, dir, out, sets, &[]);
}

/// [`start_run`] with more flags for `swarm-launch world`.
fn start_run_with(
    net: &Net,
    procs: &mut Procs,
    dir: &Path,
    out: &Path,
    sets: &[String],
    world_flags: &[&str],
) {
    // Private, as swarm-launch requires of a run directory that exists already (the
    // processes' output goes into it).
    std::os::unix::fs::DirBuilderExt::mode(&mut std::fs::DirBuilder::new(), 0o700)
        .create(out)
        .expect("run directory");
    let mut world = vec![
        "world".to_string(),
        corridor().display().to_string(),
        "--connect".into(),
        Net::router_ep("a"),
        "--access".into(),
        dir.join("access").display().to_string(),
        "--out".into(),
        out.display().to_string(),
        "--quiet".into(),
        "--no-report".into(),
        // C first: it holds no credentials for injected ids and says so; B starts them.
        "--deploy-hosts".into(),
        "c,b".into(),
    ];
    world.extend(sets.iter().cloned());
    world.extend(world_flags.iter().map(|f| f.to_string()));
    net.spawn(procs, "world", "a", &world, &out.join("world.out"));
    for host in ["b", "c"] {
        let mut robots = vec![
            "robots".to_string(),
            corridor().display().to_string(),
            "--name".into(),
            host.to_string(),
            "--ids".into(),
            started_ids(host),
            "--access".into(),
            dir.join(format!("host-{host}")).display().to_string(),
            "--out".into(),
            out.join(format!("host-{host}")).display().to_string(),
            "--quiet".into(),
        ];
        robots.extend(sets.iter().cloned());
        let name = format!("robots-{host}");
        net.spawn(
            procs,
            &name,
            host,
            &robots,
            &out.join(format!("{name}.out")),
        );
    }
}

/// Wait (bounded) for `name` to exit with success.
fn exits_cleanly(procs: &mut Procs, name: &str, within: Duration, log: &Path) {
    let status = procs.wait(name, within);
    assert!(
        status.is_some_and(|s| s.success()),
        "{name}: {status:?} (None: still running after {within:?})\n{}",
        tail(&std::fs::read_to_string(log).unwrap_or_default(), 40)
    );
}

/// (sim time, robots) of the last metrics sample of run directory `out`.
fn last_sample(out: &Path) -> Option<(f64, u32)> {
    let text = std::fs::read_to_string(out.join("metrics.csv")).ok()?;
    let mut cols = text.lines().last()?.split(',');
    let t = cols.next()?.parse().ok()?;
    let _tick = cols.next()?;
    Some((t, cols.next()?.parse().ok()?))
}

/// Wait until the last metrics sample satisfies `ok`; the wall time it took.
fn until_sample(
    out: &Path,
    what: &str,
    within: Duration,
    world_log: &Path,
    ok: impl Fn(f64, u32) -> bool,
) -> Duration {
    let start = Instant::now();
    loop {
        if last_sample(out).is_some_and(|(t, n)| ok(t, n)) {
            return start.elapsed();
        }
        assert!(
            start.elapsed() < within,
            "{what}: not after {within:?}; last sample {:?}\n{}",
            last_sample(out),
            tail(&std::fs::read_to_string(world_log).unwrap_or_default(), 40)
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_swarm_across_hosts_matches_the_oracle_and_survives_a_lost_host() {
    if !may_run() {
        return;
    }
    let _serial = serial();
    let started = Instant::now();
    let dir = scratch("multihost");
    bin("swarm-launch");
    let built = started.elapsed();
    // Every process starts from this: a dead host is noticed after 2 s.
    let base = dir.join("base.json5");
    std::fs::write(
        &base,
        format!("{{ transport: {{ link: {{ tx: {{ lease: {LEASE_MS} }} }} }} }}"),
    )
    .expect("base config");
    // The router gives up on a full queue towards a dead host after 0.5 s, well before
    // world-sim would give up on its own queue towards the router (5 s, zenoh's default).
    let router_extra = dir.join("router-extra.json5");
    std::fs::write(
        &router_extra,
        "{ transport: { link: { tx: { queue: { congestion_control: { block: { wait_before_close: 500000 } } } } } } }",
    )
    .expect("router config");
    let count = format!("robots.count={ROBOTS}");
    // Two ids for injection (8, 9): the run's credentials cover them.
    let budget = "ccl.deployment.budget=2";
    let access = credentials(&dir, &base, &set_flags(&[&count, budget]));

    let net = Net::new();
    // Declared after the network: dropped first, so no process outlives its namespace.
    let mut procs = Procs::default();
    let router_log = dir.join("router.log");
    net.spawn(
        &mut procs,
        "router",
        "r",
        &[
            "router".to_string(),
            "--access".into(),
            access.display().to_string(),
            "--zenoh-config".into(),
            router_extra.display().to_string(),
            "--listen".into(),
            "tcp/0.0.0.0:7447".into(),
            "--log-file".into(),
            router_log.display().to_string(),
        ],
        &dir.join("router.out"),
    );
    let deadline = Instant::now() + Duration::from_secs(20);
    while !std::fs::read_to_string(&router_log)
        .unwrap_or_default()
        .contains("router serving")
    {
        assert!(
            procs.running().contains(&"router".to_string()),
            "the router exited: {}",
            std::fs::read_to_string(dir.join("router.out")).unwrap_or_default()
        );
        assert!(Instant::now() < deadline, "the router never served");
        std::thread::sleep(Duration::from_millis(20));
    }

    // Run 1: lockstep across the hosts equals the one-host oracle, with one robot the
    // CCL injects at an entrance far from the swarm (λ = 1), started by B's agent.
    let t1 = Instant::now();
    let sets1 = [
        count.as_str(),
        budget,
        "duration=3",
        "ccl.deployment.mode=\"adaptive\"",
        "ccl.deployment.entrances=[[1.0, 1.0]]",
        "ccl.deployment.lambda=1",
    ];
    let run1 = dir.join("run1");
    start_run(&net, &mut procs, &dir, &run1, &set_flags(&sets1));
    exits_cleanly(
        &mut procs,
        "world",
        Duration::from_secs(90),
        &run1.join("logs/world-sim.log"),
    );
    for host in ["b", "c"] {
        let name = format!("robots-{host}");
        exits_cleanly(
            &mut procs,
            &name,
            Duration::from_secs(15),
            &run1.join(format!("{name}.out")),
        );
    }
    let run1_wall = t1.elapsed();
    let s = summary(&run1);
    assert_eq!(s["end_reason"], "duration", "{s}");
    assert_eq!(s["robots_end"], ROBOTS + 1, "the injected robot is in: {s}");
    assert_eq!(s["reproducible"], true, "{s}");
    let agent_log = |host: &str| {
        std::fs::read_to_string(run1.join(format!("robots-{host}.out"))).unwrap_or_default()
    };
    assert!(
        agent_log("c").contains("this host holds no credentials for robot 8"),
        "C refuses, naming why:\n{}",
        agent_log("c")
    );
    assert!(
        agent_log("b").contains("started an injected robot-node robot=8"),
        "B starts robot 8:\n{}",
        agent_log("b")
    );
    assert!(run1.join("host-b/logs/robot-8.log").is_file());
    let oracle = dir.join("oracle");
    run_oracle(&corridor(), &oracle, &sets1);
    let bus = std::fs::read(run1.join("poses.csv")).expect("bus poses");
    let want = std::fs::read(oracle.join("poses.csv")).expect("oracle poses");
    assert!(bus.len() > 5_000, "{} bytes of poses", bus.len());
    assert!(
        bus == want,
        "poses.csv across hosts differs from the one-host oracle's"
    );

    // Run 2: host C loses its link for longer than the lease, then gets it back.
    let timeout = format!("lockstep_timeout_ms={LOCKSTEP_TIMEOUT_MS}");
    // Long enough never to end by itself: it is stopped once C's robots are back.
    let sets2 = [count.as_str(), budget, "duration=100000", timeout.as_str()];
    let run2 = dir.join("run2");
    let t2 = Instant::now();
    start_run(&net, &mut procs, &dir, &run2, &set_flags(&sets2));
    let world_log = run2.join("logs/world-sim.log");
    until_sample(
        &run2,
        "run 2 under way with every robot",
        Duration::from_secs(60),
        &world_log,
        |t, n| t >= 1.0 && n == ROBOTS,
    );
    // Nothing was closed at its lease while every host was up.
    const EXPIRED: &str = "link(s) on which nothing came for their lease";
    let router_text = || std::fs::read_to_string(&router_log).unwrap_or_default();
    assert!(
        !router_text().contains(EXPIRED),
        "links expired before the cut\n{}",
        tail(&router_text(), 20)
    );
    let cut = Instant::now();
    net.link("c", false);
    // docs/reliability.md, "Lost host": 1. marked failed after the lockstep deadline; a
    // cut in the middle of a tick costs two deadlines. Timed from the cut to each of C's
    // robots' "marked failed" line in world-sim's log.
    let fail_bound = Duration::from_millis(2 * LOCKSTEP_TIMEOUT_MS) + FAIL_MARGIN;
    let mut marked_at = Vec::new();
    for id in PER_HOST..ROBOTS {
        let needle = format!("robot={id}");
        let marked = || {
            std::fs::read_to_string(&world_log)
                .unwrap_or_default()
                .lines()
                .any(|l| l.contains("marked failed") && l.contains(&needle))
        };
        while !marked() {
            assert!(
                cut.elapsed() < 2 * fail_bound,
                "robot {id} of C was not marked failed {:?} after the cut\n{}",
                cut.elapsed(),
                tail(&std::fs::read_to_string(&world_log).unwrap_or_default(), 40)
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        marked_at.push(cut.elapsed());
    }
    let failed_after = marked_at.iter().max().copied().unwrap_or_default();
    assert!(
        failed_after <= fail_bound,
        "C's robots marked failed {marked_at:?} after the cut: more than two deadlines of \
         {LOCKSTEP_TIMEOUT_MS} ms and {FAIL_MARGIN:?}"
    );
    // 2. removed when the router drops their sessions: the lease, plus up to the 10 s
    // SO_LINGER of the dead link's close.
    let remove_bound = Duration::from_millis(LEASE_MS) + LINGER + REMOVE_MARGIN;
    until_sample(
        &run2,
        "C's robots removed",
        remove_bound.saturating_sub(cut.elapsed()),
        &world_log,
        |_, n| n == ROBOTS - PER_HOST,
    );
    let gone = cut.elapsed();
    assert!(
        gone <= remove_bound,
        "C's robots removed {gone:?} after the cut: the bound is the lease ({LEASE_MS} ms) \
         + {LINGER:?} + {REMOVE_MARGIN:?}"
    );
    // The router says why it dropped them (zenoh itself only at debug level); its report
    // comes within a second of the first close.
    let said = Instant::now() + Duration::from_secs(5);
    while !router_text().contains(EXPIRED) && Instant::now() < said {
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(
        router_text().contains(EXPIRED),
        "the router's log does not say that C's links expired at the lease\n{}",
        tail(&router_text(), 20)
    );
    // B's robots go on while C is away: the world's clock does not wait for C.
    let (t_gone, _) = last_sample(&run2).expect("a sample");
    until_sample(
        &run2,
        "B's robots run on without C",
        Duration::from_secs(20),
        &world_log,
        |t, _| t >= t_gone + 2.0,
    );
    // Down for at least twice the lease: every session towards C has expired.
    let down_for = Duration::from_millis(2 * LEASE_MS + 1000);
    if let Some(rest) = down_for.checked_sub(cut.elapsed()) {
        std::thread::sleep(rest);
    }
    let up = Instant::now();
    net.link("c", true);
    let down = up - cut;
    let back = until_sample(
        &run2,
        "C's robots rejoined",
        Duration::from_secs(30),
        &world_log,
        |_, n| n == ROBOTS,
    );
    let (t_back, _) = last_sample(&run2).expect("a sample");
    until_sample(
        &run2,
        "the whole swarm runs on",
        Duration::from_secs(20),
        &world_log,
        |t, n| t >= t_back + 1.0 && n == ROBOTS,
    );
    // A clean stop: SIGTERM to the world launcher ends the run; the robots leave on
    // world/end and their launchers exit.
    let status = Command::new("kill")
        .args(["-TERM", &procs.pid("world").to_string()])
        .status()
        .expect("kill");
    assert!(status.success());
    let world_status = procs.wait("world", Duration::from_secs(20));
    assert!(world_status.is_some(), "the world launcher did not stop");
    for host in ["b", "c"] {
        let name = format!("robots-{host}");
        exits_cleanly(
            &mut procs,
            &name,
            Duration::from_secs(15),
            &run2.join(format!("{name}.out")),
        );
    }
    let s = summary(&run2);
    assert_eq!(s["end_reason"], "shutdown", "{s}");
    assert_eq!(s["robots_end"], ROBOTS, "{s}");
    let ids = |key: &str| -> Vec<u64> {
        s[key]
            .as_array()
            .map(|a| a.iter().filter_map(|v| v.as_u64()).collect())
            .unwrap_or_default()
    };
    let (failed, departed) = (ids("failed"), ids("departed"));
    for id in PER_HOST..ROBOTS {
        assert!(
            failed.contains(&u64::from(id)),
            "robot {id} of C not marked failed: {s}"
        );
        assert!(
            departed.contains(&u64::from(id)),
            "robot {id} of C not removed: {s}"
        );
    }
    // Every robot of C has a pose in the last tick: they are back in the world.
    let poses = Csv::read(&run2.join("poses.csv"));
    let (t, id) = (poses.col("t"), poses.col("id"));
    let last = poses.rows.last().expect("poses")[t];
    let at_end: Vec<u32> = poses
        .rows
        .iter()
        .filter(|r| r[t] == last)
        .map(|r| r[id] as u32)
        .collect();
    assert_eq!(at_end, (0..ROBOTS).collect::<Vec<_>>());
    assert!(
        procs.running() == vec!["router".to_string()],
        "only the router is left: {:?}",
        procs.running()
    );
    let (split_wall, region_lost) =
        split_world_across_hosts(&net, &mut procs, &dir, [&count, budget]);
    eprintln!(
        "multihost: split world (lead on A, region 1 on C) {:.1} s wall, region 1's host \
         lost and the run ended {:.1} s after the cut",
        split_wall.as_secs_f64(),
        region_lost.as_secs_f64()
    );
    eprintln!(
        "multihost: build check {:.1} s; run 1 (lockstep, {ROBOTS} robots on 2 hosts, 3 s sim) \
         {:.1} s wall; run 2 {:.1} s wall: C down {:.1} s, its robots marked failed {:.1} s \
         and removed {:.1} s after the cut, back {:.1} s after the link came up; test {:.1} s",
        built.as_secs_f64(),
        run1_wall.as_secs_f64(),
        t2.elapsed().as_secs_f64(),
        down.as_secs_f64(),
        failed_after.as_secs_f64(),
        gone.as_secs_f64(),
        back.as_secs_f64(),
        started.elapsed().as_secs_f64()
    );
    drop(procs);
    drop(net);
}

/// Start region 1 of a two-region split on host C for run directory `out`.
fn start_region(net: &Net, procs: &mut Procs, dir: &Path, out: &Path, sets: &[String]) {
    let mut args = vec![
        "region".to_string(),
        "1/2".into(),
        corridor().display().to_string(),
        "--connect".into(),
        Net::router_ep("c"),
        // The world's credentials: a region is the world's role.
        "--access".into(),
        dir.join("access").display().to_string(),
        "--out".into(),
        out.join("region-c").display().to_string(),
    ];
    args.extend(sets.iter().cloned());
    net.spawn(procs, "region", "c", &args, &out.join("region.out"));
}

/// Runs 3 and 4: the world split into two regions, the lead on A and region 1 on C,
/// robots on B and C. 3: lockstep equals the one-host oracle. 4: C's link is cut; the
/// lead ends the run naming region 1 instead of waiting for it. Returns run 3's wall time
/// and how long after the cut run 4 ended.
fn split_world_across_hosts(
    net: &Net,
    procs: &mut Procs,
    dir: &Path,
    [count, budget]: [&str; 2],
) -> (Duration, Duration) {
    let split = ["--regions", "2", "--remote-regions"];
    // 8 s: the swarm, released at x = 3.5, crosses the split at x = 7 on its way east.
    let sets3 = [count, budget, "duration=8"];
    let run3 = dir.join("run3");
    let t3 = Instant::now();
    start_run_with(net, procs, dir, &run3, &set_flags(&sets3), &split);
    start_region(net, procs, dir, &run3, &set_flags(&sets3));
    exits_cleanly(
        procs,
        "world",
        Duration::from_secs(90),
        &run3.join("logs/world-sim.log"),
    );
    exits_cleanly(
        procs,
        "region",
        Duration::from_secs(15),
        &run3.join("region-c/logs/world-sim-1.log"),
    );
    for host in ["b", "c"] {
        let name = format!("robots-{host}");
        exits_cleanly(
            procs,
            &name,
            Duration::from_secs(15),
            &run3.join(format!("{name}.out")),
        );
    }
    let wall = t3.elapsed();
    let s = summary(&run3);
    assert_eq!(s["end_reason"], "duration", "{s}");
    assert_eq!(s["reproducible"], true, "{s}");
    let frames = &s["regions"]["frames"];
    let (lead, east) = (frames["0"].as_u64(), frames["1"].as_u64());
    assert!(
        lead.is_some_and(|n| n > 0) && east.is_some_and(|n| n > 0),
        "both regions sent frames: {s}"
    );
    let oracle = dir.join("oracle3");
    run_oracle(&corridor(), &oracle, &sets3);
    for f in ["poses.csv", "metrics.csv"] {
        let bus = std::fs::read(run3.join(f)).expect("bus file");
        let want = std::fs::read(oracle.join(f)).expect("oracle file");
        assert!(
            bus == want,
            "{f} of a world split across hosts differs from the oracle's"
        );
    }

    // Run 4: region 1's host is cut off mid-run.
    let timeout = format!("lockstep_timeout_ms={LOCKSTEP_TIMEOUT_MS}");
    let sets4 = [count, budget, "duration=100000", timeout.as_str()];
    let run4 = dir.join("run4");
    start_run_with(net, procs, dir, &run4, &set_flags(&sets4), &split);
    start_region(net, procs, dir, &run4, &set_flags(&sets4));
    let world_log = run4.join("logs/world-sim.log");
    until_sample(
        &run4,
        "run 4 under way",
        Duration::from_secs(60),
        &world_log,
        |t, n| t >= 1.0 && n == ROBOTS,
    );
    let cut = Instant::now();
    net.link("c", false);
    // The lead sees region 1's token go when the router drops its session (the lease,
    // and the linger of the dead link's close), or gives its report up (two deadlines and
    // 5 s): the first ends the run.
    let bound = Duration::from_millis(LEASE_MS.min(2 * LOCKSTEP_TIMEOUT_MS + 5000))
        + LINGER
        + REMOVE_MARGIN;
    let status = procs.wait("world", bound);
    let ended = cut.elapsed();
    assert!(
        status.is_some(),
        "the lead still runs {ended:?} after region 1's host was cut off\n{}",
        tail(&std::fs::read_to_string(&world_log).unwrap_or_default(), 30)
    );
    let s = summary(&run4);
    let why = s["end_reason"].as_str().unwrap_or_default();
    assert!(
        why.contains("region") && why.contains('1'),
        "the end names region 1: {s}"
    );
    assert_eq!(s["reproducible"], false, "{s}");
    // B's robots leave on world/end; C's are cut off (stopped with the namespaces).
    exits_cleanly(
        procs,
        "robots-b",
        Duration::from_secs(15),
        &run4.join("robots-b.out"),
    );
    net.link("c", true);
    (wall, ended)
}
