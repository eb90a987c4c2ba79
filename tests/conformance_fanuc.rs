//! Fanuc conformance: connect, reconnect, move, reject (adapter and robot), stop, disconnect, over
//! the adapter's real TCP transport. Against the emulator by default; against the real robot when
//! `PALPATE_FANUC_ADDR` is set, with motion only under `PALPATE_CONFORMANCE_ARM=1` and inside the
//! envelope of `tests/conformance/mod.rs` (docs/real-cell.md, "Bench conformance before the first
//! palpation").

mod conformance;

use std::time::Duration;

use adapters::fanuc::envelope::{Envelope, EnvelopeError};
use adapters::fanuc::link::{Event, Fault, LinkConfig, MoveError};
use adapters::fanuc::transport::TransportError;
use adapters::fanuc::wire::{
    Body, CartMove, CartMoveReply, CartState, Decoder, Frame, JointTrajPt, Pose, RejectReason,
    ReplyCode, Reset, Termination,
};
use conformance::{
    AT_REST_MM, FanucUnderTest, MOVE_SPEED_MM_S, MOVE_STEP_MM, POSITION_TOL_MM, RAW_FAST_MM_S,
    RAW_UP_MM, STOP_MOVE_MM, STOP_SPEED_MM_S, WAIT, arm, bounded, next_event, offset,
    safe_envelope, safe_link, send_move, states_later, wait_snapshot, wait_state,
};
use mock_hw::robot::RobotConfig;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio::time::{Instant, timeout};

#[test]
fn target_variables_parse_with_clear_errors() {
    use conformance::{parse_arm, parse_fanuc_env, parse_netft_env};
    let robot = "192.168.1.10".parse::<std::net::IpAddr>().expect("ip");
    assert_eq!(
        parse_fanuc_env(Some("192.168.1.10"), None),
        Ok(Some(((robot, 11000).into(), (robot, 11002).into())))
    );
    assert_eq!(
        parse_fanuc_env(Some("192.168.1.10:12000"), Some("192.168.1.10:12002")),
        Ok(Some(((robot, 12000).into(), (robot, 12002).into())))
    );
    assert_eq!(parse_fanuc_env(None, None), Ok(None));
    let e = parse_fanuc_env(Some("robot.local:11000"), None).expect_err("a host name");
    assert!(
        e.contains("PALPATE_FANUC_ADDR") && e.contains("robot.local:11000"),
        "{e}"
    );
    let e = parse_fanuc_env(Some("192.168.1.10"), Some("192.168.1.10:x")).expect_err("bad port");
    assert!(
        e.contains("PALPATE_FANUC_STATE_ADDR") && e.contains("192.168.1.10:x"),
        "{e}"
    );
    let e = parse_fanuc_env(None, Some("192.168.1.10:11002")).expect_err("state alone");
    assert!(e.contains("PALPATE_FANUC_ADDR"), "{e}");
    let e = parse_fanuc_env(Some("192.168.1.10:0"), None).expect_err("port 0");
    assert!(e.contains("port 0"), "{e}");
    let netft = parse_netft_env(Some("192.168.1.1"), None, None)
        .expect("ip")
        .expect("named");
    assert_eq!(
        (netft.rdt_port, netft.tcp_port, netft.http_port),
        (49152, 49151, 80)
    );
    let netft = parse_netft_env(Some("192.168.1.1:50000"), Some("50001"), Some("8080"))
        .expect("ports")
        .expect("named");
    assert_eq!(
        (netft.rdt_port, netft.tcp_port, netft.http_port),
        (50000, 50001, 8080)
    );
    let e = parse_netft_env(Some("192.168.1.1"), Some("70000"), None).expect_err("port range");
    assert!(
        e.contains("PALPATE_NETFT_TCP_PORT") && e.contains("70000"),
        "{e}"
    );
    let e = parse_netft_env(Some("netft"), None, None).expect_err("not an ip");
    assert!(
        e.contains("PALPATE_NETFT_ADDR") && e.contains("netft"),
        "{e}"
    );
    assert_eq!(parse_arm("PALPATE_CONFORMANCE_ARM", None), Ok(false));
    assert_eq!(parse_arm("PALPATE_CONFORMANCE_ARM", Some("0")), Ok(false));
    assert_eq!(parse_arm("PALPATE_CONFORMANCE_ARM", Some("1")), Ok(true));
    let e = parse_arm("PALPATE_CONFORMANCE_ARM", Some("yes")).expect_err("not 0/1");
    assert!(
        e.contains("PALPATE_CONFORMANCE_ARM") && e.contains("yes"),
        "{e}"
    );
}

#[test]
fn the_safe_envelope_is_the_documented_box_above_the_start() {
    let start = Pose::new(412.0, -3.0, 60.0, 180.0, 0.0, 0.0);
    let env = safe_envelope(&start);
    // Up 5 mm and 2 mm sideways pass (in steps of at most 1.5 mm at 5 mm/s).
    assert_eq!(
        env.check(&start, &offset(&start, 0.0, 0.0, 1.5), 5.0),
        Ok(())
    );
    let top = offset(&start, 2.0, -2.0, 5.0);
    assert_eq!(
        env.check(&offset(&start, 1.5, -1.5, 4.5), &top, 5.0),
        Ok(())
    );
    // Anything below the start, beyond the box, longer or faster is refused.
    assert!(matches!(
        env.check(&start, &offset(&start, 0.0, 0.0, -0.01), 5.0),
        Err(EnvelopeError::OutsideBox { axis: "z", .. } | EnvelopeError::BelowFloor { .. })
    ));
    assert!(matches!(
        env.check(&top, &offset(&start, 2.0, -2.0, 5.1), 5.0),
        Err(EnvelopeError::OutsideBox { axis: "z", .. })
    ));
    assert!(matches!(
        env.check(&top, &offset(&start, 2.1, -2.0, 5.0), 5.0),
        Err(EnvelopeError::OutsideBox { axis: "x", .. })
    ));
    assert!(matches!(
        env.check(&start, &offset(&start, 0.0, 0.0, 1.6), 5.0),
        Err(EnvelopeError::StepTooLong { .. })
    ));
    assert!(matches!(
        env.check(&start, &offset(&start, 0.0, 0.0, 1.0), 5.1),
        Err(EnvelopeError::Speed { .. })
    ));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn connect_receives_fresh_status_state_and_heartbeats() {
    bounded("connect", async {
        let robot = FanucUnderTest::open(RobotConfig::default()).await;
        let mut c = robot.client(LinkConfig::new(Envelope::default())).await;
        let first = wait_snapshot(&mut c, "STATUS and CART_STATE", |s| {
            s.status.is_some() && s.state.is_some()
        })
        .await;
        println!(
            "first STATUS {:?}, CART_STATE {:?}",
            first.status, first.state
        );
        let t0 = Instant::now();
        let seq0 = first.state.map_or(0, |s| s.seq);
        // 40 states ≈ 1 s at 41 Hz: longer than the 500 ms peer timeout, so missing robot
        // heartbeats or a silent state port would have latched the link by now.
        let later = wait_state(&mut c, |st| st.seq.wrapping_sub(seq0) >= 40).await;
        let rate_hz = f64::from(later.seq.wrapping_sub(seq0)) / t0.elapsed().as_secs_f64();
        println!("CART_STATE rate {rate_hz:.1} Hz");
        assert!(
            (15.0..=150.0).contains(&rate_hz),
            "CART_STATE at {rate_hz:.1} Hz (R-J3iB: 27-42 Hz)"
        );
        let snap = c.snapshot();
        assert_eq!(snap.latched, None, "the link latched while idle: {snap:?}");
        assert!(later.pose.is_finite(), "{later:?}");
        let status = snap.status.expect("STATUS");
        if robot.is_emulator() {
            assert!(status.allows_motion(), "{status:?}");
            assert!(!later.in_motion);
        }
        // A PING is answered.
        c.ping().await.expect("ping");
        next_event(&mut c, "Pong", |e| *e == Event::Pong).await;
        c.shutdown().await;
        robot.close().await;
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reconnect_after_the_pc_disconnects() {
    bounded("reconnect", async {
        let robot = FanucUnderTest::open(RobotConfig::default()).await;
        for round in 0..3 {
            let mut c = robot.client(LinkConfig::new(Envelope::default())).await;
            let s0 = wait_state(&mut c, |_| true).await;
            let s1 = wait_state(&mut c, |st| st.seq.wrapping_sub(s0.seq) >= 5).await;
            assert!(s1.pose.is_finite(), "round {round}: {s1:?}");
            assert_eq!(c.snapshot().latched, None, "round {round}");
            c.shutdown().await;
        }
        if let Some(server) = &robot.server {
            let mut w = server.watch();
            let snap = timeout(WAIT, w.wait_for(|s| s.motion_accepts >= 3))
                .await
                .expect("three accepts in time")
                .expect("server alive");
            assert_eq!(snap.moves_accepted, 0);
        }
        robot.close().await;
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_dead_robot_latches_the_client_within_the_peer_bound() {
    bounded("disconnect", async {
        let robot = FanucUnderTest::open(RobotConfig::default()).await;
        if !robot.is_emulator() {
            println!(
                "disconnect: emulator only (pull the cable by hand: docs/real-cell.md §8, 12)"
            );
            return;
        }
        let mut c = robot.client(LinkConfig::new(Envelope::default())).await;
        arm(&mut c).await;
        let killed = Instant::now();
        robot.close().await;
        let (e, _) = next_event(&mut c, "a latch", |e| matches!(e, Event::Latched(_))).await;
        let found = killed.elapsed();
        assert!(
            matches!(
                e,
                Event::Latched(Fault::Disconnected { .. } | Fault::PeerSilent { .. })
            ),
            "{e:?}"
        );
        assert!(found <= Duration::from_millis(800), "found after {found:?}");
        let refused = c
            .send_move(Pose::default(), 1.0, Termination::Fine)
            .await
            .expect_err("no move after the robot died");
        assert!(
            matches!(
                refused,
                TransportError::Move(MoveError::Latched(_)) | TransportError::Closed
            ),
            "{refused}"
        );
        c.shutdown().await;
    })
    .await;
}

/// Waits until the robot is at rest at `target` (CART_STATE not in motion, within the tolerance,
/// `done_seq` at least `seq`).
async fn at_rest_at(
    c: &mut adapters::fanuc::client::FanucClient,
    target: Pose,
    seq: i32,
) -> CartState {
    wait_state(c, move |st| {
        !st.in_motion && st.done_seq >= seq && st.pose.distance_mm(&target) <= POSITION_TOL_MM
    })
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_small_relative_move_reaches_its_target() {
    bounded("move", async {
        let robot = FanucUnderTest::open(RobotConfig::default()).await;
        if !robot.may_move("move") {
            robot.close().await;
            return;
        }
        let start = robot.current_pose().await;
        let mut c = robot.client(safe_link(&start)).await;
        arm(&mut c).await;
        let s = MOVE_STEP_MM;
        // Up, up, sideways and back, down, down: every step 1 mm, back at the start.
        let path = [
            (0.0, 0.0, s),
            (0.0, 0.0, 2.0 * s),
            (s, 0.0, 2.0 * s),
            (0.0, 0.0, 2.0 * s),
            (0.0, 0.0, s),
            (0.0, 0.0, 0.0),
        ];
        let nominal = Duration::from_secs_f64(f64::from(s / MOVE_SPEED_MM_S));
        for (i, (dx, dy, dz)) in path.into_iter().enumerate() {
            let target = offset(&start, dx, dy, dz);
            let sent = Instant::now();
            let seq = send_move(&c, target, MOVE_SPEED_MM_S).await;
            let (done, before) = next_event(&mut c, "MoveDone", |e| {
                matches!(e, Event::MoveDone { seq: d, .. } if *d == seq)
                    || matches!(e, Event::Latched(_))
            })
            .await;
            assert!(
                matches!(done, Event::MoveDone { .. }),
                "move {i} to {target:?}: {done:?} (before: {before:?})"
            );
            let took = sent.elapsed();
            // Not faster than the commanded speed allows (less a little for the tolerance), and
            // done well within the link's motion timeout.
            assert!(
                took.mul_f64(1.25) >= nominal,
                "move {i} done after {took:?}, faster than {MOVE_SPEED_MM_S} mm/s"
            );
            let rest = at_rest_at(&mut c, target, seq).await;
            assert!(
                f64::from(rest.pose.z_mm) >= f64::from(start.z_mm) - POSITION_TOL_MM,
                "move {i}: below the start height: {rest:?}"
            );
            println!(
                "move {i}: seq {seq} to {target:?} in {took:?}, error {:.3} mm",
                rest.pose.distance_mm(&target)
            );
        }
        let snap = c.snapshot();
        assert_eq!(snap.latched, None, "{snap:?}");
        assert_eq!(snap.moves_in_flight, 0);
        if let Some(server) = &robot.server {
            let s = server.snapshot();
            assert_eq!(s.moves_completed, path.len() as u64);
            assert!(s.pose.distance_mm(&start) <= POSITION_TOL_MM, "{s:?}");
        }
        c.shutdown().await;
        robot.close().await;
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_adapter_refuses_moves_outside_its_envelope_without_sending() {
    bounded("reject (adapter)", async {
        let robot = FanucUnderTest::open(RobotConfig::default()).await;
        if !robot.may_move("reject (adapter)") {
            robot.close().await;
            return;
        }
        let start = robot.current_pose().await;
        let safe = safe_envelope(&start);
        // Each target is harmless (at most 0.5 mm up), so even a broken adapter that let it out
        // would stay inside the safe envelope; the envelope is set so that the adapter must refuse.
        let up = offset(&start, 0.0, 0.0, 0.5);
        let cases: [(&str, Envelope, Pose, f32); 5] = [
            (
                "floor",
                Envelope {
                    z_floor_mm: f64::from(start.z_mm) + 1.0,
                    ..safe
                },
                up,
                2.0,
            ),
            (
                "box",
                Envelope {
                    x_max_mm: f64::from(start.x_mm) + 0.25,
                    ..safe
                },
                offset(&start, 0.5, 0.0, 0.5),
                2.0,
            ),
            (
                "step",
                Envelope {
                    step_max_mm: 0.25,
                    ..safe
                },
                up,
                2.0,
            ),
            ("speed", safe, up, 50.0),
            (
                "non-finite",
                safe,
                Pose {
                    z_mm: f32::NAN,
                    ..up
                },
                2.0,
            ),
        ];
        for (name, envelope, target, speed) in cases {
            let mut c = robot.client(LinkConfig::new(envelope)).await;
            arm(&mut c).await;
            let before = wait_state(&mut c, |_| true).await;
            let refused = c
                .send_move(target, speed, Termination::Fine)
                .await
                .expect_err("the adapter must refuse");
            let TransportError::Move(MoveError::Envelope(err)) = refused else {
                panic!("{name}: refused for the wrong reason: {refused}");
            };
            let expected = match name {
                "floor" => matches!(err, EnvelopeError::BelowFloor { .. }),
                "box" => matches!(err, EnvelopeError::OutsideBox { axis: "x", .. }),
                "step" => matches!(err, EnvelopeError::StepTooLong { .. }),
                "speed" => matches!(err, EnvelopeError::Speed { .. }),
                _ => matches!(err, EnvelopeError::NonFinite { field: "z_mm" }),
            };
            assert!(expected, "{name}: {err}");
            // The snapshot is published after the driver's loop turn that refused the move.
            let snap = wait_snapshot(&mut c, "the latch", |s| s.latched.is_some()).await;
            assert_eq!(snap.latched, Some(Fault::Envelope(err)), "{name}: latches");
            assert_eq!(snap.moves_in_flight, 0, "{name}: nothing in flight");
            // The robot never saw it: over the next 10 states it does not move and completes
            // nothing new.
            let after = states_later(&mut c, 10).await;
            assert!(
                after.pose.distance_mm(&before.pose) <= AT_REST_MM && !after.in_motion,
                "{name}: the robot moved: {before:?} -> {after:?}"
            );
            assert_eq!(after.done_seq, before.done_seq, "{name}");
            c.shutdown().await;
        }
        if let Some(server) = &robot.server {
            assert_eq!(
                server.snapshot().moves_accepted,
                0,
                "a refused move reached the robot"
            );
        }
        robot.close().await;
    })
    .await;
}

/// A bare simple_message client on both robot ports: no adapter, no envelope.
struct RawRobot {
    motion: TcpStream,
    state: TcpStream,
    motion_rx: Decoder,
    state_rx: Decoder,
}

impl RawRobot {
    async fn connect(robot: &FanucUnderTest) -> Self {
        // A KAREL tag re-accepts ~100 ms after its previous client left: retry for a while.
        async fn connect_retrying(addr: std::net::SocketAddr) -> TcpStream {
            let deadline = Instant::now() + WAIT;
            loop {
                match TcpStream::connect(addr).await {
                    Ok(s) => return s,
                    Err(e) if Instant::now() < deadline => {
                        println!("connect to {addr}: {e}; retrying");
                        tokio::time::sleep(Duration::from_millis(50)).await;
                    }
                    Err(e) => panic!("cannot connect to {addr}: {e}"),
                }
            }
        }
        let motion = connect_retrying(robot.motion).await;
        let state = connect_retrying(robot.state).await;
        Self {
            motion,
            state,
            motion_rx: Decoder::new(),
            state_rx: Decoder::new(),
        }
    }

    async fn next_state(&mut self) -> CartState {
        let mut buf = [0_u8; 1024];
        let found = timeout(WAIT, async {
            loop {
                while let Some(f) = self.state_rx.poll() {
                    if let Ok(Frame {
                        body: Body::CartState(st),
                        ..
                    }) = f
                    {
                        return st;
                    }
                }
                let n = self.state.read(&mut buf).await.expect("state read");
                assert!(n > 0, "the state server closed");
                self.state_rx.feed(buf.get(..n).unwrap_or_default());
            }
        })
        .await;
        found.expect("a CART_STATE in time")
    }

    async fn request(&mut self, body: Body) {
        self.motion
            .write_all(&Frame::request(body).to_bytes())
            .await
            .expect("motion write");
    }

    /// The next reply on the motion port (heartbeats and other topics skipped).
    async fn reply(&mut self) -> Frame {
        let mut buf = [0_u8; 1024];
        let found = timeout(WAIT, async {
            loop {
                while let Some(f) = self.motion_rx.poll() {
                    match f {
                        Ok(f) if f.reply_code != ReplyCode::Unused => return f,
                        Ok(_) => {}
                        Err(e) => panic!("the robot sent a bad frame: {e}"),
                    }
                }
                let n = self.motion.read(&mut buf).await.expect("motion read");
                assert!(n > 0, "the motion server closed");
                self.motion_rx.feed(buf.get(..n).unwrap_or_default());
            }
        })
        .await;
        found.expect("a reply in time")
    }

    async fn reset(&mut self, seq: i32) {
        self.request(Body::Reset(Reset { seq, alarm_code: 0 }))
            .await;
        let f = self.reply().await;
        assert!(
            f.reply_code == ReplyCode::Success && matches!(f.body, Body::Reset(r) if r.seq == seq),
            "RESET refused: {f:?}"
        );
    }

    async fn cart_move(
        &mut self,
        seq: i32,
        target: Pose,
        speed_mm_s: f32,
    ) -> (ReplyCode, CartMoveReply) {
        self.request(Body::CartMove(CartMove {
            seq,
            target,
            speed_mm_s,
            termination: Termination::Fine,
            uframe: 8,
            utool: 8,
        }))
        .await;
        let f = self.reply().await;
        match f.body {
            Body::CartMoveReply(r) if r.seq == seq => (f.reply_code, r),
            other => panic!("expected CART_MOVE_REPLY {seq}, got {other:?}"),
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_robot_refuses_a_move_sent_past_the_adapter() {
    bounded("reject (robot)", async {
        // On the emulator the robot starts 1 mm above its floor, so that a 1.5 mm step down breaks
        // the floor rule and no other.
        let mut near_floor = RobotConfig::default();
        near_floor.home.z_mm = (near_floor.envelope.z_floor_mm + 1.0) as f32;
        let robot = FanucUnderTest::open(near_floor).await;
        if !robot.may_move("reject (robot)") {
            robot.close().await;
            return;
        }
        let mut raw = RawRobot::connect(&robot).await;
        let start = raw.next_state().await.pose;
        // A harmless target (0.5 mm up) at a speed outside (0, max]: 0 mm/s, then 1000 mm/s.
        let up = offset(&start, 0.0, 0.0, RAW_UP_MM);
        let mut seq = 0;
        for speed in [0.0, RAW_FAST_MM_S] {
            seq += 1;
            raw.reset(seq).await;
            let (code, reply) = raw.cart_move(seq, up, speed).await;
            if code == ReplyCode::Success {
                // Stop it at once before failing.
                raw.request(Body::JointTrajPt(JointTrajPt::stop())).await;
                panic!(
                    "the robot ACCEPTED a move at {speed} mm/s sent past the adapter: its speed check is missing; stopped it"
                );
            }
            assert_eq!(code, ReplyCode::Failure);
            assert_eq!(reply.reason, RejectReason::SpeedOutOfRange, "{speed} mm/s: {reply:?}");
        }
        if robot.is_emulator() {
            // Below the floor, past the adapter (emulator only: on the cell, checklist step 10).
            seq += 1;
            raw.reset(seq).await;
            let down = offset(&start, 0.0, 0.0, -1.5);
            let (code, reply) = raw.cart_move(seq, down, 2.0).await;
            assert_eq!(code, ReplyCode::Failure);
            assert_eq!(reply.reason, RejectReason::BelowFloor, "{reply:?}");
        }
        // It did not move (a state published 300 ms after the last refusal: the ones queued
        // before are read through first), and it stays refused (latched) until the next RESET.
        let refused_at = Instant::now();
        let mut later = raw.next_state().await;
        while refused_at.elapsed() < Duration::from_millis(300) {
            later = raw.next_state().await;
        }
        assert!(
            later.pose.distance_mm(&start) <= AT_REST_MM && !later.in_motion,
            "the robot moved: {start:?} -> {later:?}"
        );
        let (code, reply) = raw.cart_move(seq + 1, up, 2.0).await;
        assert_eq!(
            (code, reply.reason),
            (ReplyCode::Failure, RejectReason::Latched),
            "latched until RESET"
        );
        if let Some(server) = &robot.server {
            let s = server.snapshot();
            assert!(s.latched && s.moves_accepted == 0, "{s:?}");
            assert_eq!(s.pose, near_floor.home);
        }
        drop(raw);
        robot.close().await;
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stop_halts_a_move_midway() {
    bounded("stop", async {
        let robot = FanucUnderTest::open(RobotConfig::default()).await;
        if !robot.may_move("stop") {
            robot.close().await;
            return;
        }
        let start = robot.current_pose().await;
        let mut c = robot.client(safe_link(&start)).await;
        arm(&mut c).await;
        let target = offset(&start, 0.0, 0.0, STOP_MOVE_MM);
        let seq = send_move(&c, target, STOP_SPEED_MM_S).await;
        // Stop once the robot is visibly on its way (0.1 mm of a 1.5 s, 1.5 mm move).
        let moving = wait_state(&mut c, |st| {
            st.in_motion && f64::from(st.pose.z_mm - start.z_mm) >= 0.1
        })
        .await;
        c.stop().await.expect("stop");
        let (latched, before) =
            next_event(&mut c, "the stop latch", |e| matches!(e, Event::Latched(_))).await;
        assert_eq!(latched, Event::Latched(Fault::StopRequested));
        assert!(
            !before
                .iter()
                .any(|e| matches!(e, Event::MoveDone { seq: s, .. } if *s == seq)),
            "the move completed before the stop: {before:?}"
        );
        let halted = wait_state(&mut c, |st| !st.in_motion).await;
        let dz = f64::from(halted.pose.z_mm - start.z_mm);
        println!("stopped at {moving:?}; halted {dz:.3} mm above the start");
        assert!(
            dz <= f64::from(STOP_MOVE_MM) - 0.3,
            "halted {dz:.3} mm up: the move was not stopped midway"
        );
        assert!(halted.done_seq < seq, "the move counts as done: {halted:?}");
        // It stays where it halted.
        let after = states_later(&mut c, 10).await;
        assert!(
            after.pose.distance_mm(&halted.pose) <= AT_REST_MM && !after.in_motion,
            "still moving after the stop: {halted:?} -> {after:?}"
        );
        let refused = c
            .send_move(start, MOVE_SPEED_MM_S, Termination::Fine)
            .await
            .expect_err("latched after the stop");
        assert!(
            matches!(
                refused,
                TransportError::Move(MoveError::Latched(Fault::StopRequested))
            ),
            "{refused}"
        );
        if let Some(server) = &robot.server {
            assert_eq!(server.snapshot().moves_completed, 0);
        }
        // Re-arm and go back down to the start (a step of at most 1.5 mm, never below it).
        arm(&mut c).await;
        let back = send_move(&c, start, MOVE_SPEED_MM_S).await;
        let (done, _) = next_event(&mut c, "MoveDone", |e| {
            matches!(e, Event::MoveDone { seq: d, .. } if *d == back)
                || matches!(e, Event::Latched(_))
        })
        .await;
        assert!(matches!(done, Event::MoveDone { .. }), "{done:?}");
        at_rest_at(&mut c, start, back).await;
        c.shutdown().await;
        robot.close().await;
    })
    .await;
}
