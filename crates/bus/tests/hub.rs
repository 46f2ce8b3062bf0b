//! Real sessions on loopback: members (client mode) reach each other only through the
//! hub (peer mode) — publications, liveliness and queries, which is what robot-nodes,
//! the CCL and world-sim rely on.

use std::time::Duration;

use anyhow::{anyhow, ensure, Result};
use fluidswarm_bus::{open_session, BusArgs, Role};
use tokio::time::timeout;

const WAIT: Duration = Duration::from_secs(10);

fn z(e: zenoh::Error) -> anyhow::Error {
    anyhow!("{e}")
}

/// A hub listening on `endpoint`.
async fn hub_at(endpoint: &str) -> Result<zenoh::Session> {
    open_session(
        &BusArgs {
            listen: vec![endpoint.to_string()],
            ..Default::default()
        },
        Role::Hub,
    )
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn members_talk_through_the_hub() -> Result<()> {
    timeout(Duration::from_secs(30), async {
        let port = std::net::TcpListener::bind("127.0.0.1:0")?
            .local_addr()?
            .port();
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let hub = hub_at(&endpoint).await?;
        let member = BusArgs {
            connect: vec![endpoint.clone()],
            ..Default::default()
        };
        let a = open_session(&member, Role::Member).await?;
        let b = open_session(&member, Role::Member).await?;

        let sub = a.declare_subscriber("bustest/x").await.map_err(z)?;
        let _token = a
            .liveliness()
            .declare_token("bustest/alive/a")
            .await
            .map_err(z)?;
        let _q = a
            .declare_queryable("bustest/q")
            .callback(|query| {
                let key = query.key_expr().clone();
                if let Err(e) = zenoh::Wait::wait(query.reply(key, "answer")) {
                    eprintln!("reply failed: {e}");
                }
            })
            .await
            .map_err(z)?;

        // Publication a ← hub ← b (repeat: a's declaration may still be in flight).
        let mut got = None;
        for _ in 0..50 {
            b.put("bustest/x", "hello").await.map_err(z)?;
            if let Ok(s) = timeout(Duration::from_millis(200), sub.recv_async()).await {
                got = Some(s.map_err(z)?);
                break;
            }
        }
        let got = got.ok_or_else(|| anyhow!("b's publication never reached a"))?;
        ensure!(&*got.payload().to_bytes() == b"hello");

        // Liveliness: b sees a's token (asked again while a's declaration may still be
        // on its way through the hub).
        let mut tokens = Vec::new();
        for _ in 0..50 {
            let replies = b
                .liveliness()
                .get("bustest/alive/*")
                .timeout(Duration::from_millis(500))
                .await
                .map_err(z)?;
            while let Ok(r) = timeout(WAIT, replies.recv_async()).await? {
                if let Ok(s) = r.result() {
                    tokens.push(s.key_expr().to_string());
                }
            }
            if !tokens.is_empty() {
                break;
            }
        }
        ensure!(tokens == ["bustest/alive/a"], "{tokens:?}");

        // Query: b's get answered by a's queryable (again, until the queryable's
        // declaration has reached b).
        let mut answers = Vec::new();
        for _ in 0..50 {
            let replies = b
                .get("bustest/q")
                .timeout(Duration::from_millis(500))
                .await
                .map_err(z)?;
            while let Ok(r) = timeout(WAIT, replies.recv_async()).await? {
                if let Ok(s) = r.result() {
                    answers.push(s.payload().to_bytes().to_vec());
                }
            }
            if !answers.is_empty() {
                break;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        ensure!(answers == [b"answer".to_vec()], "{answers:?}");

        for s in [a, b, hub] {
            s.close().await.map_err(z)?;
        }
        Ok(())
    })
    .await
    .map_err(|_| anyhow!("over the 30 s budget"))?
}

/// A member whose hub is not listening yet: with a start-up budget it keeps trying and
/// joins once the hub comes; with none (zenoh's client default) the same start fails.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_member_with_a_start_budget_waits_for_a_hub_that_comes_late() -> Result<()> {
    timeout(Duration::from_secs(60), async {
        let port = std::net::TcpListener::bind("127.0.0.1:0")?
            .local_addr()?
            .port();
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let member = BusArgs {
            connect: vec![endpoint.clone()],
            ..Default::default()
        };
        let open_member = |budget: Duration| {
            let member = member.clone();
            async move {
                let mut config = fluidswarm_bus::session_config(&member, Role::Member)?;
                fluidswarm_bus::start_budget(&mut config, budget)?;
                fluidswarm_bus::open_configured(&member, config).await
            }
        };

        // The control: no budget, no hub: refused at once.
        let started = std::time::Instant::now();
        ensure!(
            open_member(Duration::ZERO).await.is_err(),
            "a member joined a hub that is not there"
        );
        ensure!(started.elapsed() < Duration::from_secs(5));

        // A budget, and the hub comes 1.5 s after the member started trying.
        let early = tokio::spawn(open_member(Duration::from_secs(20)));
        tokio::time::sleep(Duration::from_millis(1500)).await;
        ensure!(
            !early.is_finished(),
            "the member gave up before the hub came"
        );
        let hub = hub_at(&endpoint).await?;
        let member = timeout(Duration::from_secs(15), early)
            .await
            .map_err(|_| anyhow!("the member did not join within 15 s of the hub"))??;
        let member = member?;
        // Joined for real: the hub sees its publication.
        let sub = hub.declare_subscriber("bustest/late").await.map_err(z)?;
        let mut got = false;
        for _ in 0..50 {
            member.put("bustest/late", "here").await.map_err(z)?;
            if timeout(Duration::from_millis(200), sub.recv_async())
                .await
                .is_ok()
            {
                got = true;
                break;
            }
        }
        ensure!(got, "the late member's publication never reached the hub");

        // A budget spent against a hub that is gone again: the open fails, after it.
        let port2 = std::net::TcpListener::bind("127.0.0.1:0")?
            .local_addr()?
            .port();
        let lonely = BusArgs {
            connect: vec![format!("tcp/127.0.0.1:{port2}")],
            ..Default::default()
        };
        let mut config = fluidswarm_bus::session_config(&lonely, Role::Member)?;
        fluidswarm_bus::start_budget(&mut config, Duration::from_secs(2))?;
        let started = std::time::Instant::now();
        ensure!(fluidswarm_bus::open_configured(&lonely, config)
            .await
            .is_err());
        let spent = started.elapsed();
        ensure!(
            spent >= Duration::from_millis(1900) && spent < Duration::from_secs(10),
            "the budget of 2 s was spent in {spent:?}"
        );

        for s in [member, hub] {
            s.close().await.map_err(z)?;
        }
        Ok(())
    })
    .await
    .map_err(|_| anyhow!("over the 60 s budget"))?
}
