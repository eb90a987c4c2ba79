//! The pure RDT link: sequence classes, restarts, ft checks, watchdog, retries, tare, faults.

use std::collections::HashSet;
use std::time::Duration;

use palpate_adapters::netft::link::{Event, Fault, FaultKind, Link, LinkConfig, LinkState, Order};
use palpate_adapters::netft::wire::{self, RdtCommand, RdtRecord, RdtRequest, Status};
use proptest::prelude::*;

const MS: Duration = Duration::from_millis(1);

fn rec(rdt: u32, ft: u32) -> RdtRecord {
    RdtRecord {
        rdt_sequence: rdt,
        ft_sequence: ft,
        status: Status::HEALTHY,
        counts: [0; 6],
    }
}

fn feed(link: &mut Link, now: Duration, rdts: &[u32]) {
    for &r in rdts {
        let _ = link.handle_datagram(now, &rec(r, r.wrapping_mul(1)).encode());
    }
}

fn started(now: Duration) -> Link {
    let mut l = Link::new(LinkConfig::default(), now);
    l.start(now);
    let start = l.poll_transmit().expect("start request queued");
    assert_eq!(start, RdtRequest::new(RdtCommand::RealTime).encode());
    l
}

fn events(link: &mut Link) -> Vec<Event> {
    std::iter::from_fn(|| link.poll_event()).collect()
}

#[test]
fn reorder_counts_late_not_lost() {
    let mut l = started(Duration::ZERO);
    feed(&mut l, MS, &[1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 12, 11, 13]);
    let c = l.counters();
    assert_eq!(
        (c.in_order, c.late, c.lost, c.duplicates),
        (12, 1, 0, 0),
        "{c:?}"
    );
    let late: Vec<_> = events(&mut l)
        .into_iter()
        .filter_map(|e| match e {
            Event::Sample(s) if s.order == Order::Late => Some(s.rdt_sequence),
            _ => None,
        })
        .collect();
    assert_eq!(late, vec![11]);
    assert_eq!(l.latest().map(|s| s.rdt_sequence), Some(13));
}

#[test]
fn duplicates_and_gaps() {
    let mut l = started(Duration::ZERO);
    feed(&mut l, MS, &[1, 2, 2, 3, 7, 7, 5, 5, 1]);
    let c = l.counters();
    // 4 and 6 lost (5 came late), 2 and 7 and 5 and 1 repeated.
    assert_eq!(
        (c.in_order, c.late, c.lost, c.duplicates),
        (4, 1, 2, 4),
        "{c:?}"
    );
}

#[test]
fn wrap_around_is_in_order() {
    let mut l = Link::new(LinkConfig::default(), Duration::ZERO);
    feed(&mut l, MS, &[0xFFFF_FFFE, 0xFFFF_FFFF, 0, 1, 2]);
    assert_eq!((l.counters().in_order, l.counters().lost), (5, 0));
    let mut l = Link::new(LinkConfig::default(), Duration::ZERO);
    feed(&mut l, MS, &[0xFFFF_FFFE, 1]);
    assert_eq!((l.counters().in_order, l.counters().lost), (2, 2));
}

#[test]
fn restart_to_one_only_after_our_start() {
    let mut l = started(Duration::ZERO);
    feed(&mut l, MS, &(1..=500).collect::<Vec<_>>());
    // The box restarts without our request (another client, say): not accepted.
    feed(&mut l, 2 * MS, &[1, 2, 3]);
    let c = *l.counters();
    assert_eq!(
        (c.unexpected_restarts, c.stray, c.in_order, c.lost),
        (1, 3, 500, 0)
    );
    assert!(events(&mut l).iter().any(|e| matches!(
        e,
        Event::Fault(Fault::UnexpectedRestart { rdt_sequence: 1 })
    )));
    assert!(l.poll_transmit().is_none());
    // The first stream after our first start is not a restart.
    assert_eq!(c.restarts, 0, "{c:?}");
    // Our own start: the restart is accepted, with no spurious loss.
    l.start(3 * MS);
    feed(&mut l, 4 * MS, &[1, 2, 3, 4]);
    let c = l.counters();
    assert_eq!((c.restarts, c.in_order, c.lost), (1, 504, 0), "{c:?}");
}

#[test]
fn old_stream_ignored_before_first_start_record() {
    // A stream left running by an earlier client arrives after our start: not counted as loss.
    let mut l = started(Duration::ZERO);
    feed(&mut l, MS, &[90_000, 90_001]);
    feed(&mut l, MS, &[1, 2]);
    let c = l.counters();
    assert_eq!((c.stray, c.in_order, c.lost), (2, 2, 0), "{c:?}");
}

#[test]
fn ft_stall_and_reboot() {
    let mut l = started(Duration::ZERO);
    for (rdt, ft) in [(1, 100), (2, 101), (3, 101), (4, 102), (5, 3)] {
        let _ = l.handle_datagram(MS, &rec(rdt, ft).encode());
    }
    assert_eq!((l.counters().ft_stalls, l.counters().reboots), (1, 1));
    let ev = events(&mut l);
    assert!(
        ev.iter()
            .any(|e| matches!(e, Event::Fault(Fault::FtStall { ft_sequence: 101 })))
    );
    assert!(ev.iter().any(|e| matches!(
        e,
        Event::Fault(Fault::Reboot {
            from_ft: 102,
            to_ft: 3
        })
    )));
    // ft wrap is forward, not a reboot.
    let mut l = started(Duration::ZERO);
    for (rdt, ft) in [(1, u32::MAX - 1), (2, u32::MAX), (3, 0)] {
        let _ = l.handle_datagram(MS, &rec(rdt, ft).encode());
    }
    assert_eq!(l.counters().reboots, 0);
}

#[test]
fn stale_within_the_bound_then_recovered() {
    let cfg = LinkConfig {
        rdt_rate_hz: 1000,
        ..LinkConfig::default()
    };
    assert_eq!(cfg.stale_bound(), 50 * MS);
    let mut l = Link::new(cfg, Duration::ZERO);
    l.start(Duration::ZERO);
    let _ = l.poll_transmit();
    feed(&mut l, 10 * MS, &[1]);
    assert_eq!(l.state(), LinkState::Streaming);
    assert_eq!(l.poll_timeout(), Some(60 * MS));
    l.handle_timeout(60 * MS - Duration::from_nanos(1));
    assert_eq!(l.state(), LinkState::Streaming);
    l.handle_timeout(60 * MS);
    assert_eq!(l.state(), LinkState::Stale);
    assert_eq!(l.counters().stale_events, 1);
    let ev = events(&mut l);
    assert!(
        ev.iter().any(
            |e| matches!(e, Event::Fault(Fault::Stale { silent_for }) if *silent_for == 50 * MS)
        )
    );
    assert_eq!(
        l.poll_transmit(),
        Some(RdtRequest::new(RdtCommand::RealTime).encode())
    );
    feed(&mut l, 70 * MS, &[1]);
    assert_eq!(l.state(), LinkState::Streaming);
    assert!(
        events(&mut l)
            .iter()
            .any(|e| matches!(e, Event::Cleared(FaultKind::Stale)))
    );
    // 7 kHz: the default bound is the 50 ms floor; a 10 Hz box gets 300 ms.
    assert_eq!(LinkConfig::default().stale_bound(), 50 * MS);
    assert_eq!(
        LinkConfig {
            rdt_rate_hz: 10,
            ..LinkConfig::default()
        }
        .stale_bound(),
        300 * MS
    );
}

#[test]
fn start_retries_then_disconnected_with_backoff() {
    let cfg = LinkConfig {
        start_retries: 3,
        ..LinkConfig::default()
    };
    let mut l = Link::new(cfg, Duration::ZERO);
    l.start(Duration::ZERO);
    let mut sends = vec![Duration::ZERO];
    let _ = l.poll_transmit();
    let mut t = Duration::ZERO;
    for _ in 0..6 {
        t = l.poll_timeout().expect("retry armed");
        l.handle_timeout(t);
        if l.poll_transmit().is_some() {
            sends.push(t);
        }
    }
    let ms: Vec<u128> = sends.iter().map(Duration::as_millis).collect();
    assert_eq!(ms, vec![0, 100, 200, 300, 500, 900, 1700]);
    assert!(
        events(&mut l)
            .iter()
            .any(|e| matches!(e, Event::Fault(Fault::Disconnected { attempts: 3 })))
    );
    assert_eq!(l.state(), LinkState::Disconnected);
    feed(&mut l, t, &[1]);
    assert_eq!(l.state(), LinkState::Streaming);
    assert_eq!(l.poll_timeout(), Some(t + 50 * MS));
}

#[test]
fn host_tare_over_a_window() {
    let mut l = started(Duration::ZERO);
    l.tare(Duration::ZERO, 10 * MS);
    for i in 0..20u32 {
        let mut r = rec(i + 1, i);
        r.counts = [
            0,
            0,
            1_000_000 + if i % 2 == 0 { 1000 } else { -1000 },
            0,
            0,
            5_000,
        ];
        let _ = l.handle_datagram(MS * i, &r.encode());
    }
    let ev = events(&mut l);
    let done = ev.iter().find_map(|e| match e {
        Event::TareDone { bias, samples } => Some((*bias, *samples)),
        _ => None,
    });
    let (bias, n) = done.expect("tare done");
    assert_eq!(n, 10);
    assert!(
        (bias[2] - 1.0).abs() < 1e-9 && (bias[5] - 0.005).abs() < 1e-12,
        "{bias:?}"
    );
    let s = l.latest().expect("latest");
    assert!(
        s.wrench[2].abs() < 0.0011 && s.wrench[5].abs() < 1e-12,
        "{:?}",
        s.wrench
    );
    // The empty window fails rather than zeroing.
    let mut l = started(Duration::ZERO);
    l.tare(Duration::ZERO, 10 * MS);
    assert_eq!(l.poll_timeout(), Some(10 * MS));
    l.handle_timeout(10 * MS);
    assert!(events(&mut l).contains(&Event::TareFailed));
    // Device bias and latch reset are requests.
    l.device_bias();
    l.reset_latch();
    assert_eq!(
        l.poll_transmit(),
        Some(RdtRequest::new(RdtCommand::SetBias).encode())
    );
    assert_eq!(
        l.poll_transmit(),
        Some(RdtRequest::new(RdtCommand::ResetLatch).encode())
    );
}

#[test]
fn status_bits_become_typed_faults() {
    let mut l = started(Duration::ZERO);
    let words = [
        0u32,
        0x8002_0000,
        0x8002_0000,
        0,
        0x8001_0000,
        0x8001_0000,
        0xC000_0000,
        0,
    ];
    for (i, w) in words.iter().enumerate() {
        let mut r = rec(i as u32 + 1, i as u32);
        r.status = Status(*w);
        let _ = l.handle_datagram(MS, &r.encode());
    }
    let c = l.counters();
    assert_eq!(
        (c.saturated_records, c.latched_records, c.error_records),
        (2, 2, 1)
    );
    let faults: Vec<_> = events(&mut l)
        .into_iter()
        .filter(|e| matches!(e, Event::Fault(_) | Event::Cleared(_)))
        .collect();
    assert_eq!(
        faults,
        vec![
            Event::Fault(Fault::Saturation {
                status: Status(0x8002_0000),
                rdt_sequence: 2
            }),
            Event::Cleared(FaultKind::Saturation),
            Event::Fault(Fault::MonitorLatched {
                status: Status(0x8001_0000)
            }),
            Event::Fault(Fault::DeviceError {
                status: Status(0xC000_0000)
            }),
            Event::Cleared(FaultKind::MonitorLatched),
            Event::Cleared(FaultKind::DeviceError),
        ]
    );
}

#[test]
fn malformed_datagrams_are_typed_and_counted() {
    let mut l = started(Duration::ZERO);
    assert!(l.handle_datagram(MS, &[0; 35]).is_err());
    assert!(l.handle_datagram(MS, &[]).is_err());
    assert_eq!(
        l.handle_datagram(MS, &wire::encode_datagram(&[rec(1, 1), rec(2, 2)])),
        Ok(2)
    );
    assert_eq!(l.counters().malformed_datagrams, 2);
    assert!(
        events(&mut l)
            .iter()
            .any(|e| matches!(e, Event::Fault(Fault::Malformed { len_bytes: 35 })))
    );
}

#[test]
fn event_queue_is_bounded() {
    let mut l = Link::new(
        LinkConfig {
            event_capacity: 10,
            ..LinkConfig::default()
        },
        Duration::ZERO,
    );
    l.start(Duration::ZERO);
    feed(&mut l, MS, &(1..=25).collect::<Vec<_>>());
    assert_eq!(l.pending_events(), 10);
    assert_eq!(l.counters().events_dropped, 16); // 25 samples + 1 Streaming event − 10
}

fn fz_record(rdt: u32, fz_counts: i32) -> RdtRecord {
    let mut r = rec(rdt, rdt);
    r.counts = [0, 0, fz_counts, 0, 0, 0];
    r
}

/// After a configuration change on the box (new counts per unit, a new RDT rate) the link scales
/// what follows with the new factors, and the stale bound follows the new rate.
#[test]
fn a_new_scaling_and_rate_apply_to_what_follows() {
    let mut l = started(Duration::ZERO);
    assert_eq!(l.last_valid_at(), None);
    let _ = l.handle_datagram(MS, &fz_record(1, 1_000_000).encode());
    assert_eq!(l.latest().map(|s| s.wrench[2]), Some(1.0));
    assert_eq!(l.last_valid_at(), Some(MS));
    let mut scaling = l.config().scaling;
    scaling.counts_per_force *= 2;
    l.set_scaling(scaling);
    assert_eq!(l.config().scaling, scaling);
    let _ = l.handle_datagram(2 * MS, &fz_record(2, 1_000_000).encode());
    assert_eq!(l.latest().map(|s| s.wrench[2]), Some(0.5));
    assert_eq!(l.last_valid_at(), Some(2 * MS));
    // At 7 kHz the bound is its 50 ms floor; at 10 Hz it is three periods, 300 ms.
    assert_eq!(l.poll_timeout(), Some(2 * MS + 50 * MS));
    l.set_rdt_rate_hz(10);
    assert_eq!(l.config().rdt_rate_hz, 10);
    assert_eq!(l.poll_timeout(), Some(2 * MS + 300 * MS));
    l.handle_timeout(2 * MS + 299 * MS);
    assert_eq!(l.state(), LinkState::Streaming);
    l.handle_timeout(2 * MS + 300 * MS);
    assert_eq!(l.state(), LinkState::Stale);
}

/// The host tare is what the link subtracts, and clearing it gives the raw reading back.
#[test]
fn the_host_bias_is_the_tare_mean_and_clearing_it_restores_the_raw_reading() {
    let mut l = started(Duration::ZERO);
    assert_eq!(l.host_bias(), [0.0; 6]);
    l.tare(Duration::ZERO, 5 * MS);
    for i in 0..5u32 {
        let _ = l.handle_datagram(MS * i, &fz_record(i + 1, 2_000_000).encode());
    }
    l.handle_timeout(5 * MS);
    assert_eq!(l.host_bias(), [0.0, 0.0, 2.0, 0.0, 0.0, 0.0]);
    let _ = l.handle_datagram(6 * MS, &fz_record(6, 2_500_000).encode());
    assert_eq!(l.latest().map(|s| s.wrench[2]), Some(0.5));
    // A record that arrives after the window's end closes the tare itself, and is tared.
    l.tare(8 * MS, 2 * MS);
    for (i, t) in [8u32, 9].into_iter().enumerate() {
        let _ = l.handle_datagram(MS * t, &fz_record(8 + i as u32, 2_000_000).encode());
    }
    let _ = l.handle_datagram(10 * MS, &fz_record(10, 2_400_000).encode());
    assert_eq!(l.host_bias(), [0.0, 0.0, 2.0, 0.0, 0.0, 0.0]);
    let fz = l.latest().map_or(f64::NAN, |s| s.wrench[2]);
    assert!((fz - 0.4).abs() < 1e-12, "{fz}");
    l.clear_tare();
    assert_eq!(l.host_bias(), [0.0; 6]);
    let _ = l.handle_datagram(11 * MS, &fz_record(11, 2_500_000).encode());
    assert_eq!(l.latest().map(|s| s.wrench[2]), Some(2.5));
}

/// Forces scale with the counts per force unit and torques with the counts per torque unit.
#[test]
fn forces_and_torques_have_their_own_counts_per_unit() {
    let mut scaling = LinkConfig::default().scaling;
    scaling.counts_per_force = 1_000_000;
    scaling.counts_per_torque = 4_000_000;
    let mut l = Link::new(
        LinkConfig {
            scaling,
            ..LinkConfig::default()
        },
        Duration::ZERO,
    );
    l.start(Duration::ZERO);
    let mut r = rec(1, 1);
    r.counts = [
        1_000_000, 2_000_000, 3_000_000, 4_000_000, 8_000_000, 12_000_000,
    ];
    let _ = l.handle_datagram(MS, &r.encode());
    assert_eq!(
        l.latest().map(|s| s.wrench),
        Some([1.0, 2.0, 3.0, 1.0, 2.0, 3.0])
    );
}

/// Start requests are counted, and a start still waiting to go out is not queued twice; a stop
/// goes out, leaves the link stopped and disarms the retries.
#[test]
fn starts_are_counted_and_coalesced_and_a_stop_disarms_the_retries() {
    let mut l = Link::new(LinkConfig::default(), Duration::ZERO);
    assert_eq!(l.counters().start_requests, 0);
    l.start(Duration::ZERO);
    l.start(MS);
    assert_eq!(l.counters().start_requests, 2);
    assert_eq!(
        l.poll_transmit(),
        Some(RdtRequest::new(RdtCommand::RealTime).encode())
    );
    assert_eq!(l.poll_transmit(), None, "the second start was coalesced");
    // Once the first went out, a new start is queued again.
    l.start(2 * MS);
    assert_eq!(l.counters().start_requests, 3);
    assert!(l.poll_transmit().is_some());
    assert!(l.poll_timeout().is_some(), "the retry timer is armed");
    l.stop(3 * MS);
    assert_eq!(l.state(), LinkState::Stopped);
    assert_eq!(
        l.poll_transmit(),
        Some(RdtRequest::new(RdtCommand::Stop).encode())
    );
    assert_eq!(l.poll_timeout(), None, "no retry after a stop");
    l.handle_timeout(Duration::from_secs(10));
    assert_eq!(l.poll_transmit(), None, "a stopped link sends no start");
}

/// Draining hands over the same events in the same order as polling, and empties the queue.
#[test]
fn draining_events_is_polling_them_all() {
    let run = || {
        let mut l = started(Duration::ZERO);
        assert!(!l.has_events());
        feed(&mut l, MS, &[1, 2, 4, 3]);
        assert!(l.has_events());
        l
    };
    let mut polled = run();
    let by_poll = events(&mut polled);
    assert!(!polled.has_events());
    let mut drained = run();
    let mut by_drain = Vec::new();
    drained.drain_events(|e| by_drain.push(e.clone()));
    assert_eq!(by_drain, by_poll);
    assert!(by_drain.len() >= 4, "{by_drain:?}");
    assert!(!drained.has_events());
    assert_eq!(drained.pending_events(), 0);
    assert_eq!(drained.poll_event(), None);
}

/// Ground truth of what a receiver should count, from the delivery order alone.
fn oracle(delivered: &[u32]) -> (u64, u64, u64, u64) {
    let mut seen = HashSet::new();
    let mut max = 0u32;
    let (mut in_order, mut late, mut dup) = (0, 0, 0);
    for &r in delivered {
        if !seen.insert(r) {
            dup += 1;
        } else if r > max {
            in_order += 1;
            max = r;
        } else {
            late += 1;
        }
    }
    let lost = (1..=max).filter(|r| !seen.contains(r)).count() as u64;
    (in_order, late, dup, lost)
}

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
        .max(1000)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases()))]

    /// Drops, duplicates and bounded reordering: every counter equals the oracle.
    #[test]
    fn counters_match_the_oracle(
        n in 1u32..400,
        ops in prop::collection::vec((0u8..10, 1usize..20), 0..400),
    ) {
        let mut order: Vec<u32> = (1..=n).collect();
        let mut delivered = Vec::new();
        let mut i = 0usize;
        let mut ops = ops.into_iter();
        while i < order.len() {
            let (op, k) = ops.next().unwrap_or((9, 1));
            let r = order[i];
            match op {
                0 => {} // drop
                1 => { delivered.push(r); delivered.push(r); }
                2 if i + k < order.len() => { order.insert(i + k + 1, r); } // hold back k places
                _ => delivered.push(r),
            }
            i += 1;
        }
        let mut l = started(Duration::ZERO);
        feed(&mut l, MS, &delivered);
        let c = l.counters();
        let (in_order, late, dup, lost) = oracle(&delivered);
        prop_assert_eq!((c.in_order, c.late, c.duplicates, c.lost), (in_order, late, dup, lost));
        prop_assert_eq!(c.records, delivered.len() as u64);
    }

    /// Arbitrary datagrams never panic and are either accepted or a typed, counted error.
    #[test]
    fn arbitrary_datagrams_never_panic(dgrams in prop::collection::vec(prop::collection::vec(any::<u8>(), 0..200), 0..50)) {
        let mut l = started(Duration::ZERO);
        let mut errors = 0u64;
        for (i, d) in dgrams.iter().enumerate() {
            if l.handle_datagram(MS * i as u32, d).is_err() {
                errors += 1;
            }
            l.handle_timeout(MS * i as u32);
        }
        prop_assert_eq!(l.counters().malformed_datagrams, errors);
        prop_assert_eq!(l.counters().datagrams, dgrams.len() as u64);
    }
}
