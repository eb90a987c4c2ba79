//! The adapter's tokio transport against the mock's loopback servers (real sockets, 127.0.0.1).

use std::net::{IpAddr, Ipv4Addr};
use std::time::Duration;

use adapters::netft::config::ConfigSource;
use adapters::netft::link::{Event, Fault, FaultKind, LinkConfig};
use adapters::netft::stream::NetFtStream;
use adapters::netft::transport::{self, TransportConfig};
use adapters::netft::wire::{RdtCommand, RdtRequest};
use adapters::netft::{DeviceConfig, Scaling};
use palpate_mock_hw::netft::{
    ConstantWrench, FaultOptions, MockNetFt, MockPorts, NetFtOptions, Window,
};
use tokio::time::timeout;

const MS: Duration = Duration::from_millis(1);
const GUARD: Duration = Duration::from_secs(30);

async fn mock(opts: NetFtOptions) -> MockNetFt {
    MockNetFt::spawn(
        opts,
        Box::new(ConstantWrench([0.1, -0.2, 1.5, 0.001, 0.0, -0.002])),
        MockPorts::default(),
    )
    .await
    .expect("mock binds")
}

fn transport_cfg(m: &MockNetFt, link: LinkConfig) -> TransportConfig {
    TransportConfig {
        rdt_port: m.udp_addr().port(),
        tcp_port: m.tcp_addr().port(),
        http_port: m.http_addr().port(),
        link,
        ..TransportConfig::new(IpAddr::V4(Ipv4Addr::LOCALHOST))
    }
}

/// A link that will not go stale from scheduling hiccups of a loaded CI machine.
fn patient() -> LinkConfig {
    LinkConfig {
        stale_after: Some(Duration::from_secs(5)),
        ..LinkConfig::default()
    }
}

/// Stops the mock's stream from the model side, then waits until the adapter has handled every
/// datagram the mock sent.
async fn quiesce(m: &MockNetFt, s: &NetFtStream) -> adapters::netft::Diagnostics {
    {
        let mut model = m.model().lock();
        if let Some(peer) = model.requester() {
            let now = m.now();
            model
                .handle_rdt_request(now, peer, &RdtRequest::new(RdtCommand::Stop).encode())
                .expect("stop");
        }
    }
    // Let the server release everything already generated (held back or delayed datagrams).
    timeout(GUARD, async {
        while m.model().lock().in_flight() > 0 {
            tokio::time::sleep(MS).await;
        }
    })
    .await
    .expect("the mock drains its queue");
    let sent = m.injected().datagrams_sent;
    timeout(GUARD, async {
        loop {
            let d = s.diagnostics().await.expect("task alive");
            if d.counters.datagrams >= sent {
                return d;
            }
            tokio::time::sleep(5 * MS).await;
        }
    })
    .await
    .expect("adapter received every datagram the mock sent")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lossless_7000_hz_for_five_seconds() {
    let m = mock(NetFtOptions::default()).await;
    let mut s = NetFtStream::start(transport_cfg(&m, patient()))
        .await
        .expect("starts");
    assert_eq!(s.config().source, ConfigSource::Http);
    assert_eq!(s.config().rdt_rate_hz, 7000);
    let mut records = s.take_records().expect("recording channel");
    let first = s
        .wait_for_sample(Duration::from_secs(5))
        .await
        .expect("first sample");
    assert!((first.wrench[2] - 1.5).abs() < 0.05, "{:?}", first.wrench);
    let collector = tokio::spawn(async move {
        let mut n = 0u64;
        let mut last = 0u32;
        let mut in_sequence = true;
        while let Some(r) = records.recv().await {
            n += 1;
            in_sequence &= r.rdt_sequence == last + 1;
            last = r.rdt_sequence;
        }
        (n, in_sequence)
    });
    tokio::time::sleep(Duration::from_millis(5200)).await;
    let d = quiesce(&m, &s).await;
    let i = m.injected();
    let c = d.counters;
    assert!(i.records_sent >= 35_000, "{i:?}");
    assert_eq!(c.in_order, i.records_sent, "{c:?} {i:?}");
    assert_eq!(
        (c.lost, c.duplicates, c.late, c.malformed_datagrams, c.stray),
        (0, 0, 0, 0, 0),
        "{c:?}"
    );
    assert_eq!(d.records_overflow, 0);
    assert!(
        d.rcvbuf_granted_bytes >= 1 << 20,
        "granted {}",
        d.rcvbuf_granted_bytes
    );
    assert!(
        d.rate_hz > 6000.0 && d.rate_hz < 8000.0,
        "rate {}",
        d.rate_hz
    );
    let fin = s.shutdown().await.expect("shutdown");
    assert_eq!(fin.counters.in_order, i.records_sent);
    let (n, in_sequence) = timeout(GUARD, collector)
        .await
        .expect("collector ends")
        .expect("joins");
    assert_eq!(n, i.records_sent);
    assert!(in_sequence);
    m.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn buffered_7000_hz_lossless() {
    let m = mock(NetFtOptions {
        rdt_buffer_size: 20,
        ..NetFtOptions::default()
    })
    .await;
    let link = LinkConfig {
        start_command: RdtCommand::Buffered,
        ..patient()
    };
    let s = NetFtStream::start(transport_cfg(&m, link))
        .await
        .expect("starts");
    assert_eq!(s.config().rdt_buffer_size, 20);
    s.wait_for_sample(Duration::from_secs(5))
        .await
        .expect("first sample");
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let d = quiesce(&m, &s).await;
    let i = m.injected();
    assert_eq!(d.counters.in_order, i.records_sent);
    assert_eq!(d.counters.datagrams * 20, i.records_sent);
    assert_eq!(d.counters.lost + d.counters.duplicates + d.counters.late, 0);
    m.shutdown().await;
}

async fn knob_run(name: &str, opts: NetFtOptions, faults: FaultOptions, link: LinkConfig) {
    let m = mock(opts).await;
    let cfg = TransportConfig {
        record_capacity: 0,
        ..transport_cfg(&m, link)
    };
    let s = NetFtStream::start(cfg).await.expect("starts");
    s.wait_for_sample(Duration::from_secs(5))
        .await
        .expect("first sample");
    m.set_faults(faults);
    tokio::time::sleep(Duration::from_millis(1200)).await;
    // Faults off and a clean tail, so a dropped last datagram shows as a gap.
    m.set_faults(FaultOptions::default());
    tokio::time::sleep(Duration::from_millis(100)).await;
    let d = quiesce(&m, &s).await;
    let i = m.injected();
    let c = d.counters;
    assert!(
        i.records_lost + i.records_duplicated + i.records_reordered > 0,
        "{name}: nothing injected: {i:?}"
    );
    assert_eq!(c.lost, i.records_lost, "{name}: lost {c:?} {i:?}");
    assert_eq!(
        c.duplicates, i.records_duplicated,
        "{name}: duplicates {c:?} {i:?}"
    );
    assert_eq!(c.late, i.records_reordered, "{name}: late {c:?} {i:?}");
    assert_eq!(
        c.malformed_datagrams,
        i.datagrams_truncated + i.datagrams_odd_length,
        "{name}: malformed"
    );
    assert_eq!(
        c.in_order + c.late,
        i.records_generated - i.records_lost,
        "{name}: accepted"
    );
    assert_eq!(c.datagrams, i.datagrams_sent, "{name}: datagrams");
    s.shutdown().await.expect("shutdown");
    m.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn each_fault_knob_is_counted_exactly() {
    let rt = NetFtOptions::default();
    let knobs: Vec<(&str, FaultOptions)> = vec![
        (
            "drop",
            FaultOptions {
                drop_probability: 0.05,
                ..FaultOptions::seeded(11)
            },
        ),
        (
            "duplicate",
            FaultOptions {
                duplicate_probability: 0.05,
                ..FaultOptions::seeded(12)
            },
        ),
        (
            "reorder",
            FaultOptions {
                reorder_probability: 0.05,
                reorder_window: 6,
                ..FaultOptions::seeded(13)
            },
        ),
        (
            "delay+jitter",
            FaultOptions {
                delay: 2 * MS,
                jitter: 3 * MS,
                ..FaultOptions::seeded(14)
            },
        ),
        (
            "truncate",
            FaultOptions {
                truncate_probability: 0.03,
                ..FaultOptions::seeded(15)
            },
        ),
        (
            "odd length",
            FaultOptions {
                odd_length_probability: 0.03,
                ..FaultOptions::seeded(16)
            },
        ),
    ];
    for (name, f) in knobs {
        knob_run(name, rt.clone(), f, patient()).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn all_knobs_together_buffered() {
    let opts = NetFtOptions {
        rdt_buffer_size: 8,
        ..NetFtOptions::default()
    };
    let f = FaultOptions {
        drop_probability: 0.03,
        duplicate_probability: 0.03,
        reorder_probability: 0.03,
        reorder_window: 4,
        truncate_probability: 0.02,
        odd_length_probability: 0.02,
        jitter: MS,
        ..FaultOptions::seeded(17)
    };
    knob_run(
        "all/buffered",
        opts,
        f,
        LinkConfig {
            start_command: RdtCommand::Buffered,
            ..patient()
        },
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn forced_status_bits_are_counted() {
    let m = mock(NetFtOptions::default()).await;
    let mut s = NetFtStream::start(transport_cfg(&m, patient()))
        .await
        .expect("starts");
    let mut events = s.take_events().expect("events");
    s.wait_for_sample(Duration::from_secs(5))
        .await
        .expect("first sample");
    let now = m.now();
    m.set_faults(FaultOptions {
        forced_status: 0xC000_0000,
        forced_status_window: Some(Window::new(now + 100 * MS, 200 * MS)),
        ..FaultOptions::seeded(18)
    });
    tokio::time::sleep(Duration::from_millis(500)).await;
    let d = quiesce(&m, &s).await;
    let i = m.injected();
    assert!(i.records_forced_status >= 1300, "{i:?}");
    assert_eq!(d.counters.error_records, i.records_forced_status);
    let got = timeout(GUARD, async {
        let mut seen = (false, false);
        while let Some(e) = events.recv().await {
            match e {
                Event::Fault(Fault::DeviceError { status }) if status.0 == 0xC000_0000 => {
                    seen.0 = true
                }
                Event::Cleared(FaultKind::DeviceError) => seen.1 = true,
                _ => {}
            }
            if seen == (true, true) {
                return true;
            }
        }
        false
    })
    .await
    .expect("events arrive");
    assert!(got);
    m.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stall_is_reported_stale_within_the_watchdog_bound() {
    let m = mock(NetFtOptions::default()).await;
    let link = LinkConfig::default();
    let bound = link.stale_bound();
    let mut s = NetFtStream::start(transport_cfg(&m, link))
        .await
        .expect("starts");
    let mut events = s.take_events().expect("events");
    s.wait_for_sample(Duration::from_secs(5))
        .await
        .expect("first sample");
    let stall_at = m.now() + 300 * MS;
    let stall_start = tokio::time::Instant::now() + 300 * MS;
    m.set_faults(FaultOptions {
        stall: Some(Window::new(stall_at, 400 * MS)),
        ..FaultOptions::seeded(19)
    });
    let (silent_for, reported_after) = timeout(GUARD, async {
        loop {
            match events.recv().await {
                Some(Event::Fault(Fault::Stale { silent_for })) => {
                    return (
                        silent_for,
                        tokio::time::Instant::now().saturating_duration_since(stall_start),
                    );
                }
                Some(_) => {}
                None => panic!("event channel closed"),
            }
        }
    })
    .await
    .expect("stale reported");
    assert!(silent_for >= bound, "{silent_for:?}");
    // The bound plus scheduling slack on a shared CI machine.
    assert!(
        reported_after <= bound + 100 * MS,
        "reported {reported_after:?} after the stall began"
    );
    let cleared = timeout(GUARD, async {
        while let Some(e) = events.recv().await {
            if e == Event::Cleared(FaultKind::Stale) {
                return true;
            }
        }
        false
    })
    .await
    .expect("recovers");
    assert!(cleared);
    let d = quiesce(&m, &s).await;
    assert_eq!(m.injected().stalls, 1);
    assert!(d.counters.stale_events >= 1);
    assert_eq!(d.counters.lost, 0);
    m.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reboot_is_detected_and_the_stream_restarted() {
    let m = mock(NetFtOptions::default()).await;
    let mut s = NetFtStream::start(transport_cfg(&m, LinkConfig::default()))
        .await
        .expect("starts");
    let mut events = s.take_events().expect("events");
    s.wait_for_sample(Duration::from_secs(5))
        .await
        .expect("first sample");
    let at = m.now() + 300 * MS;
    m.set_faults(FaultOptions {
        reboot_at: Some(at),
        ..FaultOptions::seeded(20)
    });
    let (from_ft, to_ft) = timeout(GUARD, async {
        loop {
            match events.recv().await {
                Some(Event::Fault(Fault::Reboot { from_ft, to_ft })) => {
                    return (from_ft, to_ft);
                }
                Some(_) => {}
                None => panic!("event channel closed"),
            }
        }
    })
    .await
    .expect("reboot reported");
    assert!(to_ft < from_ft && to_ft < 7000, "{from_ft} -> {to_ft}");
    let d = quiesce(&m, &s).await;
    assert_eq!(m.injected().reboots, 1);
    assert_eq!(d.counters.reboots, 1);
    assert!(d.counters.restarts >= 1);
    m.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn closed_port_is_transient() {
    let m = mock(NetFtOptions::default()).await;
    let s = NetFtStream::start(transport_cfg(&m, LinkConfig::default()))
        .await
        .expect("starts");
    s.wait_for_sample(Duration::from_secs(5))
        .await
        .expect("first sample");
    let now = m.now();
    m.set_faults(FaultOptions {
        port_closed: Some(Window::new(now, 400 * MS)),
        ..FaultOptions::seeded(21)
    });
    // Data resumes after the window; the adapter saw ECONNREFUSED on its retries meanwhile.
    let d = timeout(GUARD, async {
        loop {
            tokio::time::sleep(20 * MS).await;
            let d = s.diagnostics().await.expect("alive");
            if d.connection_refused > 0
                && d.latest_age.is_some_and(|a| a < 20 * MS)
                && m.now() > now + 450 * MS
            {
                return d;
            }
        }
    })
    .await
    .expect("recovers after the port reopens");
    assert!(d.counters.stale_events >= 1);
    m.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn configuration_discovery_http_fallback_and_override() {
    let m = mock(NetFtOptions::default()).await;
    // Change the rate over CGI, as ATI's web page does.
    let (status, _) = transport::http_get(
        m.http_addr(),
        "/comm.cgi?comrdtrate=1000",
        Duration::from_secs(2),
    )
    .await
    .expect("http");
    assert_eq!(status, 302);
    let s = NetFtStream::start(transport_cfg(&m, patient()))
        .await
        .expect("starts");
    assert_eq!(
        (s.config().source, s.config().rdt_rate_hz),
        (ConfigSource::Http, 1000)
    );
    assert_eq!(s.config().scaling, Scaling::default());
    let a = s
        .wait_for_sample(Duration::from_secs(5))
        .await
        .expect("sample");
    tokio::time::sleep(50 * MS).await;
    let b = s.latest().expect("sample");
    assert_eq!(
        (b.ft_sequence - a.ft_sequence) % 7,
        0,
        "1000 Hz = every 7th internal sample"
    );
    drop(s);
    // HTTP unreachable: READCALINFO over TCP.
    let closed = std::net::TcpListener::bind("127.0.0.1:0")
        .expect("bind")
        .local_addr()
        .expect("addr")
        .port();
    let cfg = TransportConfig {
        http_port: closed,
        ..transport_cfg(&m, patient())
    };
    let c = transport::discover_config(&cfg).await.expect("fallback");
    assert_eq!(c.source, ConfigSource::TcpCalInfo);
    assert_eq!(c.scaling, Scaling::default());
    // Nothing reachable: a typed error naming both failures.
    let cfg = TransportConfig {
        http_port: closed,
        tcp_port: closed,
        ..transport_cfg(&m, patient())
    };
    assert!(matches!(
        transport::discover_config(&cfg).await,
        Err(transport::TransportError::Config { .. })
    ));
    // Override above both.
    let o = DeviceConfig::overridden(
        Scaling {
            counts_per_force: 10,
            ..Scaling::default()
        },
        500,
        1,
    );
    let cfg = TransportConfig {
        config_override: Some(o.clone()),
        http_port: closed,
        tcp_port: closed,
        ..transport_cfg(&m, patient())
    };
    assert_eq!(transport::discover_config(&cfg).await.expect("override"), o);
    m.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn dropping_the_stream_sends_stop() {
    let m = mock(NetFtOptions::default()).await;
    let s = NetFtStream::start(transport_cfg(&m, patient()))
        .await
        .expect("starts");
    s.wait_for_sample(Duration::from_secs(5))
        .await
        .expect("sample");
    assert!(m.model().lock().is_streaming());
    drop(s);
    let stopped = timeout(GUARD, async {
        while m.model().lock().is_streaming() {
            tokio::time::sleep(5 * MS).await;
        }
    })
    .await;
    assert!(
        stopped.is_ok(),
        "the box kept streaming after the client dropped"
    );
    m.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn host_tare_and_device_bias_over_the_wire() {
    let m = mock(NetFtOptions::default()).await;
    let mut s = NetFtStream::start(transport_cfg(&m, patient()))
        .await
        .expect("starts");
    let mut events = s.take_events().expect("events");
    s.wait_for_sample(Duration::from_secs(5))
        .await
        .expect("sample");
    s.tare(100 * MS).await.expect("tare");
    let bias = timeout(GUARD, async {
        while let Some(e) = events.recv().await {
            if let Event::TareDone { bias, samples } = e {
                assert!(samples > 50, "{samples} samples in 100 ms at 7 kHz");
                return bias;
            }
        }
        panic!("no tare result")
    })
    .await
    .expect("tare done");
    assert!((bias[2] - 1.5).abs() < 0.001, "{bias:?}");
    tokio::time::sleep(20 * MS).await;
    assert!(s.latest().expect("sample").wrench[2].abs() < 0.02);
    s.device_bias().await.expect("bias");
    timeout(GUARD, async {
        while m.model().lock().settings().bias_counts[2] == 0 {
            tokio::time::sleep(5 * MS).await;
        }
    })
    .await
    .expect("box stored the bias");
    assert_eq!(m.model().lock().settings().bias_counts[2], 1_500_000);
    m.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn raw_http_1_0_client_sees_302_found() {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    // Clients such as kuka-isir/ati_sensor write the request by hand and look for
    // "HTTP/1.0 302 Found" in the reply.
    let m = mock(NetFtOptions::default()).await;
    let mut c = tokio::net::TcpStream::connect(m.http_addr())
        .await
        .expect("connect");
    c.write_all(b"GET /comm.cgi?comrdtrate=100 HTTP/1.0\r\n\r\n")
        .await
        .expect("write");
    let mut reply = Vec::new();
    timeout(GUARD, c.read_to_end(&mut reply))
        .await
        .expect("server closes")
        .expect("read");
    let text = String::from_utf8_lossy(&reply);
    assert!(text.starts_with("HTTP/1.0 302 Found\r\n"), "{text}");
    assert!(
        text.to_ascii_lowercase().contains("location: /comm.htm"),
        "{text}"
    );
    assert_eq!(m.model().lock().settings().rdt_rate_hz, 100);
    // The XML page over the same kind of raw request.
    let mut c = tokio::net::TcpStream::connect(m.http_addr())
        .await
        .expect("connect");
    c.write_all(b"GET /netftapi2.xml HTTP/1.0\r\n\r\n")
        .await
        .expect("write");
    let mut reply = Vec::new();
    timeout(GUARD, c.read_to_end(&mut reply))
        .await
        .expect("server closes")
        .expect("read");
    let text = String::from_utf8_lossy(&reply);
    assert!(
        text.starts_with("HTTP/1.0 200 OK\r\n") && text.contains("<comrdtrate>100</comrdtrate>"),
        "{text}"
    );
    m.shutdown().await;
}
