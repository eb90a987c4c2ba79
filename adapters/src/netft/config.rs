//! The box's XML pages, both ways (pure): reading `netftapi2.xml` into the active device
//! configuration, as ATI's own software does, and writing `netftapi2.xml` and `netftcalapi.xml` as
//! the box serves them (the emulator's pages are these writers' output).
//!
//! Source order of the adapter's configuration: a caller's override, else `GET /netftapi2.xml`
//! (`cfgcpf`, `cfgcpt`, `scfgfu`, `scfgtu`, `comrdtrate`, `comrdtbsiz`, `runstat`, …), else the TCP
//! 49151 READCALINFO reply. The calibration page's `calcpf`/`calcpt` is never used for scaling (it is
//! in the calibration's units, N-mm on a Nano17), so the adapter writes that page but never reads it.
//!
//! Both pages are flat: an XML declaration, one root element, one leaf element per line (`\r\n`),
//! lists joined with `;`, `&`, `<` and `>` escaped.

use std::fmt::Write as _;

use thiserror::Error;

use super::wire::{AngleUnit, CalInfo, DistanceUnit, ForceUnit, Scaling, Status, TorqueUnit};

/// Where a [`DeviceConfig`] came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum ConfigSource {
    /// Given by the caller.
    Override,
    /// Read from `netftapi2.xml`.
    Http,
    /// Read with TCP READCALINFO (rate and buffer size assumed).
    TcpCalInfo,
}

impl std::fmt::Display for ConfigSource {
    /// Where the configuration came from, in words.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Http => "HTTP (netftapi2.xml)",
            Self::TcpCalInfo => "TCP READCALINFO (rate assumed)",
            Self::Override => "the caller's override",
        })
    }
}

/// The active configuration of the box.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DeviceConfig {
    /// Counts → N and N·m.
    pub scaling: Scaling,
    /// RDT output rate (`comrdtrate`).
    pub rdt_rate_hz: u32,
    /// Records per buffered datagram (`comrdtbsiz`).
    pub rdt_buffer_size: u32,
    /// Box-level status (`runstat`), if read.
    pub runstat: Option<Status>,
    /// Internal rate (`runrate`), if read.
    pub internal_rate_hz: Option<u32>,
    /// Low-pass filter code (`setuserfilter`), if read.
    pub user_filter: Option<u32>,
    /// Active configuration slot (`setcfgsel`, 0-based), if read.
    pub active_config: Option<u32>,
    /// Configuration name (`cfgnam`), if read.
    pub config_name: Option<String>,
    /// Where this came from.
    pub source: ConfigSource,
}

impl DeviceConfig {
    /// A configuration from a READCALINFO reply; rate and buffer size are assumed.
    #[must_use]
    pub fn from_calinfo(cal: &CalInfo, assumed_rate_hz: u32) -> Self {
        Self {
            scaling: cal.scaling(),
            rdt_rate_hz: assumed_rate_hz,
            rdt_buffer_size: 1,
            runstat: None,
            internal_rate_hz: None,
            user_filter: None,
            active_config: None,
            config_name: None,
            source: ConfigSource::TcpCalInfo,
        }
    }

    /// A configuration for the override slot.
    #[must_use]
    pub const fn overridden(scaling: Scaling, rdt_rate_hz: u32, rdt_buffer_size: u32) -> Self {
        Self {
            scaling,
            rdt_rate_hz,
            rdt_buffer_size,
            runstat: None,
            internal_rate_hz: None,
            user_filter: None,
            active_config: None,
            config_name: None,
            source: ConfigSource::Override,
        }
    }
}

/// Why a configuration page could not be used.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// Not well-formed XML.
    #[error("netftapi2.xml: XML error at byte {position}: {reason}")]
    Xml {
        /// Byte offset.
        position: u64,
        /// The parser's message.
        reason: String,
    },
    /// A required element is missing.
    #[error("netftapi2.xml: missing element <{element}>")]
    Missing {
        /// The element name.
        element: &'static str,
    },
    /// An element has an unusable value.
    #[error("netftapi2.xml: element <{element}> has invalid value {value:?}")]
    Invalid {
        /// The element name.
        element: &'static str,
        /// The text found.
        value: String,
    },
}

/// Reads all leaf elements `<name>text</name>` of a flat XML page (bounded to 4096 entries).
pub fn xml_leaves(xml: &str) -> Result<Vec<(String, String)>, ConfigError> {
    use quick_xml::events::Event;
    let mut reader = quick_xml::Reader::from_str(xml);
    let mut out = Vec::new();
    let mut current: Option<(String, String)> = None;
    loop {
        let ev = reader.read_event().map_err(|e| ConfigError::Xml {
            position: reader.buffer_position(),
            reason: e.to_string(),
        })?;
        match ev {
            Event::Start(s) => {
                current = Some((s.local_name().into_inner().to_owned(), String::new()));
            }
            Event::Text(t) => {
                if let Some((_, text)) = current.as_mut() {
                    text.push_str(t.as_ref());
                }
            }
            Event::GeneralRef(r) => {
                if let Some((_, text)) = current.as_mut() {
                    let name: &str = r.as_ref();
                    let resolved = match name {
                        "amp" => Some('&'),
                        "lt" => Some('<'),
                        "gt" => Some('>'),
                        "quot" => Some('"'),
                        "apos" => Some('\''),
                        _ => r.resolve_char_ref().ok().flatten(),
                    };
                    if let Some(c) = resolved {
                        text.push(c);
                    }
                }
            }
            Event::End(_) => {
                if let Some((name, text)) = current.take() {
                    out.push((name, text.trim().to_owned()));
                }
            }
            Event::Eof => break,
            _ => {}
        }
        if out.len() >= 4096 {
            break;
        }
    }
    Ok(out)
}

fn find<'a>(leaves: &'a [(String, String)], name: &str) -> Option<&'a str> {
    leaves
        .iter()
        .find(|(n, _)| n == name)
        .map(|(_, v)| v.as_str())
}

fn parse_u32(
    leaves: &[(String, String)],
    element: &'static str,
) -> Result<Option<u32>, ConfigError> {
    let Some(v) = find(leaves, element) else {
        return Ok(None);
    };
    let t = v.trim();
    let parsed = if let Some(hex) = t.strip_prefix("0x").or_else(|| t.strip_prefix("0X")) {
        u32::from_str_radix(hex, 16).ok()
    } else {
        t.parse::<u32>().ok()
    };
    parsed.map(Some).ok_or_else(|| ConfigError::Invalid {
        element,
        value: v.to_owned(),
    })
}

fn required_u32(leaves: &[(String, String)], element: &'static str) -> Result<u32, ConfigError> {
    parse_u32(leaves, element)?.ok_or(ConfigError::Missing { element })
}

/// Parses a `netftapi2.xml` page into the active configuration.
pub fn parse_netftapi2(xml: &str) -> Result<DeviceConfig, ConfigError> {
    let leaves = xml_leaves(xml)?;
    let counts_per_force = required_u32(&leaves, "cfgcpf")?;
    let counts_per_torque = required_u32(&leaves, "cfgcpt")?;
    if counts_per_force == 0 {
        return Err(ConfigError::Invalid {
            element: "cfgcpf",
            value: "0".into(),
        });
    }
    if counts_per_torque == 0 {
        return Err(ConfigError::Invalid {
            element: "cfgcpt",
            value: "0".into(),
        });
    }
    let force_unit = match find(&leaves, "scfgfu") {
        Some(s) => ForceUnit::from_name(s).ok_or_else(|| ConfigError::Invalid {
            element: "scfgfu",
            value: s.into(),
        })?,
        None => match parse_u32(&leaves, "cfgfu")? {
            Some(c) => ForceUnit::from_code(u8::try_from(c).unwrap_or(0)).map_err(|_| {
                ConfigError::Invalid {
                    element: "cfgfu",
                    value: c.to_string(),
                }
            })?,
            None => return Err(ConfigError::Missing { element: "scfgfu" }),
        },
    };
    let torque_unit = match find(&leaves, "scfgtu") {
        Some(s) => TorqueUnit::from_name(s).ok_or_else(|| ConfigError::Invalid {
            element: "scfgtu",
            value: s.into(),
        })?,
        None => match parse_u32(&leaves, "cfgtu")? {
            Some(c) => TorqueUnit::from_code(u8::try_from(c).unwrap_or(0)).map_err(|_| {
                ConfigError::Invalid {
                    element: "cfgtu",
                    value: c.to_string(),
                }
            })?,
            None => return Err(ConfigError::Missing { element: "scfgtu" }),
        },
    };
    let rdt_rate_hz = required_u32(&leaves, "comrdtrate")?;
    if !(1..=100_000_000).contains(&rdt_rate_hz) {
        return Err(ConfigError::Invalid {
            element: "comrdtrate",
            value: rdt_rate_hz.to_string(),
        });
    }
    let rdt_buffer_size = parse_u32(&leaves, "comrdtbsiz")?.unwrap_or(1).max(1);
    Ok(DeviceConfig {
        scaling: Scaling {
            counts_per_force,
            counts_per_torque,
            force_unit,
            torque_unit,
        },
        rdt_rate_hz,
        rdt_buffer_size,
        runstat: parse_u32(&leaves, "runstat")?.map(Status),
        internal_rate_hz: parse_u32(&leaves, "runrate")?,
        user_filter: parse_u32(&leaves, "setuserfilter")?,
        active_config: parse_u32(&leaves, "setcfgsel")?,
        config_name: find(&leaves, "cfgnam").map(str::to_owned),
        source: ConfigSource::Http,
    })
}

/// Everything the box writes on its `netftapi2.xml` page for one configuration slot: the input of
/// [`Netftapi2Page::to_xml`], read back by [`parse_netftapi2`] (what it reads is
/// [`Netftapi2Page::device_config`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Netftapi2Page {
    /// Box-level status (`runstat`, written `0x%08X`).
    pub runstat: Status,
    /// Internal sample rate (`runrate`).
    pub internal_rate_hz: u32,
    /// The current reading in counts, bias removed (`runft`).
    pub counts: [i32; 6],
    /// Active configuration slot, 0-based (`setcfgsel`).
    pub active_config: u32,
    /// Low-pass filter code (`setuserfilter`).
    pub user_filter: u32,
    /// Bias in counts (`setbias`).
    pub bias_counts: [i32; 6],
    /// Enabled monitor conditions (`setmce`).
    pub mc_enable: u16,
    /// Name of the slot shown (`cfgnam`; the reader trims surrounding white space, as the box's
    /// `config.cgi` does when it stores a name).
    pub config_name: String,
    /// Calibration the slot uses (`cfgcalsel`).
    pub calibration: u32,
    /// Serial number of that calibration (`cfgcalsn`).
    pub calibration_serial: String,
    /// Units and counts per unit of the RDT output (`cfgfu`, `cfgtu`, `scfgfu`, `scfgtu`, `cfgcpf`,
    /// `cfgcpt`).
    pub scaling: Scaling,
    /// Tool transform dx dy dz rx ry rz (`cfgtfx`).
    pub transform: [f64; 6],
    /// Distance unit of the tool transform (`cfgtdu`, `scfgtdu`).
    pub transform_distance_unit: DistanceUnit,
    /// Angle unit of the tool transform (`cfgtau`, `scfgtau`).
    pub transform_angle_unit: AngleUnit,
    /// Maximum ratings per axis in the slot's units (`cfgmr`).
    pub max_rating: [f64; 6],
    /// RDT switched on (`comrdte`).
    pub rdt_enabled: bool,
    /// RDT output rate (`comrdtrate`).
    pub rdt_rate_hz: u32,
    /// Records per buffered datagram (`comrdtbsiz`).
    pub rdt_buffer_size: u32,
    /// IP address (`netip`).
    pub net_ip: String,
    /// MAC address (`nethwaddr`).
    pub hw_addr: String,
    /// Serial number of the digital board (`mfgdigsn`).
    pub board_serial: String,
    /// Firmware version of the digital board (`mfgdigver`).
    pub board_version: String,
    /// Product name (`prodname`).
    pub product_name: String,
}

impl Netftapi2Page {
    /// The page as the box serves it.
    #[must_use]
    pub fn to_xml(&self) -> String {
        let mut page = XmlPage::new("netft", 2048);
        page.leaf("runstat", &format!("0x{:08X}", self.runstat.0));
        page.leaf("runrate", &self.internal_rate_hz.to_string());
        page.leaf("runft", &join_integers(&self.counts));
        page.leaf("setcfgsel", &self.active_config.to_string());
        page.leaf("setuserfilter", &self.user_filter.to_string());
        page.leaf("setbias", &join_integers(&self.bias_counts));
        page.leaf("setmce", &self.mc_enable.to_string());
        page.leaf("cfgnam", &self.config_name);
        page.leaf("cfgcalsel", &self.calibration.to_string());
        page.leaf("cfgcalsn", &self.calibration_serial);
        page.leaf("cfgfu", &self.scaling.force_unit.code().to_string());
        page.leaf("cfgtu", &self.scaling.torque_unit.code().to_string());
        page.leaf("scfgfu", self.scaling.force_unit.name());
        page.leaf("scfgtu", self.scaling.torque_unit.name());
        page.leaf("cfgtfx", &join_reals(&self.transform));
        page.leaf("cfgtdu", &self.transform_distance_unit.code().to_string());
        page.leaf("cfgtau", &self.transform_angle_unit.code().to_string());
        page.leaf("scfgtdu", self.transform_distance_unit.name());
        page.leaf("scfgtau", self.transform_angle_unit.name());
        page.leaf("cfgcpf", &self.scaling.counts_per_force.to_string());
        page.leaf("cfgcpt", &self.scaling.counts_per_torque.to_string());
        page.leaf("cfgmr", &join_reals(&self.max_rating));
        page.leaf("comrdte", if self.rdt_enabled { "1" } else { "0" });
        page.leaf("comrdtrate", &self.rdt_rate_hz.to_string());
        page.leaf("comrdtbsiz", &self.rdt_buffer_size.to_string());
        page.leaf("netip", &self.net_ip);
        page.leaf("nethwaddr", &self.hw_addr);
        page.leaf("mfgdigsn", &self.board_serial);
        page.leaf("mfgdigver", &self.board_version);
        page.leaf("prodname", &self.product_name);
        page.finish()
    }

    /// What [`parse_netftapi2`] reads from this page.
    #[must_use]
    pub fn device_config(&self) -> DeviceConfig {
        DeviceConfig {
            scaling: self.scaling,
            rdt_rate_hz: self.rdt_rate_hz,
            rdt_buffer_size: self.rdt_buffer_size.max(1),
            runstat: Some(self.runstat),
            internal_rate_hz: Some(self.internal_rate_hz),
            user_filter: Some(self.user_filter),
            active_config: Some(self.active_config),
            config_name: Some(self.config_name.clone()),
            source: ConfigSource::Http,
        }
    }
}

/// Everything the box writes on its `netftcalapi.xml` page for one calibration: the input of
/// [`NetftcalapiPage::to_xml`]. The adapter never reads this page (its counts per unit are in the
/// calibration's units, not the RDT output's).
#[derive(Debug, Clone, PartialEq)]
pub struct NetftcalapiPage {
    /// Serial number (`calsn`).
    pub serial: String,
    /// Part number (`calpn`), e.g. `SI-12-0.12`.
    pub part: String,
    /// Counts per force unit of the calibration (`calcpf`).
    pub counts_per_force: u32,
    /// Counts per torque unit of the calibration (`calcpt`).
    pub counts_per_torque: u32,
    /// The calibration's force unit (`scalfu`, `calfu`).
    pub force_unit: ForceUnit,
    /// The calibration's torque unit (`scaltu`, `caltu`).
    pub torque_unit: TorqueUnit,
    /// Calibration date (`caldt`).
    pub date: String,
    /// Maximum ratings per axis in the calibration's units (`calmr`).
    pub max_rating: [f64; 6],
}

impl NetftcalapiPage {
    /// The page as the box serves it.
    #[must_use]
    pub fn to_xml(&self) -> String {
        let mut page = XmlPage::new("netftCalibration", 1024);
        page.leaf("calsn", &self.serial);
        page.leaf("calpn", &self.part);
        page.leaf("calcpf", &self.counts_per_force.to_string());
        page.leaf("calcpt", &self.counts_per_torque.to_string());
        page.leaf("scalfu", self.force_unit.name());
        page.leaf("scaltu", self.torque_unit.name());
        page.leaf("calfu", &self.force_unit.code().to_string());
        page.leaf("caltu", &self.torque_unit.code().to_string());
        page.leaf("caldt", &self.date);
        page.leaf("calmr", &join_reals(&self.max_rating));
        page.finish()
    }
}

/// A flat XML page being written: the declaration, the root, one escaped leaf per line.
struct XmlPage {
    root: &'static str,
    text: String,
}

impl XmlPage {
    fn new(root: &'static str, capacity: usize) -> Self {
        let mut text = String::with_capacity(capacity);
        text.push_str("<?xml version=\"1.0\" encoding=\"ISO-8859-1\"?>\r\n");
        let _ = write!(text, "<{root}>\r\n");
        Self { root, text }
    }

    fn leaf(&mut self, name: &str, value: &str) {
        let _ = write!(self.text, "<{name}>{}</{name}>\r\n", xml_escape(value));
    }

    fn finish(mut self) -> String {
        let _ = write!(self.text, "</{}>\r\n", self.root);
        self.text
    }
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn join_integers(values: &[i32]) -> String {
    values
        .iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join(";")
}

/// Shortest decimal text that reads back as the same `f64` (Rust's `Display`).
fn join_reals(values: &[f64]) -> String {
    values
        .iter()
        .map(|x| format!("{x}"))
        .collect::<Vec<_>>()
        .join(";")
}
