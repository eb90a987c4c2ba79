//! What the bench tools (`palpate netft`, `palpate robot`) know beyond the drivers: the Net F/T
//! box's identity from its web pages ([`read_box_info`]) and a count of the robot's heartbeats
//! ([`HeartbeatWatch`]). The tools drive each device through its one driver in `adapters`
//! ([`NetftDriver`](adapters::netft::driver::NetftDriver),
//! [`FanucDriver`](adapters::fanuc::driver::FanucDriver)), as the runner does.

use std::io;
use std::net::SocketAddr;
use std::time::Duration;

use adapters::fanuc::wire::{Body, CommType, Decoder};
use adapters::netft::config::{ConfigError, xml_leaves};
use adapters::netft::transport::{HttpError, http_get};

use crate::rt::cellconfig::NetftSection;

/// Why [`read_box_info`] could not read the box's main page.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BoxInfoError {
    /// The request failed.
    #[error("GET {path}: {source}")]
    Http {
        /// The page.
        path: String,
        /// The cause.
        source: HttpError,
    },
    /// The box answered with another status than 200.
    #[error("GET {path}: status {status}")]
    Status {
        /// The page.
        path: String,
        /// The HTTP status.
        status: u16,
    },
    /// The page is not the XML the box serves.
    #[error("GET {path}: {source}")]
    Xml {
        /// The page.
        path: String,
        /// The parse error.
        source: ConfigError,
    },
}

/// What the box's web pages say about it beyond the active configuration (`netftapi2.xml` and the
/// active calibration's `netftcalapi.xml`); every field the box does not report is `None`.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct BoxInfo {
    /// Product name (`prodname`).
    pub product: Option<String>,
    /// Firmware / digital board version (`mfgdigver`).
    pub firmware: Option<String>,
    /// Digital board serial number (`mfgdigsn`).
    pub board_serial: Option<String>,
    /// MAC address (`nethwaddr`).
    pub mac_address: Option<String>,
    /// The box's own IP address (`netip`).
    pub ip_address: Option<String>,
    /// Calibration slot of the active configuration (`cfgcalsel`, 0-based).
    pub calibration_slot: Option<u32>,
    /// Transducer serial number of that calibration (`calsn`, else `cfgcalsn`).
    pub calibration_serial: Option<String>,
    /// Calibration part number (`calpn`, e.g. `SI-12-0.12`).
    pub calibration_part: Option<String>,
    /// Calibration date (`caldt`).
    pub calibration_date: Option<String>,
    /// Rated range per axis in the configuration's units (`cfgmr`, `;`-separated).
    pub max_rating: Option<String>,
}

/// Reads [`BoxInfo`] over HTTP: `netftapi2.xml`, then `netftcalapi.xml?index=<cfgcalsel>`.
///
/// # Errors
/// The first page could not be read (the calibration page is optional).
pub async fn read_box_info(netft: &NetftSection) -> Result<BoxInfo, BoxInfoError> {
    let addr = SocketAddr::new(netft.box_ip, netft.http_port);
    let timeout = Duration::from_millis(netft.config_timeout_ms);
    let page = |path: String| async move {
        let (status, body) = match http_get(addr, &path, timeout).await {
            Ok(reply) => reply,
            Err(source) => return Err(BoxInfoError::Http { path, source }),
        };
        if status != 200 {
            return Err(BoxInfoError::Status { path, status });
        }
        xml_leaves(&String::from_utf8_lossy(&body))
            .map_err(|source| BoxInfoError::Xml { path, source })
    };
    let main = page("/netftapi2.xml".to_owned()).await?;
    let get = |leaves: &[(String, String)], name: &str| {
        leaves
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.clone())
            .filter(|v| !v.is_empty())
    };
    let calibration_slot = get(&main, "cfgcalsel").and_then(|v| v.trim().parse::<u32>().ok());
    let cal = match calibration_slot {
        Some(slot) => page(format!("/netftcalapi.xml?index={slot}"))
            .await
            .unwrap_or_default(),
        None => Vec::new(),
    };
    Ok(BoxInfo {
        product: get(&main, "prodname"),
        firmware: get(&main, "mfgdigver"),
        board_serial: get(&main, "mfgdigsn"),
        mac_address: get(&main, "nethwaddr"),
        ip_address: get(&main, "netip"),
        calibration_slot,
        calibration_serial: get(&cal, "calsn").or_else(|| get(&main, "cfgcalsn")),
        calibration_part: get(&cal, "calpn"),
        calibration_date: get(&cal, "caldt"),
        max_rating: get(&main, "cfgmr"),
    })
}

/// Reads the calibration information with TCP READCALINFO (port `tcp_port`).
///
/// # Errors
/// The exchange failed or the reply did not decode.
pub async fn read_calinfo(netft: &NetftSection) -> io::Result<adapters::netft::wire::CalInfo> {
    adapters::netft::transport::read_calinfo(
        SocketAddr::new(netft.box_ip, netft.tcp_port),
        Duration::from_millis(netft.config_timeout_ms),
    )
    .await
}

/// The robot's heartbeats as a bench tool saw them on the motion port.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Heartbeats {
    /// Heartbeats received.
    pub received: u64,
    /// Heartbeats whose seq was not the previous one + 1.
    pub seq_gaps: u64,
    /// When the first one arrived (time since the driver opened), seconds.
    pub first_s: Option<f64>,
    /// When the last one arrived, seconds.
    pub last_s: Option<f64>,
    /// The longest time between two, milliseconds.
    pub longest_gap_ms: Option<f64>,
    #[serde(skip)]
    last_seq: Option<i32>,
}

impl Heartbeats {
    fn saw(&mut self, t_s: f64, seq: i32) {
        self.received += 1;
        if self
            .last_seq
            .is_some_and(|last| last.wrapping_add(1) != seq)
        {
            self.seq_gaps += 1;
        }
        if let Some(last) = self.last_s {
            let gap_ms = (t_s - last) * 1000.0;
            self.longest_gap_ms = Some(self.longest_gap_ms.map_or(gap_ms, |g| g.max(gap_ms)));
        }
        self.first_s.get_or_insert(t_s);
        self.last_s = Some(t_s);
        self.last_seq = Some(seq);
    }

    /// Heartbeats per second between the first and the last.
    pub fn rate_hz(&self) -> Option<f64> {
        match (self.first_s, self.last_s) {
            (Some(a), Some(b)) if b > a && self.received > 1 => {
                Some((self.received - 1) as f64 / (b - a))
            }
            _ => None,
        }
    }
}

/// Counts the robot's heartbeats in the motion port's bytes with a decoder of its own (the link
/// checks their sequence but does not count them).
#[derive(Debug, Default)]
pub struct HeartbeatWatch {
    decoder: Decoder,
    heartbeats: Heartbeats,
}

impl HeartbeatWatch {
    /// Bytes read from the motion port at `now`.
    pub fn feed(&mut self, now: Duration, bytes: &[u8]) {
        self.decoder.feed(bytes);
        // Bounded: each poll consumes a frame or stops.
        for _ in 0..=bytes.len() / 4 + 1 {
            match self.decoder.poll() {
                Some(Ok(frame)) => {
                    if let (CommType::Topic, Body::Heartbeat(hb)) = (frame.comm_type, frame.body) {
                        self.heartbeats.saw(now.as_secs_f64(), hb.seq);
                    }
                }
                // The link reports framing errors; this decoder only counts heartbeats.
                Some(Err(_)) | None => break,
            }
        }
    }

    /// The stream was connected again: a frame cut by the disconnect is dropped.
    pub fn reconnected(&mut self) {
        self.decoder = Decoder::new();
    }

    /// The heartbeats so far.
    pub const fn heartbeats(&self) -> &Heartbeats {
        &self.heartbeats
    }
}
