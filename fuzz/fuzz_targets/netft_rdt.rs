//! The Net F/T RDT decoders and the pure link on arbitrary datagrams: nothing panics, decoded
//! records re-encode to their bytes, and the link's counters stay consistent.
#![no_main]

use adapters::netft::link::{Link, LinkConfig};
use adapters::netft::wire::{RDT_RECORD_LEN, RdtRecord, RdtRequest, decode_datagram};
use arbitrary::Arbitrary;
use libfuzzer_sys::fuzz_target;
use std::time::Duration;

#[derive(Debug, Arbitrary)]
enum Op {
    Datagram { dt_us: u16, bytes: Vec<u8> },
    Timeout { dt_ms: u16 },
    Start,
    Stop,
    Tare { window_ms: u8 },
    Bias,
    ResetLatch,
}

fuzz_target!(|ops: Vec<Op>| {
    let mut now = Duration::ZERO;
    let mut link = Link::new(
        LinkConfig {
            event_capacity: 64,
            ..LinkConfig::default()
        },
        now,
    );
    let (mut datagrams, mut malformed, mut accepted) = (0u64, 0u64, 0u64);
    for op in ops.iter().take(512) {
        match op {
            Op::Datagram { dt_us, bytes } => {
                now += Duration::from_micros(u64::from(*dt_us));
                if let Ok(request) = RdtRequest::decode(bytes) {
                    assert_eq!(&request.encode()[..], &bytes[..]);
                }
                match decode_datagram(bytes) {
                    Ok(records) => {
                        assert_eq!(records.len(), bytes.len() / RDT_RECORD_LEN);
                        for (record, raw) in records.zip(bytes.chunks_exact(RDT_RECORD_LEN)) {
                            assert_eq!(RdtRecord::decode(raw), Ok(record));
                            assert_eq!(&record.encode()[..], raw);
                        }
                    }
                    Err(_) => assert!(bytes.is_empty() || bytes.len() % RDT_RECORD_LEN != 0),
                }
                datagrams += 1;
                match link.handle_datagram(now, bytes) {
                    Ok(n) => accepted += n as u64,
                    Err(_) => malformed += 1,
                }
            }
            Op::Timeout { dt_ms } => {
                now += Duration::from_millis(u64::from(*dt_ms));
                link.handle_timeout(now);
            }
            Op::Start => link.start(now),
            Op::Stop => link.stop(now),
            Op::Tare { window_ms } => link.tare(now, Duration::from_millis(u64::from(*window_ms))),
            Op::Bias => link.device_bias(),
            Op::ResetLatch => link.reset_latch(),
        }
        if let Some(deadline) = link.poll_timeout() {
            assert!(
                deadline <= now + Duration::from_secs(3600),
                "deadline {deadline:?} at {now:?}"
            );
        }
        while link.poll_transmit().is_some() {}
        assert!(link.pending_events() <= 64, "event queue over its capacity");
        while link.poll_event().is_some() {}
        let c = link.counters();
        assert_eq!(c.datagrams, datagrams);
        assert_eq!(c.malformed_datagrams, malformed);
        assert_eq!(
            c.records,
            c.in_order + c.duplicates + c.late + c.stray,
            "{c:?}"
        );
        assert_eq!(c.in_order + c.late, accepted, "{c:?}");
    }
});
