//! Field robots (`robot-node --ros2`) against a spare credential (issue 28, F6 and F7).
//!
//! Six field robots drive the bases world-sim `--ros2` serves, each with its own
//! credentials. An attacker holds the credentials of the budget's spare ids (no base, no
//! process) and publishes on their own `robot/<id>/field` keys, which the ACL allows:
//! - F6: two ghosts at (1000, 1000) claiming R_c = 1e300, which (48)'s damping turned
//!   into F = 0 for every robot that counted them: the swarm froze in its block;
//! - F7: one ghost 0.4 m ahead of robot 0, wherever robot 0 says it is, claiming
//!   p = −1e6: robot 0 was pulled to the wall.
//!
//! Each run is compared with the control, the same swarm with no ghost: the swarm spreads
//! as far, and robot 0 stays as close to the others, within the bands below. The robots'
//! logs must name the refused ghosts, so that a ghost that never reached them (an ACL
//! refusal, a wrong key) cannot pass for a refused one.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use fluidswarm_fdl::FlowVars;
use fluidswarm_protocol::{decode, encode, Broadcast, FieldBroadcast, Keys};
use fluidswarm_tests::{
    coverage_at, finish, robot0_apart, scratch, serial, start_ros2_swarm, workspace,
};
use zenoh::Wait;

const ROBOTS: u32 = 6;
const SETS: [&str; 3] = ["clock=\"realtime\"", "duration=10", "robots.count=6"];

/// What the attacker does with the spare ids' sessions while the run lasts.
#[derive(Clone, Copy, PartialEq)]
enum Attack {
    None,
    /// F6: ids 6 and 7 at (1000, 1000), R_c = 1e300.
    Ghosts,
    /// F7: id 6 at robot 0 + (0.4, 0), p = −1e6.
    Pull,
}

fn now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// A lone robot's broadcast (ρ = 0, p = 0, T = T_amb) with the given lies.
fn ghost(id: u32, position: [f64; 2], comm_radius: f64, pressure: f64) -> FieldBroadcast {
    FieldBroadcast::new(
        id,
        now(),
        position,
        [0.0, 0.0],
        Broadcast {
            flow: FlowVars {
                pressure,
                temperature: 1.0,
                ..FlowVars::default()
            },
            velocity: [0.0, 0.0],
            mass: 1.0,
            viscosity: 0.0,
            smoothing_length: 0.8,
            comm_radius,
            param_version: 0,
            param_epoch: 0,
        },
    )
}

/// Run the field swarm under `attack` in `dir`; returns how many ghost broadcasts went
/// out.
fn run(dir: &Path, attack: Attack) -> u64 {
    let scenario = workspace().join("launch/scenarios/fig16-spread-rd1.6-unicycle.toml");
    let mut swarm = start_ros2_swarm(&scenario, dir, ROBOTS, &SETS, &[], &[]);
    let keys = Keys::new(&swarm.run).expect("run name");
    let stop = Arc::new(AtomicBool::new(false));
    let attacker = (attack != Attack::None).then(|| {
        let (access, stop) = (swarm.access.clone(), stop.clone());
        std::thread::spawn(move || {
            let open = |id: u32| {
                let path = access.join(format!("robots/robot-{id}.json5"));
                let config = zenoh::Config::from_file(&path)
                    .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                zenoh::open(config)
                    .wait()
                    .unwrap_or_else(|e| panic!("robot-{id}'s credentials open a session: {e}"))
            };
            let spares: Vec<(u32, zenoh::Session)> = match attack {
                Attack::Ghosts => vec![(ROBOTS, open(ROBOTS)), (ROBOTS + 1, open(ROBOTS + 1))],
                _ => vec![(ROBOTS, open(ROBOTS))],
            };
            // Where robot 0 says it is: a spare id may read every field broadcast.
            let robot0 = spares[0]
                .1
                .declare_subscriber(keys.robot_field(0))
                .wait()
                .expect("subscribing to robot 0's broadcast");
            let mut at = None;
            let mut sent = 0u64;
            while !stop.load(Ordering::Relaxed) {
                while let Ok(Some(s)) = robot0.try_recv() {
                    if let Ok(b) = decode::<FieldBroadcast>(&s.payload().to_bytes()) {
                        at = Some(b.position);
                    }
                }
                for (id, s) in &spares {
                    let b = match (attack, at) {
                        (Attack::Ghosts, _) => ghost(*id, [1000.0, 1000.0], 1e300, 0.0),
                        (_, Some([x, y])) => ghost(*id, [x + 0.4, y], 2.0, -1e6),
                        (_, None) => continue,
                    };
                    if s.put(keys.robot_field(*id), encode(&b)).wait().is_ok() {
                        sent += 1;
                    }
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            for (_, s) in spares {
                let _ = s.close().wait();
            }
            sent
        })
    });
    finish(&mut swarm.procs, dir);
    stop.store(true, Ordering::Relaxed);
    attacker.map_or(0, |a| a.join().expect("attacker thread"))
}

/// Whether some robot's log names `id`'s broadcast as refused.
fn refused_in_logs(dir: &Path, id: u32) -> bool {
    (0..ROBOTS).any(|r| {
        std::fs::read_to_string(dir.join(format!("robot-{r}.log"))).is_ok_and(|log| {
            log.lines()
                .any(|l| l.contains("broadcast refused") && l.contains(&format!("robot={id}")))
        })
    })
}

#[test]
fn spare_ids_neither_freeze_the_field_swarm_nor_pull_a_robot_away() {
    let _serial = serial();
    let dir = scratch("field-trust");
    let [control, ghosts, pull] = ["control", "ghosts", "pull"].map(|d| {
        let d = dir.join(d);
        std::fs::create_dir_all(&d).expect("run dir");
        d
    });
    assert_eq!(run(&control, Attack::None), 0);
    let sent_ghosts = run(&ghosts, Attack::Ghosts);
    let sent_pull = run(&pull, Attack::Pull);
    // The attacks happened, reached the robots and were refused there.
    assert!(
        sent_ghosts > 100 && sent_pull > 50,
        "{sent_ghosts} / {sent_pull} sent"
    );
    assert!(refused_in_logs(&ghosts, ROBOTS) && refused_in_logs(&ghosts, ROBOTS + 1));
    assert!(refused_in_logs(&pull, ROBOTS));
    assert!(!refused_in_logs(&control, ROBOTS));

    // F6: the swarm spreads as the control does (frozen, it kept its block's ~5 m²
    // against the control's ~12 m² at 5 s). Real time: two-sided bands. (Neighbour
    // spacing is no measure here: six robots split the radio network within seconds.)
    for at in [5.0, 10.0] {
        let (c, g) = (coverage_at(&control, at), coverage_at(&ghosts, at));
        eprintln!("coverage at {at} s: control {c:.2} m², ghosts {g:.2} m²");
        assert!(c > 10.0, "the control did not spread by {at} s: {c} m²");
        assert!(
            (0.85..=1.15).contains(&(g / c)),
            "coverage ratio {} at {at} s",
            g / c
        );
    }

    // F7: robot 0 stays in the swarm (pulled, it ended ~10 m off at the wall).
    let (c0, p0) = (robot0_apart(&control, ROBOTS), robot0_apart(&pull, ROBOTS));
    eprintln!("robot 0 from the others' centroid: control {c0:.2} m, pull {p0:.2} m");
    assert!(c0 < 4.0, "control: robot 0 {c0} m from the others");
    assert!((p0 - c0).abs() < 2.0, "pulled {p0} m vs {c0} m");
}
