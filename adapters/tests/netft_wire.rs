//! Net F/T wire codec: pinned hex vectors (insta), round trips and hostile bytes (proptest).

use palpate_adapters::netft::wire::{
    self, AngleUnit, CalInfo, DistanceUnit, ForceUnit, RdtCommand, RdtRecord, RdtRequest,
    ReadFtReply, Scaling, Status, TcpCommand, TorqueUnit, WireError, WriteReply,
};
use proptest::prelude::*;

fn hex(b: &[u8]) -> String {
    b.iter()
        .map(|x| format!("{x:02X}"))
        .collect::<Vec<_>>()
        .join(" ")
}

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
        .max(1000)
}

#[test]
fn reference_vectors_from_the_protocol_notes() {
    // Vectors computed independently in shared/reference/netft.md §1.1, §1.2, §2.2.
    assert_eq!(
        hex(&RdtRequest::new(RdtCommand::RealTime).encode()),
        "12 34 00 02 00 00 00 00"
    );
    assert_eq!(
        hex(&RdtRequest::new(RdtCommand::Stop).encode()),
        "12 34 00 00 00 00 00 00"
    );
    assert_eq!(
        hex(&RdtRequest {
            command: RdtCommand::Buffered,
            sample_count: 1000
        }
        .encode()),
        "12 34 00 03 00 00 03 E8"
    );
    assert_eq!(
        hex(&RdtRequest::new(RdtCommand::SetBias).encode()),
        "12 34 00 42 00 00 00 00"
    );
    assert_eq!(
        hex(&RdtRequest::new(RdtCommand::ResetLatch).encode()),
        "12 34 00 41 00 00 00 00"
    );
    let rec = RdtRecord {
        rdt_sequence: 1,
        ft_sequence: 123_456,
        status: Status(0x8001_0000),
        counts: [-3125, 0, 1_000_000, 0, 0, -1],
    };
    assert_eq!(
        hex(&rec.encode()),
        "00 00 00 01 00 01 E2 40 80 01 00 00 FF FF F3 CB 00 00 00 00 00 0F 42 40 00 00 00 00 00 00 00 00 FF FF FF FF"
    );
    let cal = CalInfo {
        force_unit: ForceUnit::N,
        torque_unit: TorqueUnit::Nm,
        counts_per_force: 1_000_000,
        counts_per_torque: 1_000_000,
        scale_factors: [1; 6],
    };
    assert_eq!(
        hex(&cal.encode()),
        "12 34 02 03 00 0F 42 40 00 0F 42 40 00 01 00 01 00 01 00 01 00 01 00 01"
    );
    let mut bias = vec![0u8; 18];
    bias.extend([0, 1]);
    assert_eq!(
        TcpCommand::ReadFt {
            mc_enable: 0,
            sys_commands: wire::SYS_BIAS
        }
        .encode()
        .to_vec(),
        bias
    );
    let ft = ReadFtReply {
        status_hi: 0x8001,
        counts16: [0, 0, 1000, 0, 0, -1],
    };
    assert_eq!(
        hex(&ft.encode()),
        "12 34 80 01 00 00 00 00 03 E8 00 00 00 00 FF FF"
    );
    assert_eq!(
        hex(&WriteReply {
            command: 2,
            status: 0
        }
        .encode()),
        "12 34 02 00"
    );
}

#[test]
fn every_rdt_request_is_pinned() {
    let mut out = String::new();
    for cmd in RdtCommand::ALL {
        for count in [0u32, 1, 1000] {
            let bytes = RdtRequest {
                command: cmd,
                sample_count: count,
            }
            .encode();
            out.push_str(&format!("{cmd:?} count={count}: {}\n", hex(&bytes)));
        }
    }
    insta::assert_snapshot!("rdt_requests", out);
}

#[test]
fn records_and_datagrams_are_pinned() {
    let a = RdtRecord {
        rdt_sequence: 1,
        ft_sequence: 7,
        status: Status::HEALTHY,
        counts: [1, -1, 2, -2, 3, -3],
    };
    let b = RdtRecord {
        rdt_sequence: u32::MAX,
        ft_sequence: 0,
        status: Status(Status::ERROR_SUMMARY | Status::SATURATION),
        counts: [i32::MIN, i32::MAX, 0, 0, 0, 0],
    };
    let dgram = wire::encode_datagram(&[a, b]);
    let out = format!(
        "record a: {}\nrecord b: {}\ndatagram(a,b) len={}: {}\n",
        hex(&a.encode()),
        hex(&b.encode()),
        dgram.len(),
        hex(&dgram)
    );
    insta::assert_snapshot!("rdt_records", out);
}

#[test]
fn every_tcp_command_and_reply_is_pinned() {
    let cmds = [
        TcpCommand::ReadFt {
            mc_enable: 0,
            sys_commands: 0,
        },
        TcpCommand::ReadFt {
            mc_enable: 0x0003,
            sys_commands: wire::SYS_BIAS | wire::SYS_CLEAR_LATCH,
        },
        TcpCommand::ReadCalInfo,
        TcpCommand::WriteTransform {
            dist_units: DistanceUnit::Millimetre,
            angle_units: AngleUnit::Degrees,
            transform_x100: [100, -100, 2550, 0, 0, 9000],
        },
        TcpCommand::WriteThreshold {
            index: 2,
            axis: 2,
            output_code: 1,
            comparison: 1,
            compare_value: 655,
        },
        TcpCommand::WriteThreshold {
            index: 15,
            axis: 5,
            output_code: 0,
            comparison: -1,
            compare_value: -20,
        },
    ];
    let mut out = String::new();
    for c in cmds {
        out.push_str(&format!("{c:?}\n  {}\n", hex(&c.encode())));
    }
    let replies: [(&str, Vec<u8>); 4] = [
        (
            "READFT reply",
            ReadFtReply {
                status_hi: 0x8002,
                counts16: [1, -2, 1114, 0, -7, 13],
            }
            .encode()
            .to_vec(),
        ),
        (
            "READCALINFO reply (Nano17 mock)",
            CalInfo {
                force_unit: ForceUnit::N,
                torque_unit: TorqueUnit::Nm,
                counts_per_force: 1_000_000,
                counts_per_torque: 1_000_000,
                scale_factors: [15260, 15260, 15260, 92, 92, 92],
            }
            .encode()
            .to_vec(),
        ),
        (
            "WRITETRANSFORM reply",
            WriteReply {
                command: 2,
                status: 0,
            }
            .encode()
            .to_vec(),
        ),
        (
            "WRITETHRESHOLD reply (rejected)",
            WriteReply {
                command: 3,
                status: 1,
            }
            .encode()
            .to_vec(),
        ),
    ];
    for (name, r) in replies {
        out.push_str(&format!("{name}\n  {}\n", hex(&r)));
    }
    insta::assert_snapshot!("tcp_messages", out);
}

#[test]
fn datagram_length_rules() {
    assert!(matches!(
        wire::decode_datagram(&[]),
        Err(WireError::Length { len_bytes: 0, .. })
    ));
    assert!(matches!(
        wire::decode_datagram(&[0; 35]),
        Err(WireError::Length { len_bytes: 35, .. })
    ));
    assert!(matches!(
        wire::decode_datagram(&[0; 37]),
        Err(WireError::Length { len_bytes: 37, .. })
    ));
    assert_eq!(
        wire::decode_datagram(&[0; 36 * 40]).map(|r| r.len()),
        Ok(40)
    );
    assert!(matches!(
        RdtRequest::decode(&[0x12, 0x35, 0, 2, 0, 0, 0, 0]),
        Err(WireError::Header { found: 0x1235, .. })
    ));
    assert_eq!(
        RdtRequest::decode(&[0x12, 0x34, 0, 5, 0, 0, 0, 0]),
        Err(WireError::RdtCommand { code: 5 })
    );
    assert_eq!(
        TcpCommand::decode(&[9; 20]),
        Err(WireError::TcpCommand { code: 9 })
    );
}

#[test]
fn status_bits_and_health() {
    assert!(Status(0).is_healthy());
    assert!(Status(0x8001_0000).is_healthy());
    assert!(!Status(0x8001_0000).is_error());
    assert!(Status(0x8001_0000).is_latched());
    let sat = Status(0x8002_0000);
    assert!(!sat.is_healthy() && sat.is_saturated() && sat.is_error() && !sat.has_device_error());
    let cpu = Status(0xC000_0000);
    assert!(cpu.has_device_error() && !cpu.is_saturated());
    assert_eq!(
        sat.names(),
        vec!["error summary", "transducer saturation or A/D error"]
    );
    insta::assert_snapshot!(
        "status_display",
        format!(
            "{}\n{}\n{}",
            Status(0),
            Status(0x8001_0000),
            Status(0xC002_0004)
        )
    );
}

#[test]
fn scaling_to_si() {
    let s = Scaling::default();
    let si = s.to_si(&[1_000_000, -3125, 17_000_000, 120_000, 0, -1]);
    let want = [1.0, -0.003_125, 17.0, 0.12, 0.0, -1e-6];
    for (a, b) in si.iter().zip(want) {
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    }
    let lbf = Scaling {
        counts_per_force: 1,
        counts_per_torque: 1000,
        force_unit: ForceUnit::Lbf,
        torque_unit: TorqueUnit::Nmm,
    };
    let si = lbf.to_si(&[2, 0, 0, 5000, 0, 0]);
    assert!((si[0] - 8.896_443_230_521).abs() < 1e-9);
    assert!((si[3] - 0.005).abs() < 1e-12);
    let cal = CalInfo {
        force_unit: ForceUnit::N,
        torque_unit: TorqueUnit::Nm,
        counts_per_force: 1_000_000,
        counts_per_torque: 1_000_000,
        scale_factors: [15260, 15260, 15260, 92, 92, 92],
    };
    let r = cal.readft_to_si(&[0, 0, 1000, 1000, 0, 0]);
    assert!((r[2] - 15.26).abs() < 1e-9 && (r[3] - 0.092).abs() < 1e-12);
}

fn arb_command() -> impl Strategy<Value = RdtCommand> {
    prop::sample::select(RdtCommand::ALL.to_vec())
}

fn arb_record() -> impl Strategy<Value = RdtRecord> {
    (
        any::<u32>(),
        any::<u32>(),
        any::<u32>(),
        prop::array::uniform6(any::<i32>()),
    )
        .prop_map(|(r, f, s, c)| RdtRecord {
            rdt_sequence: r,
            ft_sequence: f,
            status: Status(s),
            counts: c,
        })
}

fn arb_tcp() -> impl Strategy<Value = TcpCommand> {
    let dist = prop::sample::select(vec![
        DistanceUnit::Inch,
        DistanceUnit::Foot,
        DistanceUnit::Millimetre,
        DistanceUnit::Centimetre,
        DistanceUnit::Metre,
    ]);
    let ang = prop::sample::select(vec![AngleUnit::Degrees, AngleUnit::Radians]);
    prop_oneof![
        (any::<u16>(), any::<u16>()).prop_map(|(m, s)| TcpCommand::ReadFt {
            mc_enable: m,
            sys_commands: s
        }),
        Just(TcpCommand::ReadCalInfo),
        (dist, ang, prop::array::uniform6(any::<i16>())).prop_map(|(d, a, t)| {
            TcpCommand::WriteTransform {
                dist_units: d,
                angle_units: a,
                transform_x100: t,
            }
        }),
        (
            any::<u8>(),
            0u8..6,
            any::<u8>(),
            prop::bool::ANY,
            any::<i16>()
        )
            .prop_map(|(i, ax, o, gt, v)| {
                TcpCommand::WriteThreshold {
                    index: i,
                    axis: ax,
                    output_code: o,
                    comparison: if gt { 1 } else { -1 },
                    compare_value: v,
                }
            }),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases()))]

    #[test]
    fn rdt_request_round_trip(cmd in arb_command(), count in any::<u32>()) {
        let r = RdtRequest { command: cmd, sample_count: count };
        prop_assert_eq!(RdtRequest::decode(&r.encode()), Ok(r));
    }

    #[test]
    fn datagram_round_trip(recs in prop::collection::vec(arb_record(), 1..=40)) {
        let bytes = wire::encode_datagram(&recs);
        prop_assert_eq!(bytes.len(), recs.len() * 36);
        prop_assert_eq!(wire::decode_datagram_vec(&bytes), Ok(recs));
    }

    #[test]
    fn tcp_command_round_trip(c in arb_tcp()) {
        prop_assert_eq!(TcpCommand::decode(&c.encode()), Ok(c));
    }

    #[test]
    fn tcp_replies_round_trip(st in any::<u16>(), c16 in prop::array::uniform6(any::<i16>()),
                              fu in 1u8..=6, tu in 1u8..=6, cpf in any::<u32>(), cpt in any::<u32>(),
                              sf in prop::array::uniform6(any::<u16>()), cmd in any::<u8>(), ws in any::<u8>()) {
        let ft = ReadFtReply { status_hi: st, counts16: c16 };
        prop_assert_eq!(ReadFtReply::decode(&ft.encode()), Ok(ft));
        let cal = CalInfo {
            force_unit: ForceUnit::from_code(fu).unwrap_or(ForceUnit::N),
            torque_unit: TorqueUnit::from_code(tu).unwrap_or(TorqueUnit::Nm),
            counts_per_force: cpf, counts_per_torque: cpt, scale_factors: sf,
        };
        prop_assert_eq!(CalInfo::decode(&cal.encode()), Ok(cal));
        let w = WriteReply { command: cmd, status: ws };
        prop_assert_eq!(WriteReply::decode(&w.encode()), Ok(w));
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..1600)) {
        // Each decoder returns Ok or a typed error; check the typed error names the length rule.
        match wire::decode_datagram(&bytes) {
            Ok(it) => prop_assert_eq!(it.len() * 36, bytes.len()),
            Err(WireError::Length { len_bytes, .. }) => prop_assert_eq!(len_bytes, bytes.len()),
            Err(e) => prop_assert!(false, "unexpected error {e:?}"),
        }
        let _ = RdtRequest::decode(&bytes);
        let _ = TcpCommand::decode(&bytes);
        let _ = ReadFtReply::decode(&bytes);
        let _ = CalInfo::decode(&bytes);
        let _ = WriteReply::decode(&bytes);
        let _ = RdtRecord::decode(&bytes);
    }

    #[test]
    fn fixed_length_garbage_gives_typed_errors(b8 in prop::array::uniform8(any::<u8>()), b20 in prop::collection::vec(any::<u8>(), 20)) {
        match RdtRequest::decode(&b8) {
            Ok(r) => prop_assert_eq!(r.encode(), b8),
            Err(WireError::Header { found, .. }) => prop_assert_eq!(found, u16::from_be_bytes([b8[0], b8[1]])),
            Err(WireError::RdtCommand { code }) => prop_assert_eq!(code, u16::from_be_bytes([b8[2], b8[3]])),
            Err(e) => prop_assert!(false, "unexpected {e:?}"),
        }
        match TcpCommand::decode(&b20) {
            Ok(c) => prop_assert_eq!(c.code(), b20[0]),
            Err(WireError::TcpCommand { code }) => prop_assert!(code > 3),
            Err(WireError::Field { .. }) => prop_assert!(b20[0] == 2 || b20[0] == 3),
            Err(e) => prop_assert!(false, "unexpected {e:?}"),
        }
    }

    #[test]
    fn counts_si_round_trip(counts in prop::array::uniform6(-100_000_000i32..100_000_000)) {
        let s = Scaling::default();
        prop_assert_eq!(s.to_counts(&s.to_si(&counts)), counts);
    }
}
