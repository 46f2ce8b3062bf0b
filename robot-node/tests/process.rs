//! The built `robot-node` binary against a fake world-sim: a zenoh peer session in the
//! test, listening on a free loopback port. Every wait is bounded, and a guard kills the
//! child on drop so a failing test leaves no process behind.

use std::io::{Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::path::PathBuf;
use std::process::{Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{anyhow, bail, ensure, Context, Result};
use fluidswarm_bus::{open_session, BusArgs, Role};
use fluidswarm_protocol::{
    decode, encode, Hello, Keys, RobotOutput, RunEnd, SensorFrame, Stop, PROTOCOL_VERSION,
};
use tokio::time::{sleep, timeout, Instant};
use zenoh::Session;

const TEST_BUDGET: Duration = Duration::from_secs(30);
const WAIT: Duration = Duration::from_secs(10);

/// A child process killed (and reaped) when dropped, with its stderr in a file.
struct Child {
    child: std::process::Child,
    stderr: PathBuf,
}

impl Child {
    fn stderr(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    /// Wait (bounded) for the child to exit by itself.
    async fn wait_exit(&mut self, within: Duration) -> Result<ExitStatus> {
        let deadline = Instant::now() + within;
        loop {
            if let Some(status) = self.child.try_wait()? {
                return Ok(status);
            }
            if Instant::now() > deadline {
                bail!(
                    "robot-node did not exit within {within:?}; stderr:\n{}",
                    self.stderr()
                );
            }
            sleep(Duration::from_millis(50)).await;
        }
    }
}

impl Drop for Child {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_file(&self.stderr);
    }
}

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// A run name no other test (or concurrent test binary) uses.
fn unique(prefix: &str) -> String {
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    format!("{prefix}-{}-{n}", std::process::id())
}

fn free_port() -> Result<u16> {
    let l = std::net::TcpListener::bind("127.0.0.1:0")?;
    Ok(l.local_addr()?.port())
}

/// The fake world-sim: a hub session listening on a fresh loopback port.
async fn fake_world(run: &str) -> Result<(Session, String)> {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port()?);
    let args = BusArgs {
        run: run.to_owned(),
        listen: vec![endpoint.clone()],
        ..Default::default()
    };
    Ok((open_session(&args, Role::Hub).await?, endpoint))
}

fn spawn_node(id: u32, run: &str, endpoint: &str, extra: &[&str]) -> Result<Child> {
    spawn_node_logging(id, run, endpoint, extra, "info")
}

fn spawn_node_logging(
    id: u32,
    run: &str,
    endpoint: &str,
    extra: &[&str],
    rust_log: &str,
) -> Result<Child> {
    let mut args = vec!["--spawn", "1.5,-2"];
    args.extend_from_slice(extra);
    spawn_robot(id, run, endpoint, &args, rust_log)
}

/// robot-node `--id id --run run --connect endpoint` and `args`.
fn spawn_robot(id: u32, run: &str, endpoint: &str, args: &[&str], rust_log: &str) -> Result<Child> {
    let stderr = std::env::temp_dir().join(format!("{}-node{id}.stderr", unique(run)));
    let file = std::fs::File::create(&stderr)?;
    let child = Command::new(env!("CARGO_BIN_EXE_robot-node"))
        .args(["--id", &id.to_string()])
        .args(["--run", run, "--connect", endpoint])
        .args(args)
        .env("RUST_LOG", rust_log)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(file)
        .spawn()
        .context("spawning robot-node")?;
    Ok(Child { child, stderr })
}

fn frame(id: u32, tick: u64) -> SensorFrame {
    SensorFrame {
        version: PROTOCOL_VERSION,
        id,
        tick,
        time: tick as f64 * 0.05,
        position: [1.5, -2.0],
        z: 0.0,
        velocity: [0.0, 0.0],
        obstacles: Vec::new(),
        neighbors: Vec::new(),
        params: None,
        drive: None,
    }
}

fn z(e: zenoh::Error) -> anyhow::Error {
    anyhow!("{e}")
}

/// Wait for the node's first Hello.
async fn await_hello(world: &Session, keys: &Keys, node: &Child, id: u32) -> Result<Hello> {
    let hellos = world
        .declare_subscriber(keys.robot_hello(id))
        .await
        .map_err(z)?;
    let sample = timeout(WAIT, hellos.recv_async())
        .await
        .map_err(|_| anyhow!("no Hello within {WAIT:?}; stderr:\n{}", node.stderr()))?
        .map_err(z)?;
    Ok(decode::<Hello>(&sample.payload().to_bytes())?)
}

/// Send `frame` (repeatedly: the node's subscription may still be on its way) until its
/// output arrives; any output for another tick is an error.
async fn exchange(
    world: &Session,
    keys: &Keys,
    outs: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    frame: &SensorFrame,
) -> Result<RobotOutput> {
    let deadline = Instant::now() + WAIT;
    let bytes = encode(frame);
    loop {
        world
            .put(keys.robot_frame(frame.id), bytes.clone())
            .await
            .map_err(z)?;
        if let Ok(s) = timeout(Duration::from_millis(300), outs.recv_async()).await {
            let out = decode::<RobotOutput>(&s.map_err(z)?.payload().to_bytes())?;
            ensure!(
                out.tick == frame.tick,
                "output for tick {} to frame {}",
                out.tick,
                frame.tick
            );
            return Ok(out);
        }
        ensure!(
            Instant::now() < deadline,
            "no output for tick {}",
            frame.tick
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn node_says_hello_answers_frames_and_survives_garbage() -> Result<()> {
    timeout(TEST_BUDGET, async {
        let run = unique("proc");
        let keys = Keys::new(&run)?;
        let (world, endpoint) = fake_world(&run).await?;
        let outs = world
            .declare_subscriber(keys.robot_out(3))
            .await
            .map_err(z)?;
        let mut node = spawn_node(3, &run, &endpoint, &[])?;

        let hello = await_hello(&world, &keys, &node, 3).await?;
        ensure!(hello.id == 3 && hello.spawn == [1.5, -2.0], "{hello:?}");
        ensure!(hello.pid == node.child.id(), "hello pid {}", hello.pid);

        let out = exchange(&world, &keys, &outs, &frame(3, 1)).await?;
        ensure!(out.id == 3 && out.broadcast.param_version == 0, "{out:?}");
        // Alone, with no neighbour in the support domain: stand still (48).
        ensure!(out.velocity == [0.0, 0.0], "{out:?}");

        // Garbage, a frame for another robot and a stale tick: all dropped, node alive.
        let frame_key = keys.robot_frame(3);
        world
            .put(&frame_key, b"garbage".to_vec())
            .await
            .map_err(z)?;
        world.put(&frame_key, Vec::<u8>::new()).await.map_err(z)?;
        world
            .put(&frame_key, encode(&frame(4, 9)))
            .await
            .map_err(z)?;
        let mut old_version = encode(&frame(3, 7));
        old_version[0] = 0xff;
        world.put(&frame_key, old_version).await.map_err(z)?;
        world
            .put(&frame_key, encode(&frame(3, 1)))
            .await
            .map_err(z)?;
        let out = exchange(&world, &keys, &outs, &frame(3, 2)).await?;
        ensure!(out.id == 3, "{out:?}");
        ensure!(
            node.child.try_wait()?.is_none(),
            "node died: {}",
            node.stderr()
        );

        // Frames stop: the node warns, holds still (sends nothing) and, after 2 s,
        // announces itself again; a restarted world counting from tick 0 is followed.
        let hellos = world
            .declare_subscriber(keys.robot_hello(3))
            .await
            .map_err(z)?;
        let again = timeout(Duration::from_secs(5), hellos.recv_async())
            .await
            .map_err(|_| anyhow!("no Hello after frames stopped; stderr:\n{}", node.stderr()))?
            .map_err(z)?;
        ensure!(decode::<Hello>(&again.payload().to_bytes())?.id == 3);
        ensure!(
            outs.try_recv().map_err(z)?.is_none(),
            "output without a frame"
        );
        ensure!(
            node.stderr().contains("no sensor frames"),
            "stall not logged:\n{}",
            node.stderr()
        );
        let out = exchange(&world, &keys, &outs, &frame(3, 0)).await?;
        ensure!(out.tick == 0, "{out:?}");

        // world/end: a clean exit.
        world
            .put(keys.world_end(), encode(&RunEnd::new("test over")))
            .await
            .map_err(z)?;
        let status = node.wait_exit(WAIT).await?;
        ensure!(status.success(), "{status}; stderr:\n{}", node.stderr());
        ensure!(
            node.stderr().contains("rejected"),
            "rejects not logged:\n{}",
            node.stderr()
        );
        world.close().await.map_err(z)?;
        Ok(())
    })
    .await
    .map_err(|_| anyhow!("test over its {TEST_BUDGET:?} budget"))?
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn second_node_with_the_same_id_is_refused() -> Result<()> {
    timeout(TEST_BUDGET, async {
        let run = unique("dup");
        let keys = Keys::new(&run)?;
        let (world, endpoint) = fake_world(&run).await?;
        let mut first = spawn_node(5, &run, &endpoint, &[])?;
        // Hello goes out after the liveliness token is declared.
        await_hello(&world, &keys, &first, 5).await?;

        let mut second = spawn_node(5, &run, &endpoint, &[])?;
        let status = second.wait_exit(WAIT).await?;
        ensure!(!status.success(), "second node exited {status}");
        let msg = format!("robot id 5 is already alive on run {run}");
        ensure!(
            second.stderr().contains(&msg),
            "stderr:\n{}",
            second.stderr()
        );
        ensure!(
            first.child.try_wait()?.is_none(),
            "first node died: {}",
            first.stderr()
        );

        // SIGTERM: the first leaves cleanly.
        let killed = Command::new("kill")
            .args(["-TERM", &first.child.id().to_string()])
            .status()?;
        ensure!(killed.success(), "kill failed");
        let status = first.wait_exit(WAIT).await?;
        ensure!(status.success(), "{status}; stderr:\n{}", first.stderr());
        world.close().await.map_err(z)?;
        Ok(())
    })
    .await
    .map_err(|_| anyhow!("test over its {TEST_BUDGET:?} budget"))?
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn node_takes_the_ccl_parameters_queried_and_published() -> Result<()> {
    use fluidswarm_fdl::{FluidParams, Guidance};
    use fluidswarm_protocol::ParamSet;
    timeout(TEST_BUDGET, async {
        let run = unique("params");
        let keys = Keys::new(&run)?;
        let (world, endpoint) = fake_world(&run).await?;
        // The CCL's current set, answered to the node's start-up query.
        let current = encode(&ParamSet::new(
            4,
            FluidParams {
                mass: 2.0,
                ..Default::default()
            },
            Guidance::None,
        ));
        let _ccl = world
            .declare_queryable(keys.ccl_params())
            .callback(move |q| {
                let key = q.key_expr().clone();
                if let Err(e) = zenoh::Wait::wait(q.reply(key, current.clone())) {
                    eprintln!("reply failed: {e}");
                }
            })
            .await
            .map_err(z)?;
        let outs = world
            .declare_subscriber(keys.robot_out(8))
            .await
            .map_err(z)?;
        let node = spawn_node(8, &run, &endpoint, &[])?;
        await_hello(&world, &keys, &node, 8).await?;
        let out = exchange(&world, &keys, &outs, &frame(8, 1)).await?;
        ensure!(
            out.broadcast.param_version == 4 && out.broadcast.mass == 2.0,
            "{out:?}; stderr:\n{}",
            node.stderr()
        );

        // Published sets: an invalid newer one is refused, an older one ignored, a
        // newer valid one applied.
        let bad = ParamSet::new(
            9,
            FluidParams {
                mass: 2.0,
                viscosity: -1.0,
                ..Default::default()
            },
            Guidance::None,
        );
        let key = keys.ccl_params();
        world.put(&key, encode(&bad)).await.map_err(z)?;
        let old = ParamSet::new(3, FluidParams::default(), Guidance::None);
        world.put(&key, encode(&old)).await.map_err(z)?;
        let out = exchange(&world, &keys, &outs, &frame(8, 2)).await?;
        ensure!(out.broadcast.param_version == 4, "{out:?}");
        let newer = ParamSet::new(
            5,
            FluidParams {
                mass: 3.0,
                ..Default::default()
            },
            Guidance::None,
        );
        world.put(&key, encode(&newer)).await.map_err(z)?;
        let mut tick = 3;
        let deadline = Instant::now() + WAIT;
        loop {
            let out = exchange(&world, &keys, &outs, &frame(8, tick)).await?;
            if out.broadcast.param_version == 5 {
                ensure!(out.broadcast.mass == 3.0, "{out:?}");
                break;
            }
            ensure!(Instant::now() < deadline, "v5 never applied");
            tick += 1;
            sleep(Duration::from_millis(50)).await;
        }
        drop(node);
        world.close().await.map_err(z)?;
        Ok(())
    })
    .await
    .map_err(|_| anyhow!("test over its {TEST_BUDGET:?} budget"))?
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn node_rejoins_a_restarted_world() -> Result<()> {
    timeout(TEST_BUDGET, async {
        let run = unique("restart");
        let keys = Keys::new(&run)?;
        let (world, endpoint) = fake_world(&run).await?;
        let outs = world
            .declare_subscriber(keys.robot_out(2))
            .await
            .map_err(z)?;
        let node = spawn_node(2, &run, &endpoint, &[])?;
        await_hello(&world, &keys, &node, 2).await?;
        exchange(&world, &keys, &outs, &frame(2, 10)).await?;
        drop(outs);
        world.close().await.map_err(z)?;

        // A new world on the same endpoint: the client session reconnects by itself, and
        // the node, without frames for 2 s, says Hello again and follows ticks from 0.
        let args = BusArgs {
            run: run.clone(),
            listen: vec![endpoint.clone()],
            ..Default::default()
        };
        let world = open_session(&args, Role::Hub).await?;
        let outs = world
            .declare_subscriber(keys.robot_out(2))
            .await
            .map_err(z)?;
        let hellos = world
            .declare_subscriber(keys.robot_hello(2))
            .await
            .map_err(z)?;
        timeout(Duration::from_secs(15), hellos.recv_async())
            .await
            .map_err(|_| anyhow!("no Hello to the new world; stderr:\n{}", node.stderr()))?
            .map_err(z)?;
        let out = exchange(&world, &keys, &outs, &frame(2, 0)).await?;
        ensure!(out.tick == 0, "{out:?}");
        drop(node);
        world.close().await.map_err(z)?;
        Ok(())
    })
    .await
    .map_err(|_| anyhow!("test over its {TEST_BUDGET:?} budget"))?
}

/// A TCP relay between nodes and the hub. [`Relay::swallow_next`] makes the next link
/// one the hub never reads: it passes the node's two handshake batches (zenoh's InitSyn
/// and OpenSyn; a batch on TCP is a little-endian u16 length and that many bytes) and
/// drops everything the node sends after them, while everything the hub sends still
/// arrives. That is what a hub leaves behind when its `accept_timeout` cancels a
/// handshake after its OpenAck went out (`robot_node::reach`).
struct Relay {
    port: u16,
    state: Arc<RelayState>,
}

#[derive(Default)]
struct RelayState {
    links: AtomicU32,
    swallow_next: AtomicBool,
    swallowed: AtomicU64,
    open: Mutex<Vec<TcpStream>>,
    stop: AtomicBool,
}

impl Relay {
    fn start(hub_port: u16) -> Result<Relay> {
        let listener = TcpListener::bind("127.0.0.1:0")?;
        listener.set_nonblocking(true)?;
        let port = listener.local_addr()?.port();
        let state = Arc::new(RelayState::default());
        let s = state.clone();
        std::thread::spawn(move || {
            while !s.stop.load(Ordering::Relaxed) {
                let Ok((node, _)) = listener.accept() else {
                    std::thread::sleep(Duration::from_millis(10));
                    continue;
                };
                let Ok(hub) = TcpStream::connect(("127.0.0.1", hub_port)) else {
                    continue;
                };
                let _ = node.set_nonblocking(false);
                s.links.fetch_add(1, Ordering::Relaxed);
                let swallow = s.swallow_next.swap(false, Ordering::Relaxed);
                let (Ok(n2), Ok(h2), Ok(n3), Ok(h3)) = (
                    node.try_clone(),
                    hub.try_clone(),
                    node.try_clone(),
                    hub.try_clone(),
                ) else {
                    continue;
                };
                s.open.lock().expect("relay lock").extend([n3, h3]);
                let up = s.clone();
                std::thread::spawn(move || {
                    let _ = relay_up(node, hub, swallow, &up.swallowed);
                });
                std::thread::spawn(move || {
                    let (mut from, mut to) = (h2, n2);
                    let _ = std::io::copy(&mut from, &mut to);
                    let _ = from.shutdown(Shutdown::Both);
                    let _ = to.shutdown(Shutdown::Both);
                });
            }
        });
        Ok(Relay { port, state })
    }

    fn endpoint(&self) -> String {
        format!("tcp/127.0.0.1:{}", self.port)
    }

    fn swallow_next(&self) {
        self.state.swallow_next.store(true, Ordering::Relaxed);
    }

    /// Close every link open now, on both sides.
    fn cut(&self) {
        for s in self.state.open.lock().expect("relay lock").drain(..) {
            let _ = s.shutdown(Shutdown::Both);
        }
    }

    fn links(&self) -> u32 {
        self.state.links.load(Ordering::Relaxed)
    }

    fn swallowed(&self) -> u64 {
        self.state.swallowed.load(Ordering::Relaxed)
    }
}

impl Drop for Relay {
    fn drop(&mut self) {
        self.state.stop.store(true, Ordering::Relaxed);
        self.cut();
    }
}

/// Node to hub: everything, or with `swallow` the first two batches and then nothing.
fn relay_up(
    mut node: TcpStream,
    mut hub: TcpStream,
    swallow: bool,
    swallowed: &AtomicU64,
) -> std::io::Result<()> {
    let result = (|| {
        if !swallow {
            return std::io::copy(&mut node, &mut hub).map(drop);
        }
        for _ in 0..2 {
            let mut len = [0u8; 2];
            node.read_exact(&mut len)?;
            let mut batch = vec![0u8; u16::from_le_bytes(len) as usize];
            node.read_exact(&mut batch)?;
            hub.write_all(&len)?;
            hub.write_all(&batch)?;
        }
        let mut buf = [0u8; 4096];
        loop {
            match node.read(&mut buf)? {
                0 => return Ok(()),
                n => swallowed.fetch_add(n as u64, Ordering::Relaxed),
            };
        }
    })();
    let _ = node.shutdown(Shutdown::Both);
    let _ = hub.shutdown(Shutdown::Both);
    result
}

/// How often `needle` occurs in `text`.
fn count(text: &str, needle: &str) -> usize {
    text.matches(needle).count()
}

/// A zenoh config whose lease (what the hub waits for a keep-alive) outlasts a test, so
/// the hub does not close a swallowed link by itself: the directory (removed on drop,
/// a failing test's too) and the file's path.
fn long_lease() -> Result<(tempfile::TempDir, String)> {
    let dir = tempfile::tempdir()?;
    let config = dir.path().join("lease.json5");
    std::fs::write(
        &config,
        "{ transport: { link: { tx: { lease: 300000 } } } }",
    )?;
    let arg = config.display().to_string();
    Ok((dir, arg))
}

/// A control on a link the hub reads, left as long without proof of it: its question
/// was answered, and it never gave up its session.
fn control_kept_its_session(control: &Child) -> Result<()> {
    let log = control.stderr();
    ensure!(
        count(&log, "the hub answered: it hears this robot") >= 1,
        "the control's question was never answered:\n{log}"
    );
    ensure!(
        count(&log, "did not answer") == 0 && count(&log, "opening a new session") == 0,
        "{log}"
    );
    Ok(())
}

/// Whether the hub holds robot `id`'s liveliness token, asked from the hub's side.
async fn hub_holds_token(world: &Session, keys: &Keys, id: u32) -> Result<bool> {
    let replies = world
        .liveliness()
        .get(keys.robot_alive(id))
        .timeout(Duration::from_secs(2))
        .await
        .map_err(z)?;
    let mut held = false;
    while let Ok(reply) = replies.recv_async().await {
        held |= reply.result().is_ok();
    }
    Ok(held)
}

/// A hub that stops reading a node's link after the handshake (its keep-alives still
/// coming, so zenoh keeps the link): the node, announcing into nothing, asks whether the
/// hub hears it, gets no answer twice, opens a new session in the same process and is
/// heard again. Beside it, a node on a link the hub reads, announcing as long without a
/// frame, has its questions answered and keeps its session.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn node_opens_a_new_session_when_the_hub_stops_reading_it() -> Result<()> {
    timeout(Duration::from_secs(300), async {
        let run = unique("unheard");
        let keys = Keys::new(&run)?;
        let (world, endpoint) = fake_world(&run).await?;
        let hub_port: u16 = endpoint.rsplit(':').next().unwrap_or_default().parse()?;
        let relay = Relay::start(hub_port)?;
        let (_config_dir, config_arg) = long_lease()?;
        let outs = world
            .declare_subscriber(keys.robot_out(3))
            .await
            .map_err(z)?;
        let hellos = world
            .declare_subscriber(keys.robot_hello(3))
            .await
            .map_err(z)?;
        let mut node = spawn_node(3, &run, &relay.endpoint(), &["--zenoh-config", &config_arg])?;
        let control = spawn_node_logging(4, &run, &endpoint, &[], "info,robot_node=debug")?;
        timeout(WAIT, hellos.recv_async())
            .await
            .map_err(|_| anyhow!("no Hello through the relay; stderr:\n{}", node.stderr()))?
            .map_err(z)?;
        exchange(&world, &keys, &outs, &frame(3, 5)).await?;

        // Running now, the node says no Hello for 2 s; those it said before its first
        // frame (at a lower priority than the answer, so maybe behind it) are left out of
        // the count below.
        sleep(Duration::from_millis(500)).await;
        while let Ok(Some(_)) = hellos.try_recv() {}
        // The link the node opens again after this cut carries its handshake only.
        relay.swallow_next();
        relay.cut();
        let cut = Instant::now();
        // Hellos over the swallowed link: those the world got before the relay opened the
        // new session's link. The link count is read after each drain, so a Hello of the
        // new session (sent at once, maybe before its log line is seen here) is not
        // among them.
        let mut unheard_hellos = 0;
        let reopened = loop {
            if relay.links() < 3 {
                let mut drained = 0;
                while let Ok(Some(_)) = hellos.try_recv() {
                    drained += 1;
                }
                if relay.links() < 3 {
                    unheard_hellos += drained;
                }
            }
            if count(&node.stderr(), "opening a new session") > 0 {
                break cut.elapsed();
            }
            ensure!(
                cut.elapsed() < Duration::from_secs(180),
                "no new session 180 s after the hub stopped reading; stderr:\n{}",
                node.stderr()
            );
            ensure!(
                node.child.try_wait()?.is_none(),
                "robot-node exited:\n{}",
                node.stderr()
            );
            sleep(Duration::from_millis(100)).await;
        };
        // Over the swallowed link nothing arrived, though the node announced all along.
        let swallowed = relay.swallowed();
        println!(
            "new session {reopened:.1?} after the cut; {swallowed} bytes the hub never read; \
             {unheard_hellos} Hellos came through before it"
        );
        ensure!(
            swallowed > 0,
            "the node sent nothing over the swallowed link"
        );
        ensure!(
            unheard_hellos == 0,
            "{unheard_hellos} Hellos crossed a link the hub does not read"
        );
        // The first question waits `REACH_EVERY` of announcing; two waits for an answer follow.
        let floor = robot_node::reach::REACH_EVERY;
        ensure!(
            reopened >= floor,
            "a new session {reopened:?} after the cut, before {floor:?}"
        );

        // Heard again: a Hello, and a frame from tick 0 answered (ticks follow afresh).
        timeout(WAIT, hellos.recv_async())
            .await
            .map_err(|_| anyhow!("no Hello after the new session; stderr:\n{}", node.stderr()))?
            .map_err(z)?;
        exchange(&world, &keys, &outs, &frame(3, 0)).await?;
        ensure!(node.child.try_wait()?.is_none(), "the same process goes on");
        ensure!(
            relay.links() == 3,
            "links through the relay: {}",
            relay.links()
        );
        let log = node.stderr();
        ensure!(
            count(&log, "did not answer whether it hears")
                == robot_node::reach::REACH_MISSES as usize
                && count(&log, "opening a new session") == 1,
            "{log}"
        );

        // The control announced all this while without a frame: answered, and unmoved.
        control_kept_its_session(&control)?;
        drop((node, control));
        world.close().await.map_err(z)?;
        Ok(())
    })
    .await
    .map_err(|_| anyhow!("test over its budget"))?
}

/// The same for a field robot (`--ros2`), whose odometry and scan never come here: while
/// it waits for them it asks whether the hub hears it. Over a link the hub does not read
/// (its token and subscriptions unknown to the hub) it gets no answer twice, opens a new
/// session in the same process, and is heard again: the hub holds its token, and a stop
/// sent to it makes it leave. Beside it, a field robot on a link the hub reads, waiting
/// as long, has its questions answered and keeps its session.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn field_robot_opens_a_new_session_when_the_hub_stops_reading_it() -> Result<()> {
    timeout(Duration::from_secs(300), async {
        let run = unique("field-unheard");
        let keys = Keys::new(&run)?;
        let (world, endpoint) = fake_world(&run).await?;
        let hub_port: u16 = endpoint.rsplit(':').next().unwrap_or_default().parse()?;
        let relay = Relay::start(hub_port)?;
        let (_config_dir, config_arg) = long_lease()?;
        let field = [
            "--ros2",
            "--namespace",
            "/base_3",
            "--zenoh-config",
            &config_arg,
        ];
        let mut node = spawn_robot(3, &run, &relay.endpoint(), &field, "info")?;
        let control = spawn_robot(
            4,
            &run,
            &endpoint,
            &["--ros2", "--namespace", "/base_4"],
            "info,robot_node=debug",
        )?;
        let deadline = Instant::now() + WAIT;
        while !hub_holds_token(&world, &keys, 3).await? {
            ensure!(
                Instant::now() < deadline,
                "the field robot's token never reached the hub; stderr:\n{}",
                node.stderr()
            );
            sleep(Duration::from_millis(100)).await;
        }
        let started = Instant::now();

        // The link the robot opens again after this cut carries its handshake only.
        relay.swallow_next();
        relay.cut();
        let cut = Instant::now();
        let mut held_while_unheard = None;
        let reopened = loop {
            let log = node.stderr();
            if count(&log, "opening a new session") > 0 {
                break cut.elapsed();
            }
            // Reconnected over the swallowed link, the robot's token is not the hub's.
            if held_while_unheard.is_none()
                && relay.links() == 2
                && cut.elapsed() > Duration::from_secs(10)
            {
                held_while_unheard = Some(hub_holds_token(&world, &keys, 3).await?);
            }
            ensure!(
                cut.elapsed() < Duration::from_secs(180),
                "no new session 180 s after the hub stopped reading; stderr:\n{log}"
            );
            ensure!(
                node.child.try_wait()?.is_none(),
                "robot-node exited:\n{log}"
            );
            sleep(Duration::from_millis(100)).await;
        };
        println!("field robot: new session {reopened:.1?} after the cut");
        ensure!(
            relay.swallowed() > 0,
            "the robot sent nothing over the swallowed link"
        );
        ensure!(
            held_while_unheard == Some(false),
            "the hub's view of the token over the swallowed link: {held_while_unheard:?}"
        );
        // The first question comes `REACH_EVERY` after the inputs went missing (at start).
        let floor = robot_node::reach::REACH_EVERY;
        ensure!(
            started.elapsed() >= floor,
            "a new session {:?} after start, before {floor:?}",
            started.elapsed()
        );

        // Heard again: the token, then a stop that makes it leave.
        let deadline = Instant::now() + WAIT;
        while !hub_holds_token(&world, &keys, 3).await? {
            ensure!(
                Instant::now() < deadline,
                "the new session's token never reached the hub; stderr:\n{}",
                node.stderr()
            );
            sleep(Duration::from_millis(100)).await;
        }
        ensure!(
            relay.links() == 3,
            "links through the relay: {}",
            relay.links()
        );
        world
            .put(keys.robot_stop(3), encode(&Stop::new(3, "test over")))
            .await
            .map_err(z)?;
        let status = node.wait_exit(WAIT).await?;
        let log = node.stderr();
        ensure!(status.success(), "{status}:\n{log}");
        ensure!(
            count(&log, "did not answer whether it hears")
                == robot_node::reach::REACH_MISSES as usize
                && count(&log, "opening a new session") == 1
                && count(&log, "told to stop: test over") == 1,
            "{log}"
        );

        // The control waited as long without inputs: answered, and unmoved.
        control_kept_its_session(&control)?;
        drop((node, control));
        world.close().await.map_err(z)?;
        Ok(())
    })
    .await
    .map_err(|_| anyhow!("test over its budget"))?
}

/// Threads of one process, from /proc/PID/stat.
fn threads_of(pid: u32) -> Result<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat"))?;
    // Fields after the command name, which is in parentheses and may hold spaces.
    let rest = stat
        .rsplit_once(')')
        .map(|(_, r)| r)
        .ok_or_else(|| anyhow!("bad stat"))?;
    // state is field 3 → [0]; num_threads is field 20 → [17].
    let f: Vec<&str> = rest.split_whitespace().collect();
    Ok(f.get(17).ok_or_else(|| anyhow!("short stat"))?.parse()?)
}

/// Threads a robot-node may run: main, its one tokio worker, zenoh's one receive and one
/// app worker (`robot_node::ZENOH_RUNTIME`), and the few helper threads tokio and zenoh
/// start besides. zenoh's default runtime alone (one worker per core and more per
/// pool) would pass it on a large machine only by luck.
const NODE_THREADS: u64 = 12;

/// Many nodes against one world, driven in lockstep: each answers every frame exactly
/// once, for its own id and tick, and none runs more than NODE_THREADS threads. CPU per
/// node is a speed figure and is measured by `swarm-launch bench` (its `realtime` row),
/// not asserted here. `NODES=N` sets the count (10 by default).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn many_nodes_answer_every_frame_once_on_few_threads() -> Result<()> {
    let n: u32 = std::env::var("NODES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(10);
    const TICKS: u64 = 40;
    timeout(4 * TEST_BUDGET, async {
        let run = unique("load");
        let keys = Keys::new(&run)?;
        let (world, endpoint) = fake_world(&run).await?;
        let outs = world.declare_subscriber(keys.all_out()).await.map_err(z)?;
        let nodes = (0..n)
            .map(|id| spawn_node(id, &run, &endpoint, &[]))
            .collect::<Result<Vec<_>>>()?;
        // One node at a time, until its subscription is live: the first answer is its.
        for id in 0..n {
            let out = exchange(&world, &keys, &outs, &frame(id, 1)).await?;
            ensure!(out.id == id, "robot {} answered robot {id}'s frame", out.id);
        }
        let mut threads = 0;
        for tick in 2..2 + TICKS {
            for id in 0..n {
                world
                    .put(keys.robot_frame(id), encode(&frame(id, tick)))
                    .await
                    .map_err(z)?;
            }
            let mut answered = vec![false; n as usize];
            let deadline = Instant::now() + WAIT;
            while answered.iter().any(|a| !a) {
                let left = deadline.saturating_duration_since(Instant::now());
                let s = timeout(left, outs.recv_async())
                    .await
                    .map_err(|_| {
                        let missing: Vec<usize> = (0..answered.len()).filter(|&i| !answered[i]).collect();
                        anyhow!("tick {tick}: no answer from robots {missing:?} within {WAIT:?}")
                    })?
                    .map_err(z)?;
                let out = decode::<RobotOutput>(&s.payload().to_bytes())?;
                ensure!(
                    out.tick == tick,
                    "robot {} answered tick {} during tick {tick}",
                    out.id,
                    out.tick
                );
                let seen = answered
                    .get_mut(out.id as usize)
                    .ok_or_else(|| anyhow!("an answer from robot {}, not started", out.id))?;
                ensure!(!*seen, "robot {} answered tick {tick} twice", out.id);
                *seen = true;
            }
            if tick == 1 + TICKS / 2 {
                for node in &nodes {
                    threads = threads.max(threads_of(node.child.id())?);
                }
            }
        }
        // Nothing more: each frame had its one answer.
        sleep(Duration::from_millis(300)).await;
        if let Ok(Some(s)) = outs.try_recv() {
            let out = decode::<RobotOutput>(&s.payload().to_bytes())?;
            bail!("an extra answer: robot {} tick {}", out.id, out.tick);
        }
        for node in &nodes {
            threads = threads.max(threads_of(node.child.id())?);
        }
        println!("{n} nodes, {TICKS} lockstep ticks: every frame answered once; at most {threads} threads per node");
        ensure!(
            threads <= NODE_THREADS,
            "a robot-node runs {threads} threads, more than {NODE_THREADS}"
        );
        drop(nodes);
        world.close().await.map_err(z)?;
        Ok(())
    })
    .await
    .map_err(|_| anyhow!("test over its {:?} budget", 4 * TEST_BUDGET))?
}
