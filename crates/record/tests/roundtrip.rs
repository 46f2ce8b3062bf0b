//! A recording read back with the `mcap` crate: every channel with its schema, messages
//! at their sim times, and a resumed run's next segment.

use std::collections::BTreeMap;

use fluidswarm_record::mcap::{segment_name, topics};
use fluidswarm_record::{segment_path, Recording, RobotPose, RunFacts};
use fluidswarm_world::geometry::Shape;
use foxglove::messages::log;

fn facts() -> RunFacts {
    RunFacts {
        bounds: [0.0, 0.0, 10.0, 10.0],
        sensing_radius: 1.2,
        comm_radius: 3.2,
    }
}

fn pose(id: u32, x: f64) -> RobotPose {
    RobotPose {
        id,
        position: [x, 1.0],
        z: 0.0,
        velocity: [0.1, 0.0],
        heading: None,
    }
}

#[test]
fn every_channel_comes_back_with_its_schema_and_messages_at_sim_time() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = segment_path(dir.path());
    assert_eq!(path.file_name().and_then(|s| s.to_str()), Some("run.mcap"));
    let mut rec = Recording::create(&path, facts(), &["t", "tick", "robots"]).expect("create");
    rec.obstacles(
        0.0,
        &[Shape::Circle {
            center: [5.0, 5.0],
            radius: 1.0,
        }],
    );
    for k in 0..10u32 {
        let t = f64::from(k) * 0.05;
        rec.links(t, &[(0, 1), (1, 0)]);
        rec.robots(t + 0.05, &[pose(0, 1.0), pose(1, 2.0)])
            .expect("robots");
    }
    rec.metrics(0.5, &[0.5, 10.0, 2.0]);
    rec.event(0.25, log::Level::Info, "scenario", "destroyed 1 robots");
    rec.params(0.1, 1, 3);
    rec.applied(0.2, 1, 1, 3);
    rec.log_line(0.3, log::Level::Warning, "robot-1", "late frame");
    rec.close().expect("close");

    let bytes = std::fs::read(&path).expect("read");
    let summary = mcap::Summary::read(&bytes)
        .expect("summary")
        .expect("a summary section");
    let by_topic: BTreeMap<String, (String, String)> = summary
        .channels
        .values()
        .map(|c| {
            let schema = c.schema.as_ref().map_or(String::new(), |s| s.name.clone());
            (c.topic.clone(), (schema, c.message_encoding.clone()))
        })
        .collect();
    let want = [
        (topics::ROBOTS, "foxglove.SceneUpdate", "protobuf"),
        (topics::RANGES, "foxglove.SceneUpdate", "protobuf"),
        (topics::LINKS, "foxglove.SceneUpdate", "protobuf"),
        (topics::WORLD, "foxglove.SceneUpdate", "protobuf"),
        (topics::METRICS, "fluidswarm.Metrics", "json"),
        (topics::EVENTS, "foxglove.Log", "protobuf"),
        (topics::PARAMS, "fluidswarm.ParamSet", "json"),
        (topics::APPLIED, "fluidswarm.Applied", "json"),
        (topics::LOG, "foxglove.Log", "protobuf"),
    ];
    for (topic, schema, encoding) in want {
        assert_eq!(
            by_topic.get(topic),
            Some(&(schema.to_string(), encoding.to_string())),
            "{topic} in {by_topic:?}"
        );
    }

    let mut counts: BTreeMap<String, usize> = BTreeMap::new();
    let mut metrics = None;
    let mut first_robots = None;
    for m in mcap::MessageStream::new(&bytes).expect("stream") {
        let m = m.expect("message");
        *counts.entry(m.channel.topic.clone()).or_default() += 1;
        if m.channel.topic == topics::METRICS {
            metrics = Some((
                m.log_time,
                String::from_utf8(m.data.to_vec()).expect("utf8"),
            ));
        }
        if m.channel.topic == topics::ROBOTS && first_robots.is_none() {
            first_robots = Some(m.log_time);
        }
    }
    assert_eq!(counts[topics::ROBOTS], 10);
    assert_eq!(counts[topics::RANGES], 10);
    assert_eq!(counts[topics::LINKS], 10);
    assert_eq!(counts[topics::WORLD], 1);
    assert_eq!(first_robots, Some(50_000_000), "sim time 0.05 s");
    let (time, json) = metrics.expect("a metrics message");
    assert_eq!(time, 500_000_000);
    let v: serde_json::Value = serde_json::from_str(&json).expect("json");
    assert_eq!(
        v,
        serde_json::json!({"t": 0.5, "tick": 10.0, "robots": 2.0})
    );
}

#[test]
fn a_resume_writes_the_next_segment_and_leaves_the_first_alone() {
    let dir = tempfile::tempdir().expect("tempdir");
    std::fs::write(dir.path().join(segment_name(0)), b"first").expect("write");
    std::fs::write(dir.path().join(segment_name(1)), b"second").expect("write");
    let next = segment_path(dir.path());
    assert_eq!(next, dir.path().join("run.2.mcap"));
    let rec = Recording::create(&next, facts(), &["t"]).expect("create");
    rec.close().expect("close");
    assert_eq!(
        std::fs::read(dir.path().join("run.mcap")).expect("read"),
        b"first"
    );
}

#[test]
fn process_warnings_are_merged_on_the_log_topic_and_nothing_else_changes() {
    use fluidswarm_record::logs;
    let dir = tempfile::tempdir().expect("tempdir");
    let path = segment_path(dir.path());
    let mut rec = Recording::create(&path, facts(), &["t"]).expect("create");
    for k in 0..=60u32 {
        rec.robots(f64::from(k) * 0.05, &[pose(0, 1.0)])
            .expect("robots");
    }
    rec.close().expect("close");
    let before = mcap::MessageStream::new(&std::fs::read(&path).expect("read"))
        .expect("stream")
        .count();
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .expect("after 1970")
        .as_nanos() as u64;
    let logs_dir = dir.path().join("logs");
    std::fs::create_dir(&logs_dir).expect("logs");
    // Written the way tracing writes, at the wall time the recording was made.
    let secs = now / 1_000_000_000;
    let stamp = std::process::Command::new("date")
        .args([
            "-u",
            "-d",
            &format!("@{secs}"),
            "+%Y-%m-%dT%H:%M:%S.000000Z",
        ])
        .output()
        .expect("date");
    let stamp = String::from_utf8_lossy(&stamp.stdout).trim().to_string();
    std::fs::write(
        logs_dir.join("robot-1.log"),
        format!("{stamp}  INFO robot_node: joined\n{stamp}  WARN robot_node: late frame\n"),
    )
    .expect("log");
    assert_eq!(
        logs::merge_run_logs(dir.path(), &logs_dir).expect("merge"),
        1
    );

    let bytes = std::fs::read(&path).expect("read");
    let all: Vec<_> = mcap::MessageStream::new(&bytes)
        .expect("stream")
        .map(|m| m.expect("message"))
        .collect();
    assert_eq!(all.len(), before + 1);
    let log: Vec<_> = all
        .iter()
        .filter(|m| m.channel.topic == topics::LOG)
        .collect();
    assert_eq!(log.len(), 1);
    assert_eq!(
        log[0].channel.schema.as_ref().map(|s| s.name.as_str()),
        Some("foxglove.Log")
    );
    assert!(log[0].log_time <= 3_000_000_000, "{}", log[0].log_time);
    let text = String::from_utf8_lossy(&log[0].data);
    assert!(
        text.contains("late frame") && text.contains("robot-1"),
        "{text}"
    );
}

/// Every message but the wall clock's, per topic: (log time, bytes).
fn messages_of(path: &std::path::Path) -> BTreeMap<String, Vec<(u64, Vec<u8>)>> {
    let bytes = std::fs::read(path).expect("read");
    let mut out: BTreeMap<String, Vec<(u64, Vec<u8>)>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let m = m.expect("a whole message");
        if m.channel.topic != topics::CLOCK {
            out.entry(m.channel.topic.clone())
                .or_default()
                .push((m.log_time, m.data.to_vec()));
        }
    }
    out
}

#[test]
fn the_writer_thread_records_what_the_recording_records_itself() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (own, threaded) = (dir.path().join("own.mcap"), dir.path().join("thread.mcap"));
    let fields = ["t", "tick", "robots"];
    let shapes = vec![Shape::Circle {
        center: [5.0, 5.0],
        radius: 1.0,
    }];
    let mut rec = Recording::create(&own, facts(), &fields).expect("create");
    let bg = fluidswarm_record::Background::start(
        Recording::create(&threaded, facts(), &fields).expect("create"),
    )
    .expect("thread");
    rec.obstacles(0.0, &shapes);
    bg.obstacles(0.0, shapes.clone());
    // Three seconds of 20 ticks each: three flushes on the way.
    for k in 0..60u32 {
        let t = f64::from(k) * 0.05;
        let robots = vec![pose(0, 1.0 + t), pose(1, 2.0 - t)];
        rec.links(t, &[(0, 1), (1, 0)]);
        bg.links(t, vec![(0, 1), (1, 0)]);
        rec.robots(t + 0.05, &robots).expect("robots");
        bg.robots(t + 0.05, robots);
        if k % 10 == 0 {
            rec.metrics(t, &[t, f64::from(k), 2.0]);
            bg.metrics(t, vec![t, f64::from(k), 2.0]);
        }
    }
    rec.event(1.0, log::Level::Info, "destroy", "destroyed 1 robots");
    bg.event(1.0, log::Level::Info, "destroy", "destroyed 1 robots");
    rec.params(0.1, 1, 3);
    bg.params(0.1, 1, 3);
    rec.applied(0.2, 1, 1, 3);
    bg.applied(0.2, 1, 1, 3);
    rec.close().expect("close");
    bg.close().expect("close");
    let (a, b) = (messages_of(&own), messages_of(&threaded));
    assert_eq!(a.len(), 8, "{:?}", a.keys());
    assert_eq!(a, b);
}
