//! Parsing the box's `netftapi2.xml` into the active configuration.

use adapters::netft::config::{ConfigError, ConfigSource, parse_netftapi2};
use adapters::netft::wire::{ForceUnit, Status, TorqueUnit};
use proptest::prelude::*;

const PAGE: &str = "<?xml version=\"1.0\"?>\r\n<netft><runstat>0x80010000</runstat><runrate>7000</runrate>\
<setcfgsel>2</setcfgsel><setuserfilter>4</setuserfilter><cfgnam>tool &amp; probe</cfgnam>\
<scfgfu>lbf</scfgfu><scfgtu>lbf-in</scfgtu><cfgcpf>1</cfgcpf><cfgcpt>1000</cfgcpt>\
<comrdtrate>152</comrdtrate><comrdtbsiz>40</comrdtbsiz></netft>";

#[test]
fn a_full_page() {
    let c = parse_netftapi2(PAGE).expect("parses");
    assert_eq!(c.source, ConfigSource::Http);
    assert_eq!(
        (c.scaling.counts_per_force, c.scaling.counts_per_torque),
        (1, 1000)
    );
    assert_eq!(
        (c.scaling.force_unit, c.scaling.torque_unit),
        (ForceUnit::Lbf, TorqueUnit::LbfIn)
    );
    assert_eq!((c.rdt_rate_hz, c.rdt_buffer_size), (152, 40));
    assert_eq!(c.runstat, Some(Status(0x8001_0000)));
    assert_eq!(
        (c.internal_rate_hz, c.user_filter, c.active_config),
        (Some(7000), Some(4), Some(2))
    );
    assert_eq!(c.config_name.as_deref(), Some("tool & probe"));
}

#[test]
fn unit_codes_when_names_are_absent() {
    let page = "<netft><cfgfu>2</cfgfu><cfgtu>4</cfgtu><cfgcpf>1000000</cfgcpf><cfgcpt>1000</cfgcpt><comrdtrate>7000</comrdtrate></netft>";
    let c = parse_netftapi2(page).expect("parses");
    assert_eq!(
        (c.scaling.force_unit, c.scaling.torque_unit),
        (ForceUnit::N, TorqueUnit::Nmm)
    );
    assert_eq!(c.rdt_buffer_size, 1);
    assert!((c.scaling.torque_nm_per_count() - 1e-6).abs() < 1e-18);
}

#[test]
fn typed_errors() {
    let missing = PAGE.replace("<cfgcpf>1</cfgcpf>", "");
    assert_eq!(
        parse_netftapi2(&missing),
        Err(ConfigError::Missing { element: "cfgcpf" })
    );
    let zero = PAGE.replace("<cfgcpf>1</cfgcpf>", "<cfgcpf>0</cfgcpf>");
    assert!(matches!(
        parse_netftapi2(&zero),
        Err(ConfigError::Invalid {
            element: "cfgcpf",
            ..
        })
    ));
    let unit = PAGE.replace("<scfgfu>lbf</scfgfu>", "<scfgfu>furlong</scfgfu>");
    assert!(matches!(
        parse_netftapi2(&unit),
        Err(ConfigError::Invalid {
            element: "scfgfu",
            ..
        })
    ));
    let rate = PAGE.replace(
        "<comrdtrate>152</comrdtrate>",
        "<comrdtrate>fast</comrdtrate>",
    );
    assert!(matches!(
        parse_netftapi2(&rate),
        Err(ConfigError::Invalid {
            element: "comrdtrate",
            ..
        })
    ));
    assert!(matches!(
        parse_netftapi2("<netft><cfgcpf>1</netft>"),
        Err(ConfigError::Xml { .. })
    ));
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

    #[test]
    fn arbitrary_pages_never_panic(s in ".{0,400}") {
        match parse_netftapi2(&s) {
            Ok(c) => prop_assert!(c.scaling.counts_per_force > 0),
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }

    #[test]
    fn mutated_pages_never_panic(cut in 0usize..400, junk in "[<>/a-z0-9&;]{0,20}") {
        let mut p: String = PAGE.chars().take(cut).collect();
        p.push_str(&junk);
        let _ = parse_netftapi2(&p);
    }
}
