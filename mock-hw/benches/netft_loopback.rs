//! Net F/T loopback benchmark: sustained lossless ingest (records/s) of the adapter flooded by the
//! mock, unbuffered and buffered, and the latency from the mock's send to the sample being
//! visible to a consumer (p50/p99).
//!
//! Run: `cargo bench -p palpate-mock-hw --bench netft_loopback` (set `NETFT_BENCH_SECS` to change the
//! length of each step, default 2).

use std::net::{IpAddr, Ipv4Addr};
use std::time::{Duration, Instant};

use adapters::netft::link::LinkConfig;
use adapters::netft::stream::NetFtStream;
use adapters::netft::transport::TransportConfig;
use adapters::netft::wire::{RdtCommand, RdtRequest};
use palpate_mock_hw::netft::{ConstantWrench, MockNetFt, MockPorts, NetFtOptions};

struct Ingest {
    offered_hz: u32,
    sent: u64,
    received: u64,
    lost: u64,
    overflow: u64,
    secs: f64,
}

async fn ingest(rate_hz: u32, buffer: u32, secs: f64) -> Ingest {
    let opts = NetFtOptions {
        internal_rate_hz: rate_hz,
        rdt_rate_hz: rate_hz,
        rdt_buffer_size: buffer,
        max_in_flight: 1 << 20,
        ..NetFtOptions::default()
    };
    let m = MockNetFt::spawn(
        opts,
        Box::new(ConstantWrench([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])),
        MockPorts::default(),
    )
    .await
    .expect("mock");
    let cmd = if buffer > 1 {
        RdtCommand::Buffered
    } else {
        RdtCommand::RealTime
    };
    let cfg = TransportConfig {
        rdt_port: m.udp_addr().port(),
        tcp_port: m.tcp_addr().port(),
        http_port: m.http_addr().port(),
        record_capacity: 1 << 18,
        link: LinkConfig {
            start_command: cmd,
            stale_after: Some(Duration::from_secs(5)),
            ..LinkConfig::default()
        },
        ..TransportConfig::new(IpAddr::V4(Ipv4Addr::LOCALHOST))
    };
    let mut s = NetFtStream::start(cfg).await.expect("stream");
    let mut records = s.take_records().expect("records");
    let consumer = tokio::spawn(async move {
        let mut n = 0u64;
        while records.recv().await.is_some() {
            n += 1;
        }
        n
    });
    s.wait_for_sample(Duration::from_secs(5))
        .await
        .expect("first sample");
    let sent0 = m.injected().records_sent;
    let d0 = s.diagnostics().await.expect("diag");
    let t0 = Instant::now();
    tokio::time::sleep(Duration::from_secs_f64(secs)).await;
    let sent1 = m.injected().records_sent;
    let d1 = s.diagnostics().await.expect("diag");
    let elapsed = t0.elapsed().as_secs_f64();
    {
        let mut model = m.model().lock();
        if let Some(p) = model.requester() {
            let now = m.now();
            let _ = model.handle_rdt_request(now, p, &RdtRequest::new(RdtCommand::Stop).encode());
        }
    }
    let fin = s.shutdown().await.expect("shutdown");
    let _ = consumer.await;
    m.shutdown().await;
    Ingest {
        offered_hz: rate_hz,
        sent: sent1 - sent0,
        received: d1.counters.in_order - d0.counters.in_order,
        lost: fin.counters.lost,
        overflow: fin.records_overflow,
        secs: elapsed,
    }
}

async fn latency(secs: f64) -> (usize, Duration, Duration, Duration) {
    let m = MockNetFt::spawn(
        NetFtOptions::default(),
        Box::new(ConstantWrench::default()),
        MockPorts {
            log_send_times: true,
            ..MockPorts::default()
        },
    )
    .await
    .expect("mock");
    let cfg = TransportConfig {
        rdt_port: m.udp_addr().port(),
        tcp_port: m.tcp_addr().port(),
        http_port: m.http_addr().port(),
        record_capacity: 0,
        ..TransportConfig::new(IpAddr::V4(Ipv4Addr::LOCALHOST))
    };
    let s = NetFtStream::start(cfg).await.expect("stream");
    let mut rx = s.subscribe_latest();
    let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(secs);
    let mut seen: Vec<(u32, Instant)> = Vec::with_capacity(1 << 16);
    loop {
        tokio::select! {
            r = rx.changed() => {
                if r.is_err() { break; }
                let at = Instant::now();
                if let Some(sample) = *rx.borrow_and_update() {
                    seen.push((sample.rdt_sequence, at));
                }
            }
            () = tokio::time::sleep_until(deadline) => break,
        }
    }
    drop(s);
    let sent = m
        .send_log()
        .map(|l| l.lock().map(|v| v.clone()).unwrap_or_default())
        .unwrap_or_default();
    m.shutdown().await;
    let sent_at: std::collections::HashMap<u32, Instant> = sent.into_iter().collect();
    let mut lat: Vec<Duration> = seen
        .iter()
        .filter_map(|(rdt, at)| sent_at.get(rdt).map(|t| at.saturating_duration_since(*t)))
        .collect();
    lat.sort();
    let pct = |p: f64| {
        lat.get(((lat.len() as f64 - 1.0) * p).round() as usize)
            .copied()
            .unwrap_or_default()
    };
    (
        lat.len(),
        pct(0.5),
        pct(0.99),
        lat.last().copied().unwrap_or_default(),
    )
}

fn main() {
    let secs: f64 = std::env::var("NETFT_BENCH_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2.0);
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    println!(
        "netft_loopback: adapter NetFtStream vs mock MockNetFt on 127.0.0.1, {secs} s per step"
    );
    rt.block_on(async {
        for (label, buffer) in [("unbuffered (1 record/datagram)", 1u32), ("buffered (40 records/datagram)", 40)] {
            let mut best: Option<(f64, u32)> = None;
            for rate in [50_000u32, 100_000, 200_000, 300_000, 400_000, 600_000, 800_000, 1_200_000, 1_600_000] {
                let r = ingest(rate, buffer, secs).await;
                let got = r.received as f64 / r.secs;
                let sent = r.sent as f64 / r.secs;
                let lossless = r.lost == 0 && r.overflow == 0;
                let mock_kept_up = sent > 0.95 * f64::from(rate);
                println!(
                    "  {label}: offered {:>9} rec/s, mock sent {sent:>10.0} rec/s -> ingested {got:>10.0} rec/s, lost {}, record overflow {}{}",
                    r.offered_hz,
                    r.lost,
                    r.overflow,
                    if lossless { "" } else { "  LOSS" }
                );
                if !lossless {
                    break;
                }
                if best.is_none_or(|(b, _)| got > b) {
                    best = Some((got, rate));
                }
                if !mock_kept_up {
                    println!("  {label}: the emulator's sender is saturated; stopping the ladder");
                    break;
                }
            }
            match best {
                Some((got, rate)) => println!(
                    "RESULT {label}: sustained lossless ingest {got:.0} records/s (step offered {rate} records/s)"
                ),
                None => println!("RESULT {label}: no lossless step"),
            }
        }
        let (n, p50, p99, max) = latency(secs).await;
        println!(
            "RESULT latency send->visible at 7000 Hz: n={n} p50={:.1} us p99={:.1} us max={:.1} us",
            p50.as_secs_f64() * 1e6,
            p99.as_secs_f64() * 1e6,
            max.as_secs_f64() * 1e6
        );
    });
}
