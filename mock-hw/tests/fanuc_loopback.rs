//! The tokio adapter against the loopback robot over real TCP sockets (127.0.0.1, port 0) and over a
//! pseudo-terminal pair (serial).

use std::net::SocketAddr;
use std::time::Duration;

use adapters::fanuc::client::FanucClient;
use adapters::fanuc::envelope::Envelope;
use adapters::fanuc::link::{Event, Fault, LinkConfig};
use adapters::fanuc::wire::{
    Body, CartMove, Decoder, Frame, Pose, RejectReason, ReplyCode, Termination,
};
use palpate_mock_hw::robot::{
    FaultKnobs, RobotConfig, RobotServer, Trapezoid, spawn_pty, spawn_tcp,
};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::time::{Instant, timeout};

const LIMIT: Duration = Duration::from_secs(10);

fn any_port() -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], 0))
}

async fn tcp_pair(knobs: FaultKnobs) -> (RobotServer, FanucClient) {
    let (server, addrs) = spawn_tcp(RobotConfig::default(), knobs, any_port(), any_port())
        .await
        .expect("bind");
    let client = FanucClient::connect_tcp(
        LinkConfig::new(Envelope::default()),
        addrs.motion,
        addrs.state,
    )
    .await
    .expect("connect");
    (server, client)
}

async fn next_matching(client: &mut FanucClient, pred: impl Fn(&Event) -> bool) -> Event {
    timeout(LIMIT, async {
        loop {
            match client.next_event().await {
                Some(e) if pred(&e) => return e,
                Some(_) => {}
                None => panic!("client ended"),
            }
        }
    })
    .await
    .expect("event in time")
}

async fn arm(client: &mut FanucClient) {
    client.arm().await.expect("arm starts");
    next_matching(client, |e| *e == Event::Armed).await;
    // A STATUS that allows motion and a CART_STATE for the step check.
    timeout(
        LIMIT,
        client.wait_for(|s| s.state.is_some() && s.status.is_some_and(|st| st.allows_motion())),
    )
    .await
    .expect("status in time")
    .expect("client alive");
}

async fn send_with_retry(client: &FanucClient, target: Pose, speed_mm_s: f32) -> i32 {
    // A STATUS can be a few ms over the freshness bound on a busy machine: retry briefly.
    let deadline = Instant::now() + LIMIT;
    loop {
        match client
            .send_move(target, speed_mm_s, Termination::Fine)
            .await
        {
            Ok(seq) => return seq,
            Err(e) if Instant::now() < deadline && e.to_string().contains("stale") => {
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
            Err(e) => panic!("send_move: {e}"),
        }
    }
}

/// Run a sequence of moves and check convergence and timing.
async fn run_sequence(server: &RobotServer, client: &mut FanucClient) {
    arm(client).await;
    let config = RobotConfig::default();
    let mut target = config.home;
    let profile = Trapezoid::new(1.5, 10.0, config.accel_mm_s2);
    let nominal = Duration::from_millis(config.latency_ms + config.fine_settle_ms)
        + Duration::from_secs_f64(profile.duration_s);
    for i in 0..6 {
        if i % 2 == 0 {
            target.z_mm -= 1.5;
        } else {
            target.x_mm += 1.5;
        }
        let sent = Instant::now();
        let seq = send_with_retry(client, target, 10.0).await;
        next_matching(
            client,
            |e| matches!(e, Event::MoveDone { seq: s, .. } if *s == seq),
        )
        .await;
        let took = sent.elapsed();
        // Real time: not earlier than the model allows (less the repeatability path noise), not
        // absurdly later (scheduling on a shared machine).
        assert!(
            took + Duration::from_millis(10) >= nominal,
            "move {i} took {took:?} < nominal {nominal:?}"
        );
        assert!(
            took <= nominal + Duration::from_millis(750),
            "move {i} took {took:?} ≫ nominal {nominal:?}"
        );
        // The server publishes its snapshot after each model step; on a loaded machine the MoveDone
        // can overtake that publication, so wait (bounded) for a snapshot at rest on the target.
        let mut watcher = server.watch();
        let settled = timeout(
            Duration::from_secs(2),
            watcher.wait_for(|s| s.pose.distance_mm(&target) <= 0.08 + 1e-4),
        )
        .await;
        let pose = server.snapshot().pose;
        assert!(
            matches!(settled, Ok(Ok(_))),
            "true pose {pose:?} vs target {target:?}"
        );
    }
    // Reported position converges too.
    let snap = timeout(
        LIMIT,
        client.wait_for(|s| {
            s.state
                .is_some_and(|st| !st.in_motion && st.pose.distance_mm(&target) <= 0.0801)
        }),
    )
    .await
    .expect("state in time")
    .expect("alive");
    assert!(snap.latched.is_none(), "{:?}", snap.latched);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tcp_sequence_of_moves() {
    let (server, mut client) = tcp_pair(FaultKnobs::default()).await;
    run_sequence(&server, &mut client).await;
    assert_eq!(server.snapshot().moves_completed, 6);
    client.shutdown().await;
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pty_serial_sequence_of_moves() {
    let (server, line) = spawn_pty(RobotConfig::default(), FaultKnobs::default()).expect("pty");
    let mut client = FanucClient::from_serial(LinkConfig::new(Envelope::default()), line);
    run_sequence(&server, &mut client).await;
    assert_eq!(server.snapshot().moves_completed, 6);
    client.shutdown().await;
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tcp_split_segments_still_work() {
    let (server, mut client) = tcp_pair(FaultKnobs {
        seed: 4,
        segment_max_bytes: Some(5),
        ..FaultKnobs::default()
    })
    .await;
    run_sequence(&server, &mut client).await;
    client.shutdown().await;
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tcp_drop_connection_latches_disconnected() {
    let (server, mut client) = tcp_pair(FaultKnobs {
        drop_connection_at_ms: Some(300),
        ..FaultKnobs::default()
    })
    .await;
    let e = next_matching(&mut client, |e| matches!(e, Event::Latched(_))).await;
    assert!(
        matches!(e, Event::Latched(Fault::Disconnected { .. })),
        "{e:?}"
    );
    let refused = client
        .send_move(RobotConfig::default().home, 5.0, Termination::Fine)
        .await;
    assert!(refused.is_err());
    client.shutdown().await;
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tcp_dead_robot_found_within_bound() {
    let (server, mut client) = tcp_pair(FaultKnobs::default()).await;
    arm(&mut client).await;
    // Kill the robot task: its sockets close (silence alone is covered in fanuc_sim.rs).
    let frozen = Instant::now();
    server.shutdown().await;
    let e = next_matching(&mut client, |e| matches!(e, Event::Latched(_))).await;
    let found = frozen.elapsed();
    assert!(
        matches!(
            e,
            Event::Latched(Fault::PeerSilent { .. } | Fault::Disconnected { .. })
        ),
        "{e:?}"
    );
    assert!(
        found <= Duration::from_millis(800),
        "dead peer found after {found:?}"
    );
    client.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn raw_client_below_floor_is_refused_by_the_robot() {
    // No adapter: raw bytes straight onto the motion socket. The robot starts 1 mm above the floor,
    // so a 1.5 mm step down breaks the floor rule and no other.
    let mut near_floor = RobotConfig::default();
    near_floor.home.z_mm = (near_floor.envelope.z_floor_mm + 1.0) as f32;
    let (server, addrs) = spawn_tcp(near_floor, FaultKnobs::default(), any_port(), any_port())
        .await
        .expect("bind");
    let mut sock = tokio::net::TcpStream::connect(addrs.motion)
        .await
        .expect("connect");
    let mut target = near_floor.home;
    target.z_mm -= 1.5;
    let cmd = CartMove {
        seq: 1,
        target,
        speed_mm_s: 5.0,
        termination: Termination::Fine,
        uframe: 8,
        utool: 8,
    };
    sock.write_all(&Frame::request(Body::CartMove(cmd)).to_bytes())
        .await
        .expect("write");
    let mut d = Decoder::new();
    let mut buf = [0_u8; 512];
    let reply = timeout(LIMIT, async {
        loop {
            let n = sock.read(&mut buf).await.expect("read");
            assert!(n > 0, "closed");
            d.feed(&buf[..n]);
            while let Some(Ok(f)) = d.poll() {
                if let Body::CartMoveReply(r) = f.body {
                    return (f.reply_code, r);
                }
            }
        }
    })
    .await
    .expect("reply in time");
    assert_eq!(reply.0, ReplyCode::Failure);
    assert!(matches!(reply.1.reason, RejectReason::BelowFloor));
    tokio::time::sleep(Duration::from_millis(200)).await;
    let snap = server.snapshot();
    assert_eq!(snap.pose, near_floor.home);
    assert!(snap.latched && snap.moves_accepted == 0);
    server.shutdown().await;
}
