//! The bench drivers of `palpate netft` and `palpate robot`: one device at a time, without a host or
//! a session, through the runner's own IO path — [`RdtSocket`] for the Net F/T box and [`RobotIo`]
//! for the robot — and the same pure links, configured from the same cell configuration.
//!
//! Each driver owns one pure link and its transport, and loops like the runner: wait for bytes, the
//! link's next deadline, the caller's deadline or Ctrl-C; feed what arrived to the link; write what
//! the link transmits. The caller reads the link's events between waits. Ctrl-C (SIGINT) never
//! kills the process while a driver is open: [`SensorWake::Interrupt`] / [`RobotWake::Interrupt`]
//! come back instead, so the caller can stop the device, close its files and print its summary.

use std::io;
use std::net::SocketAddr;
use std::time::Duration;

use adapters::fanuc::link::{Event as FanucEvent, Link as FanucLink, MoveError, Port};
use adapters::fanuc::transport::{RobotIo, RobotRead, TransportError as FanucTransportError};
use adapters::fanuc::wire::{Body, CommType, Decoder, Pose, Termination};
use adapters::netft::config::DeviceConfig;
use adapters::netft::link::{Event as LinkEvent, Link as NetftLink, LinkConfig as NetftLinkConfig};
use adapters::netft::transport::{
    DRAIN_BATCH_MAX, RdtSocket, SocketCounters, TransportConfig, TransportError, discover_config,
};
use tokio::signal::unix::{Signal, SignalKind, signal};
use tokio::time::Instant;

use crate::host::geometry::CellGeometry;
use crate::host::trace::{RawLink, TraceItem, TraceSink};
use crate::rt::cellconfig::{FanucSection, NetftSection};

/// Why a bench driver could not connect.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BenchError {
    /// A robot endpoint could not be reached.
    #[error("{endpoint} {addr}: {source}")]
    Connect {
        /// Which endpoint (`fanuc-motion`, `fanuc-state`, `fanuc-serial`).
        endpoint: &'static str,
        /// The address or path.
        addr: String,
        /// The cause.
        source: io::Error,
    },
    /// The Net F/T box's configuration could not be read or its socket set up.
    #[error("net f/t: {0}")]
    Netft(#[from] TransportError),
}

/// Resolves on Ctrl-C (never, when the handler could not be installed).
pub(crate) async fn interrupt(sig: &mut Option<Signal>) {
    match sig.as_mut() {
        Some(s) => {
            if s.recv().await.is_none() {
                std::future::pending::<()>().await;
            }
        }
        None => std::future::pending().await,
    }
}

/// The transport settings of a cell's `[netft]` section.
pub fn transport_config(netft: &NetftSection) -> TransportConfig {
    let mut transport = TransportConfig::new(netft.box_ip);
    transport.rdt_port = netft.rdt_port;
    transport.tcp_port = netft.tcp_port;
    transport.http_port = netft.http_port;
    transport.rcvbuf_bytes = netft.rcvbuf_bytes;
    transport.config_timeout = Duration::from_millis(netft.config_timeout_ms);
    transport
}

/// The Net F/T link's configuration for the box's discovered `device` configuration.
pub(crate) fn netft_link_config(device: &DeviceConfig, netft: &NetftSection) -> NetftLinkConfig {
    NetftLinkConfig {
        scaling: device.scaling,
        rdt_rate_hz: device.rdt_rate_hz,
        stale_after: Some(Duration::from_millis(netft.stale_after_ms)),
        ..NetftLinkConfig::default()
    }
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
pub async fn read_box_info(netft: &NetftSection) -> Result<BoxInfo, String> {
    use adapters::netft::config::xml_leaves;
    use adapters::netft::transport::http_get;
    let addr = SocketAddr::new(netft.box_ip, netft.http_port);
    let timeout = Duration::from_millis(netft.config_timeout_ms);
    let page = |path: String| async move {
        let (status, body) = http_get(addr, &path, timeout)
            .await
            .map_err(|e| format!("GET {path}: {e}"))?;
        if status != 200 {
            return Err(format!("GET {path}: status {status}"));
        }
        xml_leaves(&String::from_utf8_lossy(&body)).map_err(|e| format!("GET {path}: {e}"))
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

/// What woke [`SensorBench::wait`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensorWake {
    /// Datagrams arrived (their records are link events now).
    Data,
    /// A deadline passed (the caller's or the link's).
    Timer,
    /// Ctrl-C.
    Interrupt,
}

/// The Net F/T box alone: configuration discovery, the RDT socket and the pure link.
pub struct SensorBench {
    epoch: Instant,
    link: NetftLink,
    rdt: RdtSocket,
    device: DeviceConfig,
    sigint: Option<Signal>,
}

impl std::fmt::Debug for SensorBench {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SensorBench")
            .field("device", &self.device)
            .finish_non_exhaustive()
    }
}

impl SensorBench {
    /// Reads the box's configuration (HTTP, else TCP READCALINFO) and opens the RDT socket; the
    /// stream is not started.
    ///
    /// # Errors
    /// Discovery or the socket setup failed.
    pub async fn open(netft: &NetftSection) -> Result<Self, BenchError> {
        let device = discover_config(&transport_config(netft)).await?;
        let rdt = RdtSocket::open(
            SocketAddr::new(netft.box_ip, netft.rdt_port),
            netft.rcvbuf_bytes,
            DRAIN_BATCH_MAX,
        )?;
        let link = NetftLink::new(netft_link_config(&device, netft), Duration::ZERO);
        Ok(Self {
            epoch: Instant::now(),
            link,
            rdt,
            device,
            sigint: signal(SignalKind::interrupt()).ok(),
        })
    }

    /// Time since the driver opened.
    pub fn now(&self) -> Duration {
        self.epoch.elapsed()
    }

    /// The configuration in use.
    pub fn config(&self) -> &DeviceConfig {
        &self.device
    }

    /// The granted `SO_RCVBUF`, bytes.
    pub fn granted_rcvbuf_bytes(&self) -> usize {
        self.rdt.granted_rcvbuf_bytes()
    }

    /// The pure link (counters, state, the newest sample).
    pub fn link(&self) -> &NetftLink {
        &self.link
    }

    /// What the socket counted.
    pub fn socket_counters(&self) -> &SocketCounters {
        self.rdt.counters()
    }

    /// Starts the RDT stream (the start request goes out at the next wait).
    pub fn start(&mut self) {
        let now = self.now();
        self.link.start(now);
    }

    /// Queues the device bias (RDT 0x0042): the box subtracts its current reading from then on.
    pub fn device_bias(&mut self) {
        self.link.device_bias();
    }

    /// Starts a host tare over `window` (the link subtracts the mean afterwards).
    pub fn tare(&mut self, window: Duration) {
        let now = self.now();
        self.link.tare(now, window);
    }

    /// The next link event (samples, faults, tare results).
    pub fn poll_event(&mut self) -> Option<LinkEvent> {
        self.link.poll_event()
    }

    async fn flush(&mut self, sink: &mut dyn TraceSink) {
        while let Some(request) = self.link.poll_transmit() {
            sink.record(
                self.now(),
                TraceItem::Raw {
                    link: RawLink::NetftToBox,
                    bytes: &request,
                },
            );
            self.rdt.send(&request).await;
        }
    }

    /// Writes what the link transmits, then waits for datagrams, the link's next deadline, `until`
    /// (time since the driver opened) or Ctrl-C, and feeds what arrived to the link. Raw datagrams
    /// and requests go to `sink`.
    pub async fn wait(&mut self, until: Duration, sink: &mut dyn TraceSink) -> SensorWake {
        self.flush(sink).await;
        let at = self.link.poll_timeout().map_or(until, |t| t.min(until));
        let wake = tokio::select! {
            biased;
            () = interrupt(&mut self.sigint) => SensorWake::Interrupt,
            r = self.rdt.readable() => {
                if let Err(e) = r {
                    tracing::debug!(error = %e, "RDT socket");
                }
                let epoch = self.epoch;
                let link = &mut self.link;
                self.rdt.drain(|bytes| {
                    let now = epoch.elapsed();
                    sink.record(now, TraceItem::Raw { link: RawLink::NetftFromBox, bytes });
                    // Malformed datagrams are counted and reported by the link.
                    let _ = link.handle_datagram(now, bytes);
                });
                SensorWake::Data
            }
            () = tokio::time::sleep_until(self.epoch + at) => SensorWake::Timer,
        };
        let now = self.now();
        if self.link.poll_timeout().is_some_and(|t| now >= t) {
            self.link.handle_timeout(now);
        }
        self.flush(sink).await;
        wake
    }

    /// Stops the stream (the stop request is sent) and closes the socket.
    pub async fn close(mut self, sink: &mut dyn TraceSink) {
        let now = self.now();
        self.link.stop(now);
        self.flush(sink).await;
    }
}

/// What woke [`RobotBench::wait`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobotWake {
    /// Bytes arrived from the robot.
    Bytes,
    /// A robot connection closed.
    Closed,
    /// A deadline passed (the caller's or the link's).
    Timer,
    /// Ctrl-C.
    Interrupt,
}

/// The robot's heartbeats as the bench saw them on the motion port.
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

enum Read {
    Interrupt,
    Robot(RobotRead),
    Timer,
}

/// Counts the robot's heartbeats in the motion port's bytes with a decoder of its own.
fn watch_heartbeats(decoder: &mut Decoder, heartbeats: &mut Heartbeats, t_s: f64, bytes: &[u8]) {
    decoder.feed(bytes);
    // Bounded: each poll consumes a frame or stops.
    for _ in 0..=bytes.len() / 4 + 1 {
        match decoder.poll() {
            Some(Ok(frame)) => {
                if let (CommType::Topic, Body::Heartbeat(hb)) = (frame.comm_type, frame.body) {
                    heartbeats.saw(t_s, hb.seq);
                }
            }
            // The link reports framing errors; this decoder only counts heartbeats.
            Some(Err(_)) | None => break,
        }
    }
}

/// The robot alone: its streams ([`RobotIo`]) and the pure Fanuc link with the cell's envelope.
pub struct RobotBench {
    epoch: Instant,
    link: FanucLink,
    io: RobotIo,
    fanuc: FanucSection,
    sigint: Option<Signal>,
    /// A second decoder of the motion port, for the robot's heartbeats (the link checks their
    /// sequence but does not count them).
    heartbeat_decoder: Decoder,
    heartbeats: Heartbeats,
    reconnects: u32,
}

impl std::fmt::Debug for RobotBench {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RobotBench")
            .field("io", &self.io)
            .finish_non_exhaustive()
    }
}

/// Connects to the robot over TCP (motion and state ports) or opens its serial line.
pub(crate) async fn connect_robot(fanuc: &FanucSection) -> Result<RobotIo, BenchError> {
    let timeout = Duration::from_millis(fanuc.connect_timeout_ms);
    if fanuc.serial.is_empty() {
        RobotIo::connect_tcp(fanuc.motion, fanuc.state, timeout).await
    } else {
        RobotIo::open_serial(&fanuc.serial, fanuc.baud_rate)
    }
    .map_err(|e| match e {
        FanucTransportError::Connect {
            endpoint,
            addr,
            source,
        } => BenchError::Connect {
            endpoint,
            addr,
            source,
        },
        other => BenchError::Connect {
            endpoint: "fanuc",
            addr: fanuc.motion.to_string(),
            source: io::Error::other(other.to_string()),
        },
    })
}

impl RobotBench {
    /// Connects to the robot (TCP or serial, as the config says) with a disarmed link whose envelope
    /// is derived from `geometry`. Nothing moves.
    ///
    /// # Errors
    /// An endpoint could not be reached.
    pub async fn connect(
        fanuc: &FanucSection,
        geometry: &CellGeometry,
    ) -> Result<Self, BenchError> {
        let io = connect_robot(fanuc).await?;
        Ok(Self {
            epoch: Instant::now(),
            link: FanucLink::new(fanuc.link_config(geometry), Duration::ZERO),
            io,
            fanuc: fanuc.clone(),
            sigint: signal(SignalKind::interrupt()).ok(),
            heartbeat_decoder: Decoder::new(),
            heartbeats: Heartbeats::default(),
            reconnects: 0,
        })
    }

    /// Time since the driver connected.
    pub fn now(&self) -> Duration {
        self.epoch.elapsed()
    }

    /// The pure link (status, state, latch, envelope).
    pub fn link(&self) -> &FanucLink {
        &self.link
    }

    /// The robot's heartbeats so far.
    pub fn heartbeats(&self) -> &Heartbeats {
        &self.heartbeats
    }

    /// Reconnections made by [`RobotBench::reconnect`].
    pub fn reconnects(&self) -> u32 {
        self.reconnects
    }

    /// Whether the motion stream is still open.
    pub fn connected(&self) -> bool {
        self.io.motion_open()
    }

    /// Connects again after a connection closed; the link stays latched (re-arm to move).
    ///
    /// # Errors
    /// An endpoint could not be reached.
    pub async fn reconnect(&mut self) -> Result<(), BenchError> {
        self.io.shutdown().await;
        self.io = connect_robot(&self.fanuc).await?;
        self.reconnects += 1;
        let now = self.now();
        self.link.handle_connect(now, Port::Motion);
        self.link.handle_connect(now, Port::State);
        self.heartbeat_decoder = Decoder::new();
        Ok(())
    }

    /// Starts arming (RESET); [`FanucEvent::Armed`] follows when the robot accepts it.
    pub fn arm(&mut self) {
        let now = self.now();
        // Already arming: the RESET in flight answers.
        let _ = self.link.arm(now);
    }

    /// Sends a linear FINE move to `target` through the link's gates and envelope.
    ///
    /// # Errors
    /// The link refused it (see [`MoveError`]; an envelope violation also latches).
    pub fn send_move(&mut self, target: Pose, speed_mm_s: f32) -> Result<i32, MoveError> {
        let now = self.now();
        self.link
            .send_move(now, target, speed_mm_s, Termination::Fine)
    }

    /// Latches a stop now (the stop trajectory goes out at the next wait).
    pub fn stop(&mut self) {
        let now = self.now();
        self.link.stop(now);
    }

    /// Queues a PING; [`FanucEvent::Pong`] follows.
    pub fn ping(&mut self) {
        self.link.ping();
    }

    /// The next link event.
    pub fn poll_event(&mut self) -> Option<FanucEvent> {
        self.link.poll_event()
    }

    /// Writes what the link transmits now.
    pub async fn flush(&mut self) {
        while let Some(bytes) = self.link.poll_transmit() {
            if self.io.write(&bytes).await.is_err() {
                let now = self.now();
                self.link.handle_disconnect(now, Port::Motion);
            }
        }
    }

    /// Writes what the link transmits, then waits for robot bytes, the link's next deadline,
    /// `until` (time since the driver connected) or Ctrl-C, and feeds what arrived to the link.
    pub async fn wait(&mut self, until: Duration) -> RobotWake {
        self.flush().await;
        let at = self.link.poll_timeout().map_or(until, |t| t.min(until));
        let read = tokio::select! {
            biased;
            () = interrupt(&mut self.sigint) => Read::Interrupt,
            r = self.io.read() => Read::Robot(r),
            () = tokio::time::sleep_until(self.epoch + at) => Read::Timer,
        };
        let wake = match read {
            Read::Timer => RobotWake::Timer,
            Read::Interrupt => RobotWake::Interrupt,
            Read::Robot(RobotRead::Bytes { port, len }) => {
                let now = self.now();
                let bytes = self.io.bytes(port, len);
                if port == Port::Motion {
                    watch_heartbeats(
                        &mut self.heartbeat_decoder,
                        &mut self.heartbeats,
                        now.as_secs_f64(),
                        bytes,
                    );
                }
                self.link.handle_bytes(now, port, bytes);
                RobotWake::Bytes
            }
            Read::Robot(RobotRead::Closed { port }) => {
                let now = self.now();
                self.link.handle_disconnect(now, port);
                RobotWake::Closed
            }
        };
        let now = self.now();
        if self.link.poll_timeout().is_some_and(|t| now >= t) {
            self.link.handle_timeout(now);
        }
        self.flush().await;
        wake
    }

    /// Closes the connection (the robot's server sees the client go).
    pub async fn close(mut self) {
        self.flush().await;
        self.io.shutdown().await;
    }
}
