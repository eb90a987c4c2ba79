//! The pure Net F/T box model, alone and driven against the pure adapter link in virtual time.

use std::net::SocketAddr;
use std::time::Duration;

use adapters::netft::config::parse_netftapi2;
use adapters::netft::http::{CgiRequest, SettingParam};
use adapters::netft::link::{Event, Fault, Link, LinkConfig, LinkState};
use adapters::netft::wire::{
    self, CalInfo, RdtCommand, RdtRequest, ReadFtReply, Status, TcpCommand, WriteReply,
};
use palpate_mock_hw::netft::{
    ConstantWrench, FaultOptions, ForceSource, NetFtBox, NetFtOptions, ScriptedProfile, Window,
    rounded_rate_hz,
};

const MS: Duration = Duration::from_millis(1);
const SEC: Duration = Duration::from_secs(1);

fn peer(port: u16) -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], port))
}

fn quiet() -> NetFtOptions {
    NetFtOptions {
        noise_force_n: 0.0,
        noise_torque_nm: 0.0,
        ..NetFtOptions::default()
    }
}

fn req(cmd: RdtCommand, count: u32) -> [u8; 8] {
    RdtRequest {
        command: cmd,
        sample_count: count,
    }
    .encode()
}

/// Drains every datagram due up to `until`, stepping on the model's own deadlines.
fn drain<S: ForceSource>(
    m: &mut NetFtBox<S>,
    until: Duration,
) -> Vec<(Duration, SocketAddr, Vec<wire::RdtRecord>)> {
    let mut out = Vec::new();
    while let Some(t) = m.next_deadline() {
        if t > until {
            break;
        }
        while let Some((p, bytes)) = m.poll_datagram(t) {
            out.push((
                t,
                p,
                wire::decode_datagram_vec(&bytes).expect("valid datagram"),
            ));
        }
    }
    out
}

#[test]
fn ft_sequence_counts_at_7000_hz_from_power_up() {
    let m = NetFtBox::new(
        NetFtOptions {
            power_on: 2 * SEC,
            ..quiet()
        },
        ConstantWrench::default(),
    );
    assert_eq!(m.ft_sequence_at(2 * SEC), 0);
    assert_eq!(m.ft_sequence_at(3 * SEC), 7000);
    assert_eq!(m.ft_sequence_at(2 * SEC + 10 * MS), 70);
}

#[test]
fn real_time_stream_one_second() {
    let mut m = NetFtBox::new(quiet(), ConstantWrench([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]));
    m.handle_rdt_request(500 * MS, peer(1), &req(RdtCommand::RealTime, 0))
        .expect("valid");
    let out = drain(&mut m, 1500 * MS);
    let recs: Vec<_> = out.iter().flat_map(|(_, _, r)| r.clone()).collect();
    assert_eq!(out.len(), 7000);
    assert!(out.iter().all(|(_, p, r)| *p == peer(1) && r.len() == 1));
    for (i, w) in recs.windows(2).enumerate() {
        assert_eq!(w[1].rdt_sequence, w[0].rdt_sequence + 1, "at {i}");
        assert_eq!(w[1].ft_sequence, w[0].ft_sequence + 1, "at {i}");
    }
    assert_eq!(
        recs.first().map(|r| (r.rdt_sequence, r.ft_sequence)),
        Some((1, 3501))
    );
    assert!(
        recs.iter()
            .all(|r| r.counts == [0, 0, 1_000_000, 0, 0, 0] && r.status == Status::HEALTHY)
    );
    // Each datagram leaves at the time of its ft tick.
    let (t, _, r) = &out[0];
    assert_eq!(
        *t,
        Duration::from_nanos((u64::from(r[0].ft_sequence) * 1_000_000_000).div_ceil(7000))
    );
    assert_eq!(m.injected().records_generated, 7000);
}

#[test]
fn rate_rounds_up_to_an_integer_fraction_of_7000() {
    assert_eq!(rounded_rate_hz(7000, 150), (152, 46));
    assert_eq!(rounded_rate_hz(7000, 99), (100, 70));
    assert_eq!(rounded_rate_hz(7000, 7000), (7000, 1));
    assert_eq!(rounded_rate_hz(7000, 1), (1, 7000));
    assert_eq!(rounded_rate_hz(7000, 0), (1, 7000));
    assert_eq!(rounded_rate_hz(7000, 9000), (7000, 1));
    assert_eq!(rounded_rate_hz(7000, 3000), (3500, 2));
    let mut m = NetFtBox::new(quiet(), ConstantWrench::default());
    assert_eq!(
        m.handle_http_get(Duration::ZERO, "/comm.cgi?comrdtrate=150")
            .status,
        302
    );
    m.handle_rdt_request(Duration::ZERO, peer(1), &req(RdtCommand::RealTime, 0))
        .expect("valid");
    let out = drain(&mut m, 10 * SEC);
    // Ticks 1, 47, 93, … ≤ 70 000: 1522 records in 10 s = 152.2 Hz.
    assert_eq!(out.len(), 1522);
    let steps: Vec<u32> = out
        .windows(2)
        .map(|w| w[1].2[0].ft_sequence - w[0].2[0].ft_sequence)
        .collect();
    assert!(steps.iter().all(|s| *s == 46));
}

#[test]
fn sample_count_is_honoured() {
    let mut m = NetFtBox::new(quiet(), ConstantWrench::default());
    m.handle_rdt_request(Duration::ZERO, peer(1), &req(RdtCommand::RealTime, 10))
        .expect("valid");
    let out = drain(&mut m, SEC);
    assert_eq!(out.len(), 10);
    assert!(!m.is_streaming());
    // Buffered: the count is in datagrams.
    assert_eq!(m.handle_http_get(SEC, "/comm.cgi?comrdtbsiz=5").status, 302);
    m.handle_rdt_request(SEC, peer(1), &req(RdtCommand::Buffered, 3))
        .expect("valid");
    let out = drain(&mut m, 2 * SEC);
    assert_eq!(
        out.iter().map(|(_, _, r)| r.len()).collect::<Vec<_>>(),
        vec![5, 5, 5]
    );
    let rdts: Vec<u32> = out
        .iter()
        .flat_map(|(_, _, r)| r.iter().map(|x| x.rdt_sequence))
        .collect();
    assert_eq!(rdts, (1..=15).collect::<Vec<_>>());
}

#[test]
fn buffered_40_records_per_datagram() {
    let mut m = NetFtBox::new(
        NetFtOptions {
            rdt_buffer_size: 40,
            ..quiet()
        },
        ConstantWrench::default(),
    );
    m.handle_rdt_request(Duration::ZERO, peer(1), &req(RdtCommand::Buffered, 0))
        .expect("valid");
    let out = drain(&mut m, SEC);
    assert_eq!(out.len(), 175);
    assert!(out.iter().all(|(_, _, r)| r.len() == 40));
    let ft: Vec<u32> = out
        .iter()
        .flat_map(|(_, _, r)| r.iter().map(|x| x.ft_sequence))
        .collect();
    assert!(ft.windows(2).all(|w| w[1] == w[0] + 1));
    // Single block ignores the buffer size.
    m.handle_rdt_request(SEC, peer(1), &req(RdtCommand::SingleBlock, 0))
        .expect("valid");
    let out = drain(&mut m, SEC + 10 * MS);
    assert!(!out.is_empty() && out.iter().all(|(_, _, r)| r.len() == 1));
}

#[test]
fn last_requester_wins_and_stop() {
    let mut m = NetFtBox::new(quiet(), ConstantWrench::default());
    m.handle_rdt_request(Duration::ZERO, peer(1), &req(RdtCommand::RealTime, 0))
        .expect("valid");
    let a = drain(&mut m, 10 * MS);
    m.handle_rdt_request(10 * MS, peer(2), &req(RdtCommand::RealTime, 0))
        .expect("valid");
    let b = drain(&mut m, 20 * MS);
    assert!(a.iter().all(|(_, p, _)| *p == peer(1)) && !a.is_empty());
    assert!(b.iter().all(|(_, p, _)| *p == peer(2)) && !b.is_empty());
    assert_eq!(b[0].2[0].rdt_sequence, 1);
    assert_eq!(m.requester(), Some(peer(2)));
    m.handle_rdt_request(20 * MS, peer(1), &req(RdtCommand::Stop, 0))
        .expect("valid");
    assert!(drain(&mut m, SEC).is_empty());
    // Garbage requests are ignored and typed.
    assert!(m.handle_rdt_request(SEC, peer(1), &[1, 2, 3]).is_err());
    assert!(!m.is_streaming());
}

#[test]
fn bias_threshold_latch_and_saturation() {
    let profile = ScriptedProfile::new(vec![
        (Duration::ZERO, [0.0, 0.0, 2.0, 0.0, 0.0, 0.0]),
        (100 * MS, [0.0, 0.0, 2.0, 0.0, 0.0, 0.0]),
        (
            100 * MS + Duration::from_nanos(1),
            [0.0, 0.0, 0.5, 0.0, 0.0, 0.0],
        ),
        (200 * MS, [0.0, 0.0, 0.5, 0.0, 0.0, 0.0]),
        (
            200 * MS + Duration::from_nanos(1),
            [0.0, 0.0, 20.0, 0.0, 0.0, 0.2],
        ),
    ]);
    let mut m = NetFtBox::new(quiet(), profile);
    // Threshold 0: Fz > 65 × 15260 counts (≈0.99 N), enabled by READFT's MCEnable.
    let th = TcpCommand::WriteThreshold {
        index: 0,
        axis: 2,
        output_code: 0,
        comparison: 1,
        compare_value: 65,
    };
    let r = m
        .handle_tcp_command(Duration::ZERO, &th.encode())
        .expect("valid");
    assert_eq!(
        WriteReply::decode(&r),
        Ok(WriteReply {
            command: 3,
            status: 0
        })
    );
    let bad = TcpCommand::WriteThreshold {
        index: 16,
        axis: 2,
        output_code: 0,
        comparison: 1,
        compare_value: 65,
    };
    assert_eq!(
        WriteReply::decode(
            &m.handle_tcp_command(Duration::ZERO, &bad.encode())
                .expect("valid")
        )
        .map(|w| w.status),
        Ok(1)
    );
    let rd = m
        .handle_tcp_command(
            Duration::ZERO,
            &TcpCommand::ReadFt {
                mc_enable: 1,
                sys_commands: 0,
            }
            .encode(),
        )
        .expect("valid");
    let ft = ReadFtReply::decode(&rd).expect("reply");
    assert_eq!(ft.counts16[2], (2_000_000 / 15260) as i16);
    assert_eq!(ft.status_hi, 0x8001, "latched by the read itself");
    m.handle_rdt_request(MS, peer(1), &req(RdtCommand::RealTime, 0))
        .expect("valid");
    let out = drain(&mut m, 50 * MS);
    assert!(
        out.iter()
            .all(|(_, _, r)| r[0].status == Status::HEALTHY_LATCHED)
    );
    // Reset the latch while the condition no longer holds.
    let _ = drain(&mut m, 150 * MS);
    m.handle_rdt_request(150 * MS, peer(1), &req(RdtCommand::ResetLatch, 0))
        .expect("valid");
    let out = drain(&mut m, 190 * MS);
    assert!(
        out.iter()
            .all(|(_, _, r)| r[0].status == Status::HEALTHY && r[0].counts[2] == 500_000)
    );
    // Device bias: the current reading becomes zero.
    m.handle_rdt_request(190 * MS, peer(1), &req(RdtCommand::SetBias, 0))
        .expect("valid");
    let out = drain(&mut m, 199 * MS);
    assert!(out.iter().all(|(_, _, r)| r[0].counts == [0; 6]));
    assert_eq!(m.settings().bias_counts, [0, 0, 500_000, 0, 0, 0]);
    // Clear the bias over CGI, then saturate: Fz 20 N > 17 N and Tz 0.2 > 0.12 N·m.
    let clear = "/setting.cgi?setbias0=0&setbias1=0&setbias2=0&setbias3=0&setbias4=0&setbias5=0";
    assert_eq!(m.handle_http_get(199 * MS, clear).status, 302);
    let out = drain(&mut m, 300 * MS);
    let sat: Vec<_> = out.iter().filter(|(t, _, _)| *t > 201 * MS).collect();
    assert!(!sat.is_empty());
    for (_, _, r) in sat {
        assert!(r[0].status.is_saturated() && r[0].status.0 & Status::ERROR_SUMMARY != 0);
        assert_eq!(r[0].counts, [0, 0, 17_000_000, 0, 0, 120_000]);
    }
    assert!(m.injected().records_saturated > 0);
}

#[test]
fn web_pages_and_cgi() {
    let mut m = NetFtBox::new(quiet(), ConstantWrench::default());
    let page = m.handle_http_get(Duration::ZERO, "/netftapi2.xml");
    assert_eq!((page.status, page.content_type), (200, "text/xml"));
    insta::assert_snapshot!("netftapi2_xml", page.body);
    let cfg = parse_netftapi2(&page.body).expect("parses");
    assert_eq!(
        (
            cfg.scaling.counts_per_force,
            cfg.scaling.counts_per_torque,
            cfg.rdt_rate_hz
        ),
        (1_000_000, 1_000_000, 7000)
    );
    let cal = m.handle_http_get(Duration::ZERO, "/netftcalapi.xml?index=1");
    assert!(
        cal.body.contains("<calpn>SI-25-0.25</calpn>")
            && cal.body.contains("<calcpt>1000</calcpt>")
    );
    insta::assert_snapshot!(
        "netftcalapi_xml",
        m.handle_http_get(Duration::ZERO, "/netftcalapi.xml").body
    );
    // Settings CGI: 302 Found with a Location, and the state changes.
    let r = m.handle_http_get(Duration::ZERO, "/comm.cgi?comrdtrate=1000&comrdtbsiz=8");
    assert_eq!((r.status, r.location.as_deref()), (302, Some("/comm.htm")));
    let r = m.handle_http_get(
        Duration::ZERO,
        "/config.cgi?cfgid=1&cfgnam=lbf%20test&cfgfu=1&cfgtu=1&cfgcalsel=1",
    );
    assert_eq!(r.status, 302);
    assert_eq!(
        m.handle_http_get(Duration::ZERO, "/setting.cgi?setcfgsel=1&setuserfilter=4")
            .status,
        302
    );
    assert_eq!(
        m.handle_http_get(Duration::ZERO, "/moncon.cgi?setmce=3")
            .status,
        302
    );
    let cfg =
        parse_netftapi2(&m.handle_http_get(Duration::ZERO, "/netftapi2.xml").body).expect("parses");
    assert_eq!(
        (
            cfg.rdt_rate_hz,
            cfg.rdt_buffer_size,
            cfg.active_config,
            cfg.user_filter
        ),
        (1000, 8, Some(1), Some(4))
    );
    assert_eq!(cfg.config_name.as_deref(), Some("lbf test"));
    assert_eq!(cfg.scaling.force_unit, wire::ForceUnit::Lbf);
    let slot0 = parse_netftapi2(
        &m.handle_http_get(Duration::ZERO, "/netftapi2.xml?index=0")
            .body,
    )
    .expect("parses");
    assert_eq!(slot0.scaling.force_unit, wire::ForceUnit::N);
    assert_eq!(m.settings().mc_enable, 3);
    // READCALINFO follows the active configuration.
    let ci = CalInfo::decode(
        &m.handle_tcp_command(Duration::ZERO, &TcpCommand::ReadCalInfo.encode())
            .expect("ok"),
    )
    .expect("reply");
    assert_eq!(
        (ci.force_unit, ci.torque_unit),
        (wire::ForceUnit::Lbf, wire::TorqueUnit::LbfIn)
    );
    // Bad values are refused and change nothing.
    for bad in [
        "/comm.cgi?comrdtrate=0",
        "/comm.cgi?comrdtbsiz=41",
        "/setting.cgi?setcfgsel=99",
        "/config.cgi?cfgfu=2",
        "/netftapi2.xml?index=x",
    ] {
        assert_eq!(m.handle_http_get(Duration::ZERO, bad).status, 400, "{bad}");
    }
    assert_eq!(m.settings().rdt_rate_hz, 1000);
    // A write is applied whole or not at all, and the refusal names the key and the value: the
    // decoder's (a bad mask) and this box's own ranges (its internal rate, its 16 slots).
    let r = m.handle_http_get(Duration::ZERO, "/moncon.cgi?setmce=7&setmce=x");
    assert_eq!(r.status, 400);
    assert!(r.body.contains("setmce=\"x\""), "{}", r.body);
    assert_eq!(m.settings().mc_enable, 3);
    let r = m.handle_http_get(Duration::ZERO, "/comm.cgi?comrdtbsiz=2&comrdtrate=7001");
    assert_eq!(r.status, 400);
    assert!(
        r.body.contains("comrdtrate=\"7001\"") && r.body.contains("7000"),
        "{}",
        r.body
    );
    assert_eq!(m.settings().rdt_buffer_size, 8);
    let r = m.handle_http_get(Duration::ZERO, "/config.cgi?cfgid=16&cfgnam=x");
    assert!(
        r.status == 400 && r.body.contains("cfgid=\"16\""),
        "{}",
        r.body
    );
    // What the adapter writes, the box reads.
    let write = CgiRequest::Setting(vec![SettingParam::UserFilter(2)]).to_target();
    assert_eq!(m.handle_http_get(Duration::ZERO, &write).status, 302);
    assert_eq!(m.settings().user_filter, 2);
    assert_eq!(m.handle_http_get(Duration::ZERO, "/nope.htm").status, 404);
}

// ---------------------------------------------------------------------------------------------
// Pure world: box model + adapter link, virtual time, no sockets.
// ---------------------------------------------------------------------------------------------

struct World<S> {
    m: NetFtBox<S>,
    l: Link,
    now: Duration,
    faults: Vec<(Duration, Fault)>,
}

impl<S: ForceSource> World<S> {
    fn new(opts: NetFtOptions, source: S, link: LinkConfig) -> Self {
        let mut w = Self {
            m: NetFtBox::new(opts, source),
            l: Link::new(link, Duration::ZERO),
            now: Duration::ZERO,
            faults: Vec::new(),
        };
        w.l.start(Duration::ZERO);
        w
    }

    fn run_until(&mut self, until: Duration) {
        for _ in 0..10_000_000 {
            let mut progressed = true;
            while progressed {
                progressed = false;
                while let Some(r) = self.l.poll_transmit() {
                    let _ = self.m.handle_rdt_request(self.now, peer(9), &r);
                    progressed = true;
                }
                while let Some((p, bytes)) = self.m.poll_datagram(self.now) {
                    if p == peer(9) {
                        let _ = self.l.handle_datagram(self.now, &bytes);
                    }
                    progressed = true;
                }
                if self.l.poll_timeout().is_some_and(|t| t <= self.now) {
                    self.l.handle_timeout(self.now);
                    progressed = true;
                }
                while let Some(e) = self.l.poll_event() {
                    if let Event::Fault(f) = e {
                        self.faults.push((self.now, f));
                    }
                }
            }
            let next = [self.m.next_deadline(), self.l.poll_timeout()]
                .into_iter()
                .flatten()
                .min();
            match next {
                Some(t) if t <= until => self.now = self.now.max(t),
                _ => {
                    self.now = until;
                    return;
                }
            }
        }
        panic!("world did not reach {until:?}");
    }
}

fn quiet_link() -> LinkConfig {
    LinkConfig {
        stale_after: Some(10 * SEC),
        ..LinkConfig::default()
    }
}

fn clean_tail_then_check<S: ForceSource>(w: &mut World<S>, from: Duration) {
    // Faults off; a clean tail makes a dropped last datagram visible as a gap.
    w.m.set_faults(FaultOptions::default());
    w.run_until(from + 200 * MS);
    let i = *w.m.injected();
    let c = *w.l.counters();
    assert_eq!(c.lost, i.records_lost, "lost {c:?} {i:?}");
    assert_eq!(c.duplicates, i.records_duplicated, "dup {c:?} {i:?}");
    assert_eq!(c.late, i.records_reordered, "late {c:?} {i:?}");
    assert_eq!(
        c.malformed_datagrams,
        i.datagrams_truncated + i.datagrams_odd_length
    );
    assert_eq!(c.in_order + c.late, i.records_generated - i.records_lost);
    assert_eq!(c.datagrams, i.datagrams_sent);
}

#[test]
fn world_every_fault_knob_counts_exactly() {
    let knobs: Vec<(&str, FaultOptions)> = vec![
        (
            "drop",
            FaultOptions {
                drop_probability: 0.05,
                ..FaultOptions::seeded(1)
            },
        ),
        (
            "duplicate",
            FaultOptions {
                duplicate_probability: 0.05,
                ..FaultOptions::seeded(2)
            },
        ),
        (
            "reorder",
            FaultOptions {
                reorder_probability: 0.05,
                reorder_window: 8,
                ..FaultOptions::seeded(3)
            },
        ),
        (
            "jitter",
            FaultOptions {
                delay: MS,
                jitter: 2 * MS,
                ..FaultOptions::seeded(4)
            },
        ),
        (
            "truncate",
            FaultOptions {
                truncate_probability: 0.03,
                ..FaultOptions::seeded(5)
            },
        ),
        (
            "odd length",
            FaultOptions {
                odd_length_probability: 0.03,
                ..FaultOptions::seeded(6)
            },
        ),
        (
            "all",
            FaultOptions {
                drop_probability: 0.02,
                duplicate_probability: 0.02,
                reorder_probability: 0.02,
                truncate_probability: 0.01,
                odd_length_probability: 0.01,
                jitter: MS,
                ..FaultOptions::seeded(7)
            },
        ),
    ];
    for buffer in [1u32, 10] {
        for (name, f) in &knobs {
            let opts = NetFtOptions {
                rdt_buffer_size: buffer,
                faults: f.clone(),
                ..NetFtOptions::default()
            };
            let cmd = if buffer > 1 {
                RdtCommand::Buffered
            } else {
                RdtCommand::RealTime
            };
            let mut w = World::new(
                opts,
                ConstantWrench::default(),
                LinkConfig {
                    start_command: cmd,
                    ..quiet_link()
                },
            );
            w.run_until(2 * SEC);
            let i = *w.m.injected();
            let touched = i.records_lost + i.records_duplicated + i.records_reordered;
            assert!(
                touched > 0,
                "{name}/{buffer}: the knob injected nothing: {i:?}"
            );
            clean_tail_then_check(&mut w, 2 * SEC);
        }
    }
}

#[test]
fn world_forced_status_bits_count_exactly() {
    let f = FaultOptions {
        forced_status: 0x8000_0004,
        forced_status_window: Some(Window::new(200 * MS, 100 * MS)),
        ..FaultOptions::seeded(8)
    };
    let mut w = World::new(
        NetFtOptions {
            faults: f,
            ..NetFtOptions::default()
        },
        ConstantWrench::default(),
        quiet_link(),
    );
    w.run_until(SEC);
    let i = *w.m.injected();
    assert_eq!(i.records_forced_status, 700);
    assert_eq!(w.l.counters().error_records, 700);
    assert!(w.faults.iter().any(
        |(t, f)| matches!(f, Fault::DeviceError { status } if status.0 == 0x8000_0004)
            && *t >= 200 * MS
    ));
}

#[test]
fn world_saturation_is_a_typed_fault() {
    let src = ScriptedProfile::fz_ramp(100 * MS, 100 * MS, 30.0);
    let mut w = World::new(NetFtOptions::default(), src, quiet_link());
    w.run_until(SEC);
    assert_eq!(
        w.l.counters().saturated_records,
        w.m.injected().records_saturated
    );
    let first = w
        .faults
        .iter()
        .find(|(_, f)| matches!(f, Fault::Saturation { .. }))
        .map(|(t, _)| *t)
        .expect("saturation");
    // 17 N is reached at 100 ms + 17/30 × 100 ms.
    assert!(first > 155 * MS && first < 160 * MS, "{first:?}");
}

#[test]
fn world_stall_is_stale_within_the_bound() {
    let f = FaultOptions {
        stall: Some(Window::new(500 * MS, 300 * MS)),
        ..FaultOptions::seeded(9)
    };
    let link = LinkConfig::default();
    let bound = link.stale_bound();
    let mut w = World::new(
        NetFtOptions {
            faults: f,
            ..NetFtOptions::default()
        },
        ConstantWrench::default(),
        link,
    );
    w.run_until(2 * SEC);
    let (t, f) = *w
        .faults
        .iter()
        .find(|(_, f)| matches!(f, Fault::Stale { .. }))
        .expect("stale");
    assert!(
        t >= 500 * MS + bound - MS && t <= 500 * MS + bound,
        "stale at {t:?}"
    );
    assert!(matches!(f, Fault::Stale { silent_for } if silent_for == bound));
    assert_eq!(w.m.injected().stalls, 1);
    // The stream resumes; no record number was skipped, nothing lost.
    assert_eq!(w.l.state(), LinkState::Streaming);
    assert_eq!(w.l.counters().lost, 0);
    assert_eq!(w.l.counters().stale_events, 1);
}

#[test]
fn world_reboot_is_detected() {
    let f = FaultOptions {
        reboot_at: Some(700 * MS),
        ..FaultOptions::seeded(10)
    };
    let mut w = World::new(
        NetFtOptions {
            faults: f,
            ..NetFtOptions::default()
        },
        ConstantWrench::default(),
        LinkConfig::default(),
    );
    w.run_until(2 * SEC);
    assert_eq!(w.m.injected().reboots, 1);
    let c = *w.l.counters();
    assert_eq!(
        (c.reboots, c.stale_events, c.restarts, c.lost),
        (1, 1, 1, 0),
        "{c:?}"
    );
    let reboot = w.faults.iter().find_map(|(t, f)| match f {
        Fault::Reboot { from_ft, to_ft } => Some((*t, *from_ft, *to_ft)),
        _ => None,
    });
    let (t, from, to) = reboot.expect("reboot fault");
    assert_eq!(
        from, 4899,
        "the last record before the reboot at 700 ms (tick 4900)"
    );
    assert!(to < 7000 && t >= 740 * MS && t < 800 * MS, "{to} {t:?}");
    assert_eq!(w.l.state(), LinkState::Streaming);
}

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
        .max(1000)
}

#[derive(Debug, Clone)]
enum Op {
    Rdt(Vec<u8>),
    RdtValid(u16, u32, u16),
    Tcp(Vec<u8>),
    Http(String),
    Wait(u32),
}

fn arb_op() -> impl proptest::strategy::Strategy<Value = Op> {
    use proptest::prelude::*;
    prop_oneof![
        prop::collection::vec(any::<u8>(), 0..12).prop_map(Op::Rdt),
        (
            prop::sample::select(vec![0u16, 1, 2, 3, 4, 0x41, 0x42]),
            0u32..20,
            1u16..4
        )
            .prop_map(|(c, n, p)| Op::RdtValid(c, n, p)),
        prop::collection::vec(any::<u8>(), 20).prop_map(Op::Tcp),
        prop::sample::select(vec![
            "/netftapi2.xml",
            "/netftapi2.xml?index=3",
            "/netftapi2.xml?index=99",
            "/netftcalapi.xml?index=1",
            "/comm.cgi?comrdtrate=333",
            "/comm.cgi?comrdtbsiz=7",
            "/comm.cgi?comrdte=0",
            "/comm.cgi?comrdte=1",
            "/setting.cgi?setcfgsel=2",
            "/config.cgi?cfgid=2&cfgfu=5&cfgtu=6",
            "/setting.cgi?setbias2=%41",
            "/moncon.cgi?setmce=65535",
            "/%%%?&&==",
            "",
        ])
        .prop_map(|s| Op::Http(s.to_owned())),
        (0u32..50_000).prop_map(Op::Wait),
    ]
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(cases()))]

    /// Any sequence of requests: no panic, every datagram decodes, each stream counts from 1 in steps of one.
    #[test]
    fn hostile_requests_never_panic(ops in proptest::collection::vec(arb_op(), 1..40)) {
        let mut m = NetFtBox::new(NetFtOptions::default(), ScriptedProfile::fz_ramp(Duration::ZERO, SEC, 40.0));
        let mut now = Duration::ZERO;
        let mut last: Option<(SocketAddr, u32)> = None;
        for op in ops {
            match op {
                Op::Rdt(b) => { let _ = m.handle_rdt_request(now, peer(1), &b); }
                Op::RdtValid(c, n, p) => {
                    let mut b = [0x12, 0x34, 0, 0, 0, 0, 0, 0];
                    b[2..4].copy_from_slice(&c.to_be_bytes());
                    b[4..8].copy_from_slice(&n.to_be_bytes());
                    proptest::prop_assert!(m.handle_rdt_request(now, peer(p), &b).is_ok());
                    if RdtCommand::from_code(c).is_ok_and(|c| c.starts_stream()) { last = None; }
                }
                Op::Tcp(b) => { let _ = m.handle_tcp_command(now, &b); }
                Op::Http(t) => {
                    let r = m.handle_http_get(now, &t);
                    proptest::prop_assert!(matches!(r.status, 200 | 302 | 400 | 404));
                }
                Op::Wait(us) => now += Duration::from_micros(u64::from(us)),
            }
            while let Some((p, bytes)) = m.poll_datagram(now) {
                let recs = wire::decode_datagram_vec(&bytes);
                proptest::prop_assert!(recs.is_ok());
                for r in recs.unwrap_or_default() {
                    if let Some((lp, lr)) = last && lp == p {
                        proptest::prop_assert_eq!(r.rdt_sequence, lr + 1);
                    } else {
                        proptest::prop_assert_eq!(r.rdt_sequence, 1);
                    }
                    last = Some((p, r.rdt_sequence));
                }
            }
        }
    }
}

/// What one box put out: every datagram with the time it was polled at, and its counters.
type Run = (
    Vec<(Duration, SocketAddr, Vec<u8>)>,
    palpate_mock_hw::netft::Injected,
);

/// Polls `m` through `ops` (requests, waits) and returns what it put out.
fn run_ops(mut m: NetFtBox<ScriptedProfile>, ops: &[(u8, u32, u32)]) -> Run {
    let mut now = Duration::ZERO;
    let mut out = Vec::new();
    for &(op, arg, wait_us) in ops {
        match op {
            0 => {
                let _ = m.handle_rdt_request(now, peer(1), &req(RdtCommand::RealTime, arg % 50));
            }
            1 => {
                let _ = m.handle_rdt_request(now, peer(2), &req(RdtCommand::Buffered, arg % 50));
            }
            2 => {
                let _ = m.handle_rdt_request(now, peer(1), &req(RdtCommand::Stop, 0));
            }
            _ => {}
        }
        now += Duration::from_micros(u64::from(wait_us));
        while let Some((p, bytes)) = m.poll_datagram(now) {
            out.push((now, p, bytes));
        }
    }
    (out, *m.injected())
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(cases()))]

    /// A quiet box (no delay, stall or reboot) hands a datagram over without its release queue:
    /// the same bytes, at the same polls, with the same counters as a box whose datagrams go
    /// through the queue (a stall window far beyond the run, which changes no datagram, turns the
    /// shortcut off). Polls come late as well as on time, so several datagrams may be due at once.
    #[test]
    fn the_direct_path_matches_the_release_queue(
        ops in proptest::collection::vec((0u8..4, 0u32..100, 0u32..30_000), 1..30),
        rate_hz in proptest::sample::select(vec![100u32, 1000, 2000, 7000]),
        buffer in 1u32..12,
        seed: u64,
    ) {
        let opts = NetFtOptions {
            rdt_rate_hz: rate_hz,
            rdt_buffer_size: buffer,
            noise_seed: seed,
            ..NetFtOptions::default()
        };
        let profile = || ScriptedProfile::fz_ramp(Duration::ZERO, SEC, 40.0);
        let direct = run_ops(NetFtBox::new(opts.clone(), profile()), &ops);
        let far = Window::new(Duration::from_secs(1_000_000), SEC);
        let queued_opts = NetFtOptions {
            faults: FaultOptions { stall: Some(far), ..FaultOptions::default() },
            ..opts
        };
        let queued = run_ops(NetFtBox::new(queued_opts, profile()), &ops);
        proptest::prop_assert_eq!(direct.1, queued.1, "counters");
        proptest::prop_assert_eq!(direct.0.len(), queued.0.len(), "datagrams");
        let first_difference = direct.0.iter().zip(&queued.0).position(|(a, b)| a != b);
        proptest::prop_assert_eq!(first_difference, None, "the first datagram that differs");
    }
}

/// Promoted from a proptest regression: `comrdte=0` ends the stream and refuses new starts.
#[test]
fn rdt_disable_stops_the_stream() {
    let mut m = NetFtBox::new(quiet(), ConstantWrench::default());
    m.handle_rdt_request(Duration::ZERO, peer(1), &req(RdtCommand::SingleBlock, 0))
        .expect("valid");
    assert_eq!(
        m.handle_http_get(Duration::ZERO, "/comm.cgi?comrdte=0")
            .status,
        302
    );
    m.handle_rdt_request(Duration::ZERO, peer(1), &req(RdtCommand::SingleBlock, 0))
        .expect("valid");
    assert!(drain(&mut m, 10 * MS).is_empty());
    assert_eq!(m.injected().requests_ignored, 1);
    assert_eq!(
        m.handle_http_get(10 * MS, "/comm.cgi?comrdte=1").status,
        302
    );
    m.handle_rdt_request(10 * MS, peer(1), &req(RdtCommand::SingleBlock, 0))
        .expect("valid");
    assert_eq!(drain(&mut m, 20 * MS).len(), 70);
}
