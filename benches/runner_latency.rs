//! Loopback HIL benchmark of the real-time runner: both emulators in-process on real sockets, the
//! runner driving an autonomous trial (threshold never reached, so the loop runs the whole time).
//! Prints the latency from a force sample's arrival to the robot command it causes (p50/p99) and
//! the iteration-period jitter (|period − 120 ms|, p50/p99). Targets: p99 < 1 ms, jitter p99 < 2 ms.
//!
//! `cargo bench -p palpate --bench runner_latency` (`PALPATE_BENCH_S` sets the trial length, default
//! 30; `PALPATE_BENCH_RT=N` runs the runtime's threads — runner and emulators — at SCHED_FIFO
//! priority N, as `palpate --rt-priority N` does).

use controller::Mode;
use mock_hw::phantom::Preset;
use palpate::analysis::stats::{jitter_ms, latency_us};
use palpate::host::trace::NullSink;
use palpate::rt::cellconfig::CellConfig;
use palpate::rt::embedded::{EmulatorAddrs, EmulatorOptions, Emulators};
use palpate::rt::runner::{CellConnection, NoProgress};

fn main() {
    let seconds: f64 = std::env::var("PALPATE_BENCH_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(30.0);
    let priority: Option<u8> = std::env::var("PALPATE_BENCH_RT")
        .ok()
        .and_then(|s| s.parse().ok());
    let (runtime, refused) = palpate::rt::realtime::runtime(2, priority).expect("runtime");
    match (priority, refused) {
        (None, _) => println!("scheduling: normal (SCHED_OTHER)"),
        (Some(p), None) => println!("scheduling: SCHED_FIFO priority {p}"),
        (Some(_), Some(e)) => println!("scheduling: {e}"),
    }
    runtime.block_on(async move {
        let mut cell = CellConfig::default();
        cell.session.controller.limits.max_trial_s = seconds;
        let emulators = Emulators::spawn(EmulatorOptions::for_cell(
            &cell,
            Preset::Nodule12,
            1,
            EmulatorAddrs::ephemeral(),
        ))
        .await
        .expect("emulators");
        emulators.addrs().apply_to(&mut cell);
        let mut conn = CellConnection::connect(&cell).await.expect("connect");
        let result = conn
            .run_trial(
                &cell.session,
                Mode::Autonomous {
                    threshold_kpa: 1.0e6,
                    surface_z_mm: None,
                },
                &mut NullSink,
                &mut NoProgress,
            )
            .await
            .expect("trial");
        conn.close(&mut NullSink).await;
        emulators.shutdown().await;
        let s = &result.stats;
        let nominal = cell.session.controller.autonomous.iteration_ms;
        let f = |v: Option<f64>| v.map_or_else(|| "-".to_owned(), |v| format!("{v:.1}"));
        println!(
            "runner loopback HIL, {:.1} s trial, outcome {:?}",
            result.duration_s,
            result.outcome.as_ref().map(|o| &o.outcome.reason)
        );
        println!(
            "sample arrival -> robot command latency: n = {}, p50 = {} us, p99 = {} us, max = {} us (target p99 < 1000 us)",
            s.command_latency_us.len(),
            f(latency_us(s, 50.0)),
            f(latency_us(s, 99.0)),
            f(latency_us(s, 100.0)),
        );
        println!(
            "iteration-period jitter |T - {nominal} ms|: n = {}, p50 = {} ms, p99 = {} ms, max = {} ms (target p99 < 2 ms)",
            s.iteration_period_ms.len(),
            jitter_ms(s, 50.0, nominal).map_or_else(|| "-".into(), |v| format!("{v:.3}")),
            jitter_ms(s, 99.0, nominal).map_or_else(|| "-".into(), |v| format!("{v:.3}")),
            jitter_ms(s, 100.0, nominal).map_or_else(|| "-".into(), |v| format!("{v:.3}")),
        );
        println!(
            "datagrams read: {}, largest drain batch: {}, longest gap between datagrams {:.1} ms, gaps > 10 ms: {}",
            s.datagrams, s.max_drain_batch, s.max_datagram_gap_ms, s.datagram_gaps_over_10ms
        );
        println!("load average (1 5 15 min): {}", std::fs::read_to_string("/proc/loadavg").unwrap_or_default().trim());
    });
}
