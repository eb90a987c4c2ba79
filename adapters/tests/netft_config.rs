//! The box's XML pages: parsing `netftapi2.xml` into the active configuration, and writing both
//! pages as the box serves them.

use palpate_adapters::netft::config::{
    ConfigError, ConfigSource, Netftapi2Page, NetftcalapiPage, parse_netftapi2,
};
use palpate_adapters::netft::wire::{
    AngleUnit, DistanceUnit, ForceUnit, Scaling, Status, TorqueUnit,
};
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

// ---------------------------------------------------------------------------------------------
// Writing the pages: what the box serves reads back as the configuration it holds.
// ---------------------------------------------------------------------------------------------

fn page() -> Netftapi2Page {
    Netftapi2Page {
        runstat: Status(0x8001_0000),
        internal_rate_hz: 7000,
        counts: [-3125, 0, 1_000_000, 7, -1, i32::MIN],
        active_config: 2,
        user_filter: 4,
        bias_counts: [0, 0, 500_000, 0, 0, 0],
        mc_enable: 3,
        config_name: "tool & <probe>".into(),
        calibration: 1,
        calibration_serial: "FT24094".into(),
        scaling: Scaling {
            counts_per_force: 1,
            counts_per_torque: 1000,
            force_unit: ForceUnit::Lbf,
            torque_unit: TorqueUnit::LbfIn,
        },
        transform: [0.0, -1.5, 12.25, 90.0, 0.0, 1e-9],
        transform_distance_unit: DistanceUnit::Millimetre,
        transform_angle_unit: AngleUnit::Degrees,
        max_rating: [12.0, 12.0, 17.0, 0.12, 0.12, 0.12],
        rdt_enabled: true,
        rdt_rate_hz: 152,
        rdt_buffer_size: 40,
        net_ip: "192.168.1.1".into(),
        hw_addr: "00:16:BD:00:00:17".into(),
        board_serial: "3240".into(),
        board_version: "2.2.59".into(),
        product_name: "Net F/T".into(),
    }
}

#[test]
fn a_written_page_reads_back_as_its_configuration() {
    let p = page();
    let xml = p.to_xml();
    assert!(xml.starts_with("<?xml version=\"1.0\" encoding=\"ISO-8859-1\"?>\r\n<netft>\r\n"));
    assert!(xml.ends_with("</netft>\r\n"));
    // Escaped text, `;`-joined lists, the status in hex, units by code and by name.
    for element in [
        "<cfgnam>tool &amp; &lt;probe&gt;</cfgnam>\r\n",
        "<runstat>0x80010000</runstat>\r\n",
        "<runft>-3125;0;1000000;7;-1;-2147483648</runft>\r\n",
        "<cfgtfx>0;-1.5;12.25;90;0;0.000000001</cfgtfx>\r\n",
        "<cfgfu>1</cfgfu>\r\n<cfgtu>1</cfgtu>\r\n<scfgfu>lbf</scfgfu>\r\n<scfgtu>lbf-in</scfgtu>\r\n",
        "<cfgtdu>3</cfgtdu>\r\n<cfgtau>1</cfgtau>\r\n<scfgtdu>mm</scfgtdu>\r\n<scfgtau>degrees</scfgtau>\r\n",
        "<comrdte>1</comrdte>\r\n",
    ] {
        assert!(xml.contains(element), "{element:?} in {xml}");
    }
    assert_eq!(parse_netftapi2(&xml), Ok(p.device_config()));
    let c = p.device_config();
    assert_eq!(c.config_name.as_deref(), Some("tool & <probe>"));
    assert_eq!((c.rdt_rate_hz, c.rdt_buffer_size), (152, 40));
    assert_eq!(c.runstat, Some(Status(0x8001_0000)));
}

#[test]
fn the_calibration_page_is_in_the_calibrations_units() {
    let xml = NetftcalapiPage {
        serial: "FT24093".into(),
        part: "SI-12-0.12".into(),
        counts_per_force: 1_000_000,
        counts_per_torque: 1000,
        force_unit: ForceUnit::N,
        torque_unit: TorqueUnit::Nmm,
        date: "2026-01-15".into(),
        max_rating: [12.0, 12.0, 17.0, 120.0, 120.0, 120.0],
    }
    .to_xml();
    assert_eq!(
        xml,
        "<?xml version=\"1.0\" encoding=\"ISO-8859-1\"?>\r\n<netftCalibration>\r\n\
         <calsn>FT24093</calsn>\r\n<calpn>SI-12-0.12</calpn>\r\n<calcpf>1000000</calcpf>\r\n\
         <calcpt>1000</calcpt>\r\n<scalfu>N</scalfu>\r\n<scaltu>Nmm</scaltu>\r\n<calfu>2</calfu>\r\n\
         <caltu>4</caltu>\r\n<caldt>2026-01-15</caldt>\r\n<calmr>12;12;17;120;120;120</calmr>\r\n\
         </netftCalibration>\r\n"
    );
    // It is not a configuration page: the adapter's reader refuses it.
    assert_eq!(
        parse_netftapi2(&xml),
        Err(ConfigError::Missing { element: "cfgcpf" })
    );
}

fn arb_scaling() -> impl Strategy<Value = Scaling> {
    (
        1u32..,
        1u32..,
        prop::sample::select(ForceUnit::ALL.to_vec()),
        prop::sample::select(TorqueUnit::ALL.to_vec()),
    )
        .prop_map(
            |(counts_per_force, counts_per_torque, force_unit, torque_unit)| Scaling {
                counts_per_force,
                counts_per_torque,
                force_unit,
                torque_unit,
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases()))]

    /// Any page the box can hold (a stored name has no surrounding white space, the rate is
    /// 1..=100 MHz): written, then read, gives its configuration.
    #[test]
    fn written_pages_read_back(
        scaling in arb_scaling(),
        name in "[!-~äöü€]([ -~äöü€]{0,30}[!-~äöü€])?",
        runstat in any::<u32>(),
        rates in (1u32..=100_000_000, 0u32..=40, any::<u32>()),
        slots in (any::<u32>(), 0u32..=12, any::<u32>()),
        counts in any::<[i32; 6]>(),
        transform in prop::array::uniform6(-1e6f64..1e6),
        rdt_enabled in any::<bool>(),
    ) {
        let (rdt_rate_hz, rdt_buffer_size, internal_rate_hz) = rates;
        let (active_config, user_filter, calibration) = slots;
        let p = Netftapi2Page {
            runstat: Status(runstat),
            internal_rate_hz,
            counts,
            active_config,
            user_filter,
            calibration,
            config_name: name,
            scaling,
            transform,
            rdt_enabled,
            rdt_rate_hz,
            rdt_buffer_size,
            ..page()
        };
        prop_assert_eq!(parse_netftapi2(&p.to_xml()), Ok(p.device_config()));
    }
}
