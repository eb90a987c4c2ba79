//! The active device configuration, as ATI's own software reads it (pure parsing).
//!
//! Source order: a caller's override, else `GET /netftapi2.xml` (`cfgcpf`, `cfgcpt`, `scfgfu`,
//! `scfgtu`, `comrdtrate`, `comrdtbsiz`, `runstat`, …), else the TCP 49151 READCALINFO reply. The
//! calibration page's `calcpf`/`calcpt` is never used for scaling (it is in the calibration's units,
//! N-mm on a Nano17).

use thiserror::Error;

use super::wire::{CalInfo, ForceUnit, Scaling, Status, TorqueUnit};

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
