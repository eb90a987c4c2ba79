//! Fanuc loopback figures: CART_MOVE request → CART_MOVE_REPLY round trip over TCP on 127.0.0.1 and
//! over a pty (p50/p99), and simple_message decode throughput (msgs/s).
//!
//! Run: `cargo bench -p palpate-mock-hw --bench fanuc_loopback`.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use adapters::fanuc::client::FanucClient;
use adapters::fanuc::envelope::Envelope;
use adapters::fanuc::link::{Event, LinkConfig};
use adapters::fanuc::wire::{
    Body, CartMove, CartState, Decoder, Frame, Heartbeat, Pose, RobotStatus, Termination,
};
use palpate_mock_hw::robot::{FaultKnobs, RobotConfig, RobotServer, spawn_pty, spawn_tcp};

const MOVES: usize = 400;

fn fast_robot() -> RobotConfig {
    RobotConfig {
        latency_ms: 0,
        fine_settle_ms: 0,
        accel_mm_s2: 1.0e6,
        speed_limit_mm_s: 1.0e4,
        envelope: Envelope {
            speed_max_mm_s: 1.0e4,
            ..Envelope::default()
        },
        ..RobotConfig::default()
    }
}

fn fast_link() -> LinkConfig {
    LinkConfig {
        envelope: Envelope {
            speed_max_mm_s: 1.0e4,
            ..Envelope::default()
        },
        ..LinkConfig::new(Envelope::default())
    }
}

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    let last = sorted.len().saturating_sub(1);
    let index = ((last as f64) * p).round() as usize;
    sorted.get(index.min(last)).copied().unwrap_or_default()
}

async fn round_trips(server: &RobotServer, client: &mut FanucClient) -> Vec<Duration> {
    client.arm().await.expect("arm");
    loop {
        if let Some(Event::Armed) = client.next_event().await {
            break;
        }
    }
    let home = RobotConfig::default().home;
    let mut samples = Vec::with_capacity(MOVES);
    let mut i = 0_usize;
    let mut attempts = 0_usize;
    while samples.len() < MOVES && attempts < MOVES * 20 {
        attempts += 1;
        let mut target = home;
        target.x_mm += if i.is_multiple_of(2) { 0.5 } else { 0.0 };
        let start = Instant::now();
        let Ok(seq) = client.send_move(target, 1000.0, Termination::Fine).await else {
            tokio::task::yield_now().await;
            tokio::time::sleep(Duration::from_millis(1)).await;
            continue;
        };
        i += 1;
        let mut accepted = None;
        loop {
            match client.next_event().await {
                Some(Event::MoveAccepted { seq: s }) if s == seq => {
                    accepted = Some(start.elapsed())
                }
                Some(Event::MoveDone { seq: s, .. }) if s == seq => break,
                Some(Event::Latched(f)) => panic!("latched: {f}"),
                Some(_) => {}
                None => panic!("client ended"),
            }
        }
        if let Some(rtt) = accepted {
            samples.push(rtt);
        }
    }
    assert!(server.snapshot().moves_completed >= MOVES as u64);
    samples.sort();
    samples
}

fn print_rtt(label: &str, samples: &[Duration]) {
    println!(
        "fanuc {label} move request->reply round trip: n={} p50={:.1} us p99={:.1} us max={:.1} us",
        samples.len(),
        percentile(samples, 0.50).as_secs_f64() * 1e6,
        percentile(samples, 0.99).as_secs_f64() * 1e6,
        samples.last().copied().unwrap_or_default().as_secs_f64() * 1e6,
    );
}

fn decode_throughput() {
    let pose = Pose::new(400.0, 1.0, 50.0, 180.0, 0.0, 0.0);
    let frames = [
        Frame::topic(Body::Status(RobotStatus {
            drives_powered: adapters::fanuc::wire::TriState::True,
            e_stopped: adapters::fanuc::wire::TriState::False,
            error_code: 0,
            in_error: adapters::fanuc::wire::TriState::False,
            in_motion: adapters::fanuc::wire::TriState::True,
            mode: adapters::fanuc::wire::RobotMode::Auto,
            motion_possible: adapters::fanuc::wire::TriState::True,
        })),
        Frame::topic(Body::CartState(CartState {
            seq: 1,
            pose,
            in_motion: true,
            done_seq: 3,
        })),
        Frame::topic(Body::Heartbeat(Heartbeat { seq: 1, time_ms: 2 })),
        Frame::request(Body::CartMove(CartMove {
            seq: 4,
            target: pose,
            speed_mm_s: 10.0,
            termination: Termination::Fine,
            uframe: 8,
            utool: 8,
        })),
    ];
    let count = 400_000_usize;
    let mut stream = Vec::new();
    for i in 0..count {
        frames[i % frames.len()].encode_into(&mut stream);
    }
    for (label, chunk) in [("4096-byte chunks", 4096_usize), ("1-byte chunks", 1)] {
        let mut decoder = Decoder::new();
        let start = Instant::now();
        let mut decoded = 0_usize;
        for piece in stream.chunks(chunk) {
            decoder.feed(piece);
            while let Some(r) = decoder.poll() {
                if r.is_ok() {
                    decoded += 1;
                }
            }
        }
        let secs = start.elapsed().as_secs_f64();
        assert_eq!(decoded, count);
        println!(
            "fanuc decode throughput ({label}): {:.2} M msgs/s ({} msgs, {:.1} MB in {:.3} s)",
            decoded as f64 / secs / 1e6,
            decoded,
            stream.len() as f64 / 1e6,
            secs
        );
    }
}

fn main() {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    rt.block_on(async {
        let any = SocketAddr::from(([127, 0, 0, 1], 0));
        let (server, addrs) = spawn_tcp(fast_robot(), FaultKnobs::default(), any, any)
            .await
            .expect("bind");
        let mut client = FanucClient::connect_tcp(fast_link(), addrs.motion, addrs.state)
            .await
            .expect("connect");
        let samples = round_trips(&server, &mut client).await;
        print_rtt("TCP 127.0.0.1", &samples);
        client.shutdown().await;
        server.shutdown().await;

        let (server, line) = spawn_pty(fast_robot(), FaultKnobs::default()).expect("pty");
        let mut client = FanucClient::from_serial(fast_link(), line);
        let samples = round_trips(&server, &mut client).await;
        print_rtt("pty (serial framing)", &samples);
        client.shutdown().await;
        server.shutdown().await;
    });
    decode_throughput();
}
