//! Net F/T conformance: connect (configuration and calibration), stream (rate), sequence, tare and
//! bias, stop, over the adapter's real transport (HTTP, TCP 49151, RDT/UDP). Against the emulator
//! by default; against the real box when `PALPATE_NETFT_ADDR` is set (docs/real-cell.md, "Bench
//! conformance before the first palpation").

mod conformance;

use std::time::Duration;

use adapters::netft::config::ConfigSource;
use adapters::netft::link::{Event, Order, Sample};
use adapters::netft::stream::NetFtStream;
use adapters::netft::transport;
use adapters::netft::wire::{
    self, ForceUnit, RdtCommand, RdtRecord, RdtRequest, ReadFtReply, TcpCommand, TorqueUnit,
};
use conformance::{EMULATED_RATE_HZ, EMULATED_WRENCH, NetFtUnderTest, WAIT, bounded};
use tokio::net::UdpSocket;
use tokio::time::{Instant, timeout};

/// Collects every sample of the recording channel for `window` (a timeout that is meant to elapse).
async fn collect_for(
    records: &mut tokio::sync::mpsc::Receiver<Sample>,
    window: Duration,
) -> Vec<Sample> {
    let mut out = Vec::new();
    let _elapsed = timeout(window, async {
        while let Some(s) = records.recv().await {
            out.push(s);
        }
    })
    .await;
    out
}

/// The mean of each wrench component over `samples`.
fn mean_wrench(samples: &[Sample]) -> [f64; 6] {
    let mut sum = [0.0; 6];
    for s in samples {
        for (a, v) in sum.iter_mut().zip(s.wrench) {
            *a += v;
        }
    }
    let n = samples.len().max(1) as f64;
    sum.map(|a| a / n)
}

async fn start(dev: &NetFtUnderTest) -> NetFtStream {
    let s = NetFtStream::start(dev.transport())
        .await
        .unwrap_or_else(|e| panic!("stream from {}: {e}", dev.rdt_addr()));
    s.wait_for_sample(WAIT)
        .await
        .unwrap_or_else(|| panic!("no RDT record from {} within {WAIT:?}", dev.rdt_addr()));
    s
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn connect_discovers_a_plausible_calibration() {
    bounded("connect", async {
        let dev = NetFtUnderTest::open().await;
        let http = transport::read_config_http(dev.http_addr(), Duration::from_secs(3))
            .await
            .unwrap_or_else(|e| panic!("GET http://{}/netftapi2.xml: {e}", dev.http_addr()));
        println!("netftapi2.xml: {http:?}");
        let cal = transport::read_calinfo(dev.tcp_addr(), Duration::from_secs(3))
            .await
            .unwrap_or_else(|e| panic!("READCALINFO on {}: {e}", dev.tcp_addr()));
        println!("READCALINFO: {cal:?}");
        assert_eq!(http.source, ConfigSource::Http);
        // Counts per unit: non-zero and a plausible resolution (1 nN .. 10 mN per count,
        // 0.1 nN·m .. 1 mN·m per count; a Nano17 at 1e6 counts/N is 1 µN per count).
        let sc = http.scaling;
        assert!(sc.counts_per_force > 0 && sc.counts_per_torque > 0, "{sc:?}");
        let f = sc.force_n_per_count();
        let t = sc.torque_nm_per_count();
        assert!((1e-9..=1e-2).contains(&f), "{f} N per count ({sc:?})");
        assert!((1e-10..=1e-3).contains(&t), "{t} N·m per count ({sc:?})");
        if sc.force_unit != ForceUnit::N || sc.torque_unit != TorqueUnit::Nm {
            println!(
                "NOTE: the box reports {} / {}; palpate converts, but N / N·m is the documented setting",
                sc.force_unit.name(),
                sc.torque_unit.name()
            );
        }
        assert!(
            (1..=wire::INTERNAL_RATE_HZ).contains(&http.rdt_rate_hz),
            "comrdtrate {}",
            http.rdt_rate_hz
        );
        assert!(
            (1..=wire::RDT_BUFFER_MAX as u32).contains(&http.rdt_buffer_size),
            "comrdtbsiz {}",
            http.rdt_buffer_size
        );
        if let Some(rs) = http.runstat {
            assert!(!rs.is_error(), "runstat {rs}: the box reports an error");
        }
        // TCP 49151: same units; the 16-bit scale factors are non-zero.
        assert!(cal.scale_factors.iter().all(|&f| f > 0), "{cal:?}");
        assert_eq!(
            (cal.force_unit, cal.torque_unit),
            (sc.force_unit, sc.torque_unit),
            "TCP and HTTP disagree on the units"
        );
        if cal.scaling() != sc {
            println!("NOTE: READCALINFO counts {cal:?} differ from netftapi2.xml {sc:?}");
        }
        // The transport discovers the same configuration.
        let s = start(&dev).await;
        let got = s.config();
        assert_eq!(
            (got.scaling, got.rdt_rate_hz, got.rdt_buffer_size, got.source),
            (http.scaling, http.rdt_rate_hz, http.rdt_buffer_size, ConfigSource::Http)
        );
        if let Some(mock) = &dev.mock {
            assert_eq!(http.rdt_rate_hz, EMULATED_RATE_HZ);
            assert_eq!(cal.scaling(), sc);
            // TCP READFT (emulator only: READFT also writes the monitor-condition enable mask)
            // reads the same force as the RDT stream.
            let bytes = transport::tcp_exchange(
                mock.tcp_addr(),
                &TcpCommand::ReadFt {
                    mc_enable: 0,
                    sys_commands: 0,
                },
                wire::READFT_REPLY_LEN,
                Duration::from_secs(3),
            )
            .await
            .expect("READFT");
            let ft = ReadFtReply::decode(&bytes).expect("READFT reply");
            let fz = f64::from(ft.counts16[2]) * f64::from(cal.scale_factors[2])
                / f64::from(cal.counts_per_force)
                * cal.force_unit.to_newton();
            let rdt = s.latest().expect("sample").wrench[2];
            assert!((fz - rdt).abs() < 0.05, "TCP Fz {fz} N vs RDT Fz {rdt} N");
        }
        s.shutdown().await.expect("shutdown");
        dev.close().await;
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stream_delivers_samples_at_the_configured_rate() {
    bounded("stream", async {
        let dev = NetFtUnderTest::open().await;
        let mut s = start(&dev).await;
        let rate_hz = f64::from(s.config().rdt_rate_hz);
        let internal_hz = f64::from(
            s.config()
                .internal_rate_hz
                .unwrap_or(wire::INTERNAL_RATE_HZ),
        );
        let mut records = s.take_records().expect("recording channel");
        // Skip what queued before the window.
        while records.try_recv().is_ok() {}
        let window = Duration::from_secs(2);
        let t0 = Instant::now();
        let got = collect_for(&mut records, window).await;
        let host_s = t0.elapsed().as_secs_f64();
        let in_order: Vec<&Sample> = got.iter().filter(|r| r.order == Order::InOrder).collect();
        let (Some(first), Some(last)) = (in_order.first(), in_order.last()) else {
            panic!("no samples in {window:?}");
        };
        // The device's own clock: records per internal sample (ft_sequence runs at 7000/s).
        let records_span = f64::from(last.rdt_sequence.wrapping_sub(first.rdt_sequence));
        let device_s = f64::from(last.ft_sequence.wrapping_sub(first.ft_sequence)) / internal_hz;
        let device_rate_hz = records_span / device_s;
        let host_rate_hz = in_order.len() as f64 / host_s;
        println!(
            "configured {rate_hz} Hz; device clock {device_rate_hz:.1} Hz; received {host_rate_hz:.1} Hz ({} samples in {host_s:.2} s)",
            in_order.len()
        );
        assert!(
            in_order.len() as f64 >= 0.5 * rate_hz * window.as_secs_f64(),
            "only {} samples in {window:?} at {rate_hz} Hz",
            in_order.len()
        );
        // The box rounds the rate to 7000/n (up): within 5 % of the configured rate.
        assert!(
            (device_rate_hz / rate_hz - 1.0).abs() <= 0.05,
            "device-clock rate {device_rate_hz:.1} Hz vs configured {rate_hz} Hz"
        );
        assert!(
            (host_rate_hz / rate_hz - 1.0).abs() <= 0.25,
            "received {host_rate_hz:.1} Hz vs configured {rate_hz} Hz"
        );
        for r in &got {
            assert!(r.wrench.iter().all(|v| v.is_finite()), "{r:?}");
            assert!(!r.status.is_error(), "status {} in {r:?}", r.status);
        }
        if dev.is_emulator() {
            let mean = mean_wrench(&got);
            for (axis, (m, want)) in mean.iter().zip(EMULATED_WRENCH).enumerate() {
                let tol = if axis < 3 { 0.01 } else { 0.001 };
                assert!((m - want).abs() < tol, "axis {axis}: {m} vs {want}");
            }
        }
        s.shutdown().await.expect("shutdown");
        dev.close().await;
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sequence_numbers_increase_by_one() {
    bounded("sequence", async {
        let dev = NetFtUnderTest::open().await;
        let mut s = start(&dev).await;
        let step_expected = s
            .config()
            .internal_rate_hz
            .unwrap_or(wire::INTERNAL_RATE_HZ)
            / s.config().rdt_rate_hz.max(1);
        let mut records = s.take_records().expect("recording channel");
        let mut got = collect_for(&mut records, Duration::from_secs(2)).await;
        // Shutdown ends the task and closes the channel: the rest of the records and the final
        // counters then describe exactly the same stream.
        let d = s.shutdown().await.expect("shutdown");
        while let Some(r) = records.recv().await {
            got.push(r);
        }
        let c = d.counters;
        let in_order: Vec<&Sample> = got.iter().filter(|r| r.order == Order::InOrder).collect();
        let late = got.len() - in_order.len();
        assert!(in_order.len() > 100, "{} samples", in_order.len());
        let mut gaps = 0u64;
        let mut ft_steps = Vec::new();
        for w in in_order.windows(2) {
            let (a, b) = (w[0], w[1]);
            let d_rdt = wire::seq_delta(a.rdt_sequence, b.rdt_sequence);
            assert!(d_rdt > 0, "rdt_sequence not increasing: {a:?} then {b:?}");
            gaps += u64::from(d_rdt.unsigned_abs() - 1);
            let d_ft = b.ft_sequence.wrapping_sub(a.ft_sequence);
            assert!(
                d_ft > 0 && d_ft < u32::MAX / 2,
                "ft_sequence not increasing: {a:?} then {b:?}"
            );
            ft_steps.push(d_ft / d_rdt.unsigned_abs());
        }
        let n = in_order.len() as u64 + gaps;
        println!(
            "{} records in order, {gaps} missing ({:.3} %), {late} late; adapter counters {c:?}",
            in_order.len(),
            100.0 * gaps as f64 / n as f64
        );
        // The adapter's own counts agree with what it delivered.
        assert_eq!(c.in_order, in_order.len() as u64, "{c:?}");
        assert_eq!(c.late, late as u64, "{c:?}");
        assert_eq!(c.lost + c.late, gaps, "{c:?}");
        assert_eq!(c.malformed_datagrams, 0, "{c:?}");
        // ft_sequence advances by 7000 / rate per record.
        assert!(
            ft_steps.iter().all(|&st| st.abs_diff(step_expected) <= 1),
            "ft_sequence steps {:?} (expected {step_expected})",
            ft_steps
                .iter()
                .filter(|&&st| st.abs_diff(step_expected) > 1)
                .take(5)
                .collect::<Vec<_>>()
        );
        if dev.is_emulator() {
            // Loopback: no gap, no duplicate, nothing late, from 1 upward.
            assert_eq!((gaps, late), (0, 0));
            assert_eq!((c.lost, c.duplicates, c.stray), (0, 0, 0), "{c:?}");
            assert_eq!(in_order.first().map(|r| r.rdt_sequence), Some(1));
            assert!(ft_steps.iter().all(|&st| st == step_expected));
        }
        dev.close().await;
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tare_zeroes_the_reading_and_device_bias_is_stored() {
    bounded("tare", async {
        let dev = NetFtUnderTest::open().await;
        let mut s = start(&dev).await;
        let mut events = s.take_events().expect("events");
        let rate_hz = f64::from(s.config().rdt_rate_hz);
        let window = Duration::from_millis(200);
        s.tare(window).await.expect("tare");
        let (bias, samples) = timeout(WAIT, async {
            loop {
                match events.recv().await {
                    Some(Event::TareDone { bias, samples }) => return (bias, samples),
                    Some(Event::TareFailed) => panic!("tare window without samples"),
                    Some(_) => {}
                    None => panic!("events closed"),
                }
            }
        })
        .await
        .expect("tare result in time");
        println!("host tare: bias {bias:?} from {samples} samples");
        assert!(
            f64::from(samples) >= 0.5 * rate_hz * window.as_secs_f64(),
            "{samples} samples in {window:?} at {rate_hz} Hz"
        );
        // Newer samples are near zero: within the noise on the emulator, a loose bound on a real
        // box (the sensor must not be touched during the test).
        let mut latest = s.subscribe_latest();
        let mut after = Vec::new();
        timeout(WAIT, async {
            latest.mark_unchanged();
            let mut skipped = 0;
            while after.len() < 50 {
                latest.changed().await.expect("stream alive");
                let v = *latest.borrow_and_update();
                match v {
                    // A few publications may predate the tare's end.
                    Some(_) if skipped < 5 => skipped += 1,
                    Some(x) => after.push(x),
                    None => {}
                }
            }
        })
        .await
        .expect("samples after the tare");
        let mean = mean_wrench(&after);
        let (force_tol_n, torque_tol_nm) = if dev.is_emulator() {
            (0.005, 0.0005)
        } else {
            (0.5, 0.02)
        };
        for (axis, m) in mean.iter().enumerate() {
            let tol = if axis < 3 { force_tol_n } else { torque_tol_nm };
            assert!(
                m.abs() < tol,
                "axis {axis} reads {m} after the tare (bound {tol})"
            );
        }
        if let Some(mock) = &dev.mock {
            for (axis, (b, want)) in bias.iter().zip(EMULATED_WRENCH).enumerate() {
                let tol = if axis < 3 { 0.005 } else { 0.0005 };
                assert!((b - want).abs() < tol, "bias axis {axis}: {b} vs {want}");
            }
            // Device bias (RDT 0x0042), emulator only: it is stored in the box, and a real box
            // keeps it. The raw counts then read near zero.
            s.device_bias().await.expect("device bias");
            let stored = timeout(WAIT, async {
                loop {
                    let b = mock.model().lock().settings().bias_counts;
                    if b[2] != 0 {
                        return b;
                    }
                    tokio::time::sleep(Duration::from_millis(5)).await;
                }
            })
            .await
            .expect("the box stored the bias");
            let cpf = f64::from(s.config().scaling.counts_per_force);
            assert!(
                (f64::from(stored[2]) / cpf - EMULATED_WRENCH[2]).abs() < 0.02,
                "{stored:?}"
            );
            let mut raw = Vec::new();
            latest.mark_unchanged();
            timeout(WAIT, async {
                while raw.len() < 50 {
                    latest.changed().await.expect("stream alive");
                    if let Some(x) = *latest.borrow_and_update() {
                        raw.push(f64::from(x.counts[2]) / cpf);
                    }
                }
            })
            .await
            .expect("samples after the device bias");
            let tail = raw.get(10..).unwrap_or_default();
            let raw_fz = tail.iter().sum::<f64>() / tail.len().max(1) as f64;
            assert!(
                raw_fz.abs() < 0.01,
                "raw Fz {raw_fz} N after the device bias"
            );
        }
        s.shutdown().await.expect("shutdown");
        dev.close().await;
    })
    .await;
}

/// Receives one RDT datagram within `wait`; `None` when the wait elapses.
async fn recv_datagram(sock: &UdpSocket, wait: Duration) -> Option<Vec<RdtRecord>> {
    let mut buf = vec![0u8; 2048];
    match timeout(wait, sock.recv(&mut buf)).await {
        Err(_) => None,
        Ok(Err(e)) if e.kind() == std::io::ErrorKind::ConnectionRefused => {
            panic!("the box's RDT port refused the datagram: {e}")
        }
        Ok(Err(e)) => panic!("RDT receive: {e}"),
        Ok(Ok(n)) => {
            let bytes = buf.get(..n).unwrap_or_default();
            Some(
                wire::decode_datagram_vec(bytes)
                    .unwrap_or_else(|e| panic!("a malformed datagram of {n} bytes: {e}")),
            )
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stop_ends_the_stream() {
    bounded("stop", async {
        let dev = NetFtUnderTest::open().await;
        // Raw requests through the adapter's codec and socket setup: start, stop, then silence.
        let (sock, _) = transport::rdt_socket(dev.rdt_addr(), 1 << 20).expect("socket");
        sock.send(&RdtRequest::new(RdtCommand::RealTime).encode())
            .await
            .expect("start");
        let mut first = None;
        let mut records = 0usize;
        while records < 50 {
            let got = recv_datagram(&sock, WAIT)
                .await
                .unwrap_or_else(|| panic!("no RDT data within {WAIT:?} of the start request"));
            first = first.or(got.first().copied());
            records += got.len();
        }
        if dev.is_emulator() {
            assert_eq!(
                first.map(|r| r.rdt_sequence),
                Some(1),
                "a new stream starts at 1"
            );
        }
        sock.send(&RdtRequest::new(RdtCommand::Stop).encode())
            .await
            .expect("stop");
        // Drain what was in flight: a box at 7000 Hz has at most a few ms of datagrams queued.
        let rate_hz = 7000usize;
        let mut drained = 0usize;
        while recv_datagram(&sock, Duration::from_millis(100))
            .await
            .is_some()
        {
            drained += 1;
            assert!(
                drained <= rate_hz / 5,
                "still streaming {drained} datagrams after the stop"
            );
        }
        // Then nothing at all for half a second (a timeout that must elapse).
        let more = recv_datagram(&sock, Duration::from_millis(500)).await;
        assert!(more.is_none(), "a datagram after the stop: {more:?}");
        println!("stop: {records} records before, {drained} datagrams drained after");
        // A counted request stops by itself after its count.
        sock.send(
            &RdtRequest {
                command: RdtCommand::RealTime,
                sample_count: 25,
            }
            .encode(),
        )
        .await
        .expect("counted start");
        let mut counted = Vec::new();
        while let Some(got) = recv_datagram(&sock, Duration::from_millis(500)).await {
            counted.extend(got);
            assert!(
                counted.len() <= 25,
                "more than 25 records: {}",
                counted.len()
            );
        }
        assert!(
            counted.iter().all(|r| (1..=25).contains(&r.rdt_sequence)),
            "{counted:?}"
        );
        if dev.is_emulator() {
            let seqs: Vec<u32> = counted.iter().map(|r| r.rdt_sequence).collect();
            assert_eq!(seqs, (1..=25).collect::<Vec<u32>>());
        } else {
            assert!(
                counted.len() >= 20,
                "{} of 25 records arrived",
                counted.len()
            );
        }
        // The adapter's shutdown sends the stop too.
        let s = start(&dev).await;
        let d = s.shutdown().await.expect("shutdown");
        assert!(d.counters.in_order > 0);
        if let Some(mock) = &dev.mock {
            let stopped = timeout(WAIT, async {
                while mock.model().lock().is_streaming() {
                    tokio::time::sleep(Duration::from_millis(5)).await;
                }
            })
            .await;
            assert!(
                stopped.is_ok(),
                "the box kept streaming after the adapter's shutdown"
            );
            let s = mock.model().lock().injected().starts;
            assert!(s >= 3, "{s} starts served");
        }
        dev.close().await;
    })
    .await;
}
