//! The fuzz contracts on a stable toolchain, without libFuzzer: every seed, every file in
//! `corpus/<target>/` and `regressions/<target>/`, and a few thousand deterministic
//! mutations of the seeds go through the same check functions the fuzz targets call.
//!
//! `FLUIDSWARM_WRITE_SEEDS=1 cargo test --test corpus write_seeds` rewrites the
//! `corpus/<target>/seed-*` files from `src/seeds.rs`.
//! `FLUIDSWARM_MUTATIONS=N` changes the number of mutated inputs per target.

use std::path::{Path, PathBuf};

use fluidswarm_fuzz::{check_fn, seeds::seeds, TARGETS};

fn targets() -> Vec<&'static str> {
    let mut t = TARGETS.to_vec();
    if cfg!(feature = "operator") {
        t.push("ccl_apply");
    }
    t
}

fn dir(kind: &str, target: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(kind)
        .join(target)
}

/// The files in `d`, sorted; none if `d` does not exist (a target without
/// `regressions/`).
fn files(d: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(d)
        .map(|rd| rd.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    v.retain(|p| p.is_file());
    v.sort();
    v
}

/// The files of `corpus/<target>/`: a directory that is missing, unreadable or empty is
/// an error, not an empty corpus (every target has committed `seed-*` files).
fn corpus_files(target: &str) -> Vec<PathBuf> {
    let d = dir("corpus", target);
    if let Err(e) = std::fs::read_dir(&d) {
        panic!("{target}: its corpus {} cannot be read: {e}", d.display());
    }
    let v = files(&d);
    assert!(
        !v.is_empty(),
        "{target}: its corpus {} is empty",
        d.display()
    );
    v
}

/// Run `check` on `input`, naming the input if it panics.
fn run(target: &str, what: &str, input: &[u8]) {
    let check = check_fn(target).unwrap_or_else(|| panic!("no check for {target}"));
    let r = std::panic::catch_unwind(|| check(input));
    if let Err(e) = r {
        let msg = e
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_default();
        let preview: String = String::from_utf8_lossy(&input[..input.len().min(400)]).into();
        panic!(
            "{target}: {what} ({} bytes) broke the contract: {msg}\ninput (hex): {}\ninput (text): {preview:?}",
            input.len(),
            hex(&input[..input.len().min(200)])
        );
    }
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

#[test]
fn write_seeds() {
    if std::env::var_os("FLUIDSWARM_WRITE_SEEDS").is_none() {
        return;
    }
    // ccl_apply's seeds are written without the `operator` feature too.
    for t in TARGETS.iter().copied().chain(["ccl_apply"]) {
        let d = dir("corpus", t);
        std::fs::create_dir_all(&d).expect("mkdir");
        for old in files(&d) {
            if old
                .file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("seed-"))
            {
                std::fs::remove_file(old).expect("rm");
            }
        }
        for (i, s) in seeds(t).iter().enumerate() {
            std::fs::write(d.join(format!("seed-{i:02}")), s).expect("write");
        }
    }
}

#[test]
fn every_target_has_seeds_and_a_check() {
    for t in targets() {
        assert!(check_fn(t).is_some(), "{t}");
        assert!(!seeds(t).is_empty(), "{t} has no seeds");
    }
    // Also `ccl_apply`'s, which is replayed only with the `operator` feature.
    for t in TARGETS.iter().copied().chain(["ccl_apply"]) {
        corpus_files(t);
    }
}

#[test]
fn seeds_are_accepted_inputs() {
    use fluidswarm_protocol::*;
    fn all<M: Message>(t: &str) {
        for (i, s) in seeds(t).iter().enumerate() {
            if let Err(e) = decode::<M>(s) {
                panic!("{t} seed {i} does not decode: {e}");
            }
        }
    }
    all::<Hello>("decode_hello");
    all::<SensorFrame>("decode_frame");
    all::<RobotOutput>("decode_output");
    all::<ParamSet>("decode_params");
    all::<RunEnd>("decode_run_end");
    all::<Stop>("decode_stop");
    all::<CclRound>("decode_round");
    all::<CclDecision>("decode_decision");
    all::<DeployRequest>("decode_deploy_request");
    all::<DeployReply>("decode_deploy_reply");
    all::<FieldBroadcast>("decode_field");
    for (i, s) in seeds("ros2_cdr").iter().enumerate() {
        let ok = fluidswarm_ros2::decode::<fluidswarm_ros2::Twist>(s).is_ok()
            || fluidswarm_ros2::decode::<fluidswarm_ros2::Odometry>(s).is_ok()
            || fluidswarm_ros2::decode::<fluidswarm_ros2::LaserScan>(s).is_ok()
            || fluidswarm_ros2::decode::<fluidswarm_ros2::TFMessage>(s).is_ok();
        assert!(ok, "ros2_cdr seed {i} is no message");
    }
    for (i, s) in seeds("ccl_command").iter().enumerate() {
        if let Err(e) = CclCommand::from_json(s) {
            panic!("ccl_command seed {i} refused: {e}");
        }
    }
    for (i, s) in seeds("world_state").iter().enumerate() {
        if let Err(e) = WorldState::from_json(s) {
            panic!("world_state seed {i} refused: {e}");
        }
    }
    for (i, s) in seeds("metrics_json").iter().enumerate() {
        let text = std::str::from_utf8(s).expect("utf-8");
        if let Err(e) = MetricsSample::from_json(text) {
            panic!("metrics_json seed {i} refused: {e}");
        }
    }
    let base = fluidswarm_fuzz::assets_dir();
    for (i, s) in seeds("scenario_toml").iter().enumerate() {
        let (text, ov) = fluidswarm_fuzz::split_scenario_input(s);
        if let Err(e) = fluidswarm_scenario::Scenario::from_toml_str(&text, &base, "seed", &ov) {
            panic!("scenario_toml seed {i} refused: {e}\n{text}");
        }
    }
}

/// The committed `seed-*` files of the postcard targets are what `src/seeds.rs` writes
/// now: a protocol change (a new field, a version bump) that was not followed by
/// `FLUIDSWARM_WRITE_SEEDS=1` would leave seeds every decoder refuses at the version.
#[test]
fn committed_postcard_seeds_are_current() {
    for t in TARGETS.iter().filter(|t| t.starts_with("decode_")) {
        let committed: Vec<Vec<u8>> = corpus_files(t)
            .into_iter()
            .filter(|p| {
                p.file_name()
                    .is_some_and(|n| n.to_string_lossy().starts_with("seed-"))
            })
            .map(|p| std::fs::read(p).expect("read"))
            .collect();
        assert!(
            committed == seeds(t),
            "corpus/{t}/seed-* differ from src/seeds.rs: run \
             FLUIDSWARM_WRITE_SEEDS=1 cargo test --test corpus write_seeds"
        );
    }
}

#[test]
fn seeds_and_corpus_files_keep_the_contract() {
    for t in targets() {
        for (i, s) in seeds(t).iter().enumerate() {
            run(t, &format!("seed {i}"), s);
        }
        for f in corpus_files(t)
            .into_iter()
            .chain(files(&dir("regressions", t)))
        {
            let data = std::fs::read(&f).expect("read");
            run(t, &f.display().to_string(), &data);
        }
    }
}

/// xorshift64*: deterministic, no dependency.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next() % n as u64) as usize
        }
    }
}

/// Byte strings worth splicing in: postcard edge values and text tokens.
const TOKENS: &[&[u8]] = &[
    b"\x00",
    b"\x01",
    b"\xff",
    b"\x80",
    b"\xff\xff\xff\xff\x0f",
    b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\x01",
    &[0, 0, 0, 0, 0, 0, 0xf8, 0x7f],
    &[0, 0, 0, 0, 0, 0, 0xf0, 0x7f],
    &[0, 0, 0, 0, 0, 0, 0xf0, 0xff],
    &[0, 0, 0, 0, 0, 0, 0, 0x80],
    b"\"",
    b"{",
    b"}",
    b"[",
    b"]",
    b",",
    b":",
    b"=",
    b".",
    b"\n",
    b"-",
    b"1e999",
    b"-0.0",
    b"1.7976931348623157e308",
    b"5e-324",
    b"0.30000000000000004",
    b"null",
    b"inf",
    b"nan",
    b"18446744073709551615",
    b"9223372036854775808",
    b"\"\\u0000\"",
    b"[[world.obstacles]]\n",
    b"[[events]]\n",
    b"[[ccl.at]]\n",
    b"robots.count=",
    b"world.obstacles.0.",
];

fn mutate(rng: &mut Rng, pool: &[Vec<u8>]) -> Vec<u8> {
    let mut v = pool[rng.below(pool.len())].clone();
    for _ in 0..1 + rng.below(4) {
        let len = v.len();
        match rng.below(8) {
            0 if len > 0 => {
                let i = rng.below(len);
                v[i] ^= 1 << rng.below(8);
            }
            1 if len > 0 => {
                let i = rng.below(len);
                v[i] = rng.next() as u8;
            }
            2 => {
                let i = rng.below(len + 1);
                v.insert(i, rng.next() as u8);
            }
            3 if len > 0 => {
                let a = rng.below(len);
                let b = (a + 1 + rng.below(16)).min(len);
                v.drain(a..b);
            }
            4 if len > 0 => {
                let a = rng.below(len);
                let b = (a + 1 + rng.below(32)).min(len);
                let chunk = v[a..b].to_vec();
                let at = rng.below(len + 1);
                v.splice(at..at, chunk);
            }
            5 => {
                let t = TOKENS[rng.below(TOKENS.len())];
                let at = rng.below(len + 1);
                if rng.below(2) == 0 || at + t.len() > len {
                    v.splice(at..at, t.iter().copied());
                } else {
                    v[at..at + t.len()].copy_from_slice(t);
                }
            }
            6 => v.truncate(rng.below(len + 1)),
            _ => {
                let other = &pool[rng.below(pool.len())];
                if !other.is_empty() {
                    let a = rng.below(other.len());
                    let b = (a + 1 + rng.below(64)).min(other.len());
                    let at = rng.below(len + 1);
                    v.splice(at..at, other[a..b].iter().copied());
                }
            }
        }
    }
    v
}

#[test]
fn mutated_seeds_keep_the_contract() {
    let n: usize = std::env::var("FLUIDSWARM_MUTATIONS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3000);
    for (k, t) in targets().into_iter().enumerate() {
        let pool = seeds(t);
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15 ^ (k as u64 + 1));
        for i in 0..n {
            let input = mutate(&mut rng, &pool);
            run(t, &format!("mutation {i}"), &input);
        }
    }
}
