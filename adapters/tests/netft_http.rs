//! The box's HTTP request targets: the XML pages' `?index=` and the settings CGI pages, written and
//! read back.

use palpate_adapters::netft::http::{
    CgiPage, CgiRequest, CommParam, ConfigParam, MonconParam, Request, RequestError, SettingParam,
    encode_query, parse_query,
};
use palpate_adapters::netft::wire::{ForceUnit, TorqueUnit};
use proptest::prelude::*;

fn decode(target: &str) -> Result<Request, RequestError> {
    Request::decode(target)
}

#[test]
fn targets_as_atis_pages_send_them() {
    assert_eq!(
        Request::Netftapi2 { index: None }.to_target(),
        "/netftapi2.xml"
    );
    assert_eq!(
        Request::Netftapi2 { index: Some(3) }.to_target(),
        "/netftapi2.xml?index=3"
    );
    assert_eq!(
        Request::Netftcalapi { index: Some(1) }.to_target(),
        "/netftcalapi.xml?index=1"
    );
    assert_eq!(
        CgiRequest::Comm(vec![
            CommParam::RdtRateHz(1000),
            CommParam::RdtBufferSize(8),
            CommParam::RdtEnabled(true),
        ])
        .to_target(),
        "/comm.cgi?comrdtrate=1000&comrdtbsiz=8&comrdte=1"
    );
    assert_eq!(
        CgiRequest::Setting(vec![
            SettingParam::Bias {
                axis: 2,
                counts: -5
            },
            SettingParam::UserFilter(4),
        ])
        .to_target(),
        "/setting.cgi?setbias2=-5&setuserfilter=4"
    );
    assert_eq!(
        CgiRequest::Config {
            slot: 1,
            params: vec![
                ConfigParam::Name("lbf test/1".into()),
                ConfigParam::ForceUnit(ForceUnit::Lbf),
                ConfigParam::TorqueUnit(TorqueUnit::LbfIn),
                ConfigParam::Transform {
                    axis: 5,
                    value: -0.25
                },
            ],
        }
        .to_target(),
        "/config.cgi?cfgid=1&cfgnam=lbf%20test%2F1&cfgfu=1&cfgtu=1&cfgtfx5=-0.25"
    );
    assert_eq!(
        CgiRequest::Moncon(vec![MonconParam::Enable(3)]).to_target(),
        "/moncon.cgi?setmce=3"
    );
    assert_eq!(CgiRequest::Comm(Vec::new()).to_target(), "/comm.cgi");
}

#[test]
fn hand_written_targets_decode() {
    assert_eq!(
        decode("/config.cgi?cfgid=1&cfgnam=lbf%20test&cfgfu=1&cfgtu=1&cfgcalsel=1"),
        Ok(Request::Cgi(CgiRequest::Config {
            slot: 1,
            params: vec![
                ConfigParam::Name("lbf test".into()),
                ConfigParam::ForceUnit(ForceUnit::Lbf),
                ConfigParam::TorqueUnit(TorqueUnit::LbfIn),
                ConfigParam::Calibration(1),
            ],
        }))
    );
    // `+` is a space, values are trimmed, a later cfgid is ignored, `%41` is `A`.
    assert_eq!(
        decode("/config.cgi?cfgid=+2+&cfgnam=a+b&cfgid=9&cfgtdu=3"),
        Ok(Request::Cgi(CgiRequest::Config {
            slot: 2,
            params: vec![
                ConfigParam::Name("a b".into()),
                ConfigParam::DistanceUnit("3".into()),
            ],
        }))
    );
    assert_eq!(
        decode("/setting.cgi?setbias2=%31%32&setpke=1"),
        Ok(Request::Cgi(CgiRequest::Setting(vec![
            SettingParam::Bias {
                axis: 2,
                counts: 12
            },
            SettingParam::PeakEnable("1".into()),
        ])))
    );
    // The XML pages ignore other keys; an empty query is no index.
    assert_eq!(
        decode("/netftapi2.xml?x=1&index=4&index=5"),
        Ok(Request::Netftapi2 { index: Some(4) })
    );
    assert_eq!(
        decode("/netftcalapi.xml?"),
        Ok(Request::Netftcalapi { index: None })
    );
    assert_eq!(
        decode("/comm.cgi?&&comrdte=0&"),
        Ok(Request::Cgi(CgiRequest::Comm(vec![CommParam::RdtEnabled(
            false
        )])))
    );
}

/// Asserts that `target` is refused for `key=value` on `page`.
fn invalid(page: &str, key: &str, value: &str, target: &str) {
    match decode(target) {
        Err(RequestError::InvalidValue {
            page: p,
            key: k,
            value: v,
            expected,
        }) => {
            assert_eq!((p, k.as_str(), v.as_str()), (page, key, value), "{target}");
            assert!(!expected.is_empty());
        }
        other => panic!("{target}: {other:?}"),
    }
}

#[test]
fn a_bad_query_names_the_key_or_the_value() {
    invalid("comm.cgi", "comrdtrate", "0", "/comm.cgi?comrdtrate=0");
    invalid(
        "comm.cgi",
        "comrdtrate",
        "fast",
        "/comm.cgi?comrdtbsiz=2&comrdtrate=fast",
    );
    invalid("comm.cgi", "comrdtbsiz", "41", "/comm.cgi?comrdtbsiz=41");
    invalid("comm.cgi", "comrdte", "2", "/comm.cgi?comrdte=2");
    invalid(
        "setting.cgi",
        "setuserfilter",
        "13",
        "/setting.cgi?setuserfilter=13",
    );
    invalid(
        "setting.cgi",
        "setbias0",
        "1.5",
        "/setting.cgi?setbias0=1.5",
    );
    invalid("config.cgi", "cfgfu", "7", "/config.cgi?cfgid=0&cfgfu=7");
    invalid(
        "config.cgi",
        "cfgtfx1",
        "inf",
        "/config.cgi?cfgid=0&cfgtfx1=inf",
    );
    invalid("config.cgi", "cfgid", "x", "/config.cgi?cfgid=x");
    invalid("moncon.cgi", "setmce", "65536", "/moncon.cgi?setmce=65536");
    invalid("netftapi2.xml", "index", "x", "/netftapi2.xml?index=x");

    assert_eq!(
        decode("/config.cgi?cfgfu=2"),
        Err(RequestError::MissingSlot)
    );
    // An axis is the prefix once and one digit 0..=5: anything else is a key the box does not
    // have, not an alias of one it has.
    for key in [
        "setbias6",
        "setbias",
        "setbias+2",
        "setbias02",
        "setbiassetbias2",
    ] {
        assert_eq!(
            decode(&format!("/setting.cgi?{}=1", key.replace('+', "%2B"))),
            Err(RequestError::UnknownKey {
                page: "setting.cgi",
                key: key.into()
            }),
            "{key}"
        );
    }
    for key in ["cfgtfx6", "cfgtfx+1", "cfgtfxcfgtfx1"] {
        assert_eq!(
            decode(&format!(
                "/config.cgi?cfgid=0&{}=1",
                key.replace('+', "%2B")
            )),
            Err(RequestError::UnknownKey {
                page: "config.cgi",
                key: key.into()
            }),
            "{key}"
        );
    }
    assert_eq!(
        decode("/comm.cgi?commrdtrate=500"),
        Err(RequestError::UnknownKey {
            page: "comm.cgi",
            key: "commrdtrate".into()
        })
    );
    assert_eq!(
        decode("/nope.htm?comrdtrate=1"),
        Err(RequestError::NotFound {
            path: "/nope.htm".into()
        })
    );
    // The messages name the page, the key and the value.
    let e = decode("/comm.cgi?comrdtbsiz=41").expect_err("out of range");
    assert_eq!(
        e.to_string(),
        "comm.cgi: comrdtbsiz=\"41\" is not a buffer size of 1..=40 records"
    );
    let e = decode("/moncon.cgi?setmce=1&mce=1").expect_err("unknown");
    assert_eq!(e.to_string(), "moncon.cgi: unknown parameter \"mce\"");
}

#[test]
fn queries_split_and_decode_like_a_browsers() {
    assert_eq!(
        parse_query("a=1&&b&c=%7e%2&d=x+y%20z"),
        vec![
            ("a".to_owned(), "1".to_owned()),
            ("b".to_owned(), String::new()),
            ("c".to_owned(), "~%2".to_owned()),
            ("d".to_owned(), "x y z".to_owned()),
        ]
    );
    let many = vec!["k=v"; 70].join("&");
    assert_eq!(parse_query(&many).len(), 64);
    let pairs = vec![("käse & brot".to_owned(), "a=b;c/d?".to_owned())];
    let q = encode_query(&pairs);
    assert_eq!(q, "k%C3%A4se%20%26%20brot=a%3Db%3Bc%2Fd%3F");
    assert_eq!(parse_query(&q), pairs);
    for page in CgiPage::ALL {
        assert_eq!(CgiPage::from_path(page.path()), Some(page));
        assert!(page.location().ends_with(".htm"));
    }
}

/// A text as a box stores it: no white space around it (values are read trimmed).
fn arb_text() -> impl Strategy<Value = String> {
    "[!-~äöü€]([ -~äöü€]{0,20}[!-~äöü€])?"
}

fn arb_cgi() -> impl Strategy<Value = CgiRequest> {
    let comm = prop_oneof![
        (1u32..).prop_map(CommParam::RdtRateHz),
        (1u32..=40).prop_map(CommParam::RdtBufferSize),
        any::<bool>().prop_map(CommParam::RdtEnabled),
        any::<u32>().prop_map(CommParam::MultiUnitSync),
        any::<u32>().prop_map(CommParam::EtherNetIp),
    ];
    let setting = prop_oneof![
        (0u32..=12).prop_map(SettingParam::UserFilter),
        any::<u32>().prop_map(SettingParam::ActiveConfig),
        (0u8..6, any::<i32>()).prop_map(|(axis, counts)| SettingParam::Bias { axis, counts }),
        arb_text().prop_map(SettingParam::PeakEnable),
    ];
    let config = prop_oneof![
        arb_text().prop_map(ConfigParam::Name),
        any::<u32>().prop_map(ConfigParam::Calibration),
        prop::sample::select(ForceUnit::ALL.to_vec()).prop_map(ConfigParam::ForceUnit),
        prop::sample::select(TorqueUnit::ALL.to_vec()).prop_map(ConfigParam::TorqueUnit),
        (0u8..6, -1e9f64..1e9).prop_map(|(axis, value)| ConfigParam::Transform { axis, value }),
        arb_text().prop_map(ConfigParam::DistanceUnit),
        arb_text().prop_map(ConfigParam::AngleUnit),
    ];
    prop_oneof![
        prop::collection::vec(comm, 0..8).prop_map(CgiRequest::Comm),
        prop::collection::vec(setting, 0..8).prop_map(CgiRequest::Setting),
        (any::<u32>(), prop::collection::vec(config, 0..8))
            .prop_map(|(slot, params)| CgiRequest::Config { slot, params }),
        prop::collection::vec(any::<u16>().prop_map(MonconParam::Enable), 0..8)
            .prop_map(CgiRequest::Moncon),
    ]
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

    /// Written, then read: the same request.
    #[test]
    fn written_requests_read_back(cgi in arb_cgi(), index in proptest::option::of(any::<u32>())) {
        let target = cgi.to_target();
        prop_assert_eq!(Request::decode(&target), Ok(Request::Cgi(cgi)), "{}", target);
        for page in [Request::Netftapi2 { index }, Request::Netftcalapi { index }] {
            prop_assert_eq!(Request::decode(&page.to_target()), Ok(page));
        }
    }

    /// Any target: a request or a typed error with a message, never a panic.
    #[test]
    fn arbitrary_targets_never_panic(target in "(/[a-z2.]{0,16})?(\\?[ -~]{0,60})?") {
        match Request::decode(&target) {
            Ok(r) => prop_assert!(r.to_target().starts_with('/')),
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }
}
