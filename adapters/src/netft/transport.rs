//! The tokio transport: configuration discovery (HTTP, TCP fallback, override), the RDT socket
//! ([`RdtSocket`]: a large receive buffer, drain-all receive, send) that the
//! [`super::driver::NetftDriver`] owns, and [`NetFtStream`], a task around that driver for callers
//! that want channels instead of a loop of their own.
//!
//! Stream contract: the task runs [`NetftDriver::wait`] with the command channel as its other
//! future; on readiness the driver drains the socket (bounded batch) before looking at anything
//! else; every
//! in-order sample is published on a `watch` channel (newest wins, for control) and every sample is
//! offered to a bounded recording channel (overflow counted, never blocking). Dropping the handle
//! or calling [`NetFtStream::shutdown`] sends the RDT stop request.

use std::io;
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr};
use std::time::Duration;

use bytes::Bytes;
use http_body_util::{BodyExt, Empty};
use thiserror::Error;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpStream, UdpSocket};
use tokio::sync::{mpsc, oneshot, watch};
use tokio::time::Instant;

use super::config::{ConfigError, DeviceConfig, parse_netftapi2};
use super::driver::{NetftDriver, Wake};
use super::http::Request;
use super::link::{Event, Link, LinkConfig, LinkCounters, LinkState, Sample};
use super::wire::{self, CalInfo, Status, TcpCommand};

/// Most datagrams one drain reads before the loop looks at anything else (the runner's and the
/// stream's default): 256 datagrams of 40 records stay inside the link's default event queue.
pub const DRAIN_BATCH_MAX: usize = 256;

/// Transport configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct TransportConfig {
    /// The box's IP address.
    pub box_ip: IpAddr,
    /// RDT UDP port (49152).
    pub rdt_port: u16,
    /// TCP command port (49151).
    pub tcp_port: u16,
    /// HTTP port (80).
    pub http_port: u16,
    /// Requested `SO_RCVBUF` in bytes (the kernel may grant more or less; reported).
    pub rcvbuf_bytes: usize,
    /// Used instead of reading the box when set.
    pub config_override: Option<DeviceConfig>,
    /// Rate assumed when only READCALINFO could be read.
    pub fallback_rate_hz: u32,
    /// Timeout of each HTTP or TCP configuration exchange.
    pub config_timeout: Duration,
    /// Link settings (its scaling and rate are replaced by the discovered configuration).
    pub link: LinkConfig,
    /// Capacity of the recording channel (0 = no recording).
    pub record_capacity: usize,
    /// Capacity of the non-sample event channel.
    pub event_capacity: usize,
    /// Largest number of datagrams drained in one batch before timers are looked at.
    pub drain_batch_max: usize,
}

impl TransportConfig {
    /// Defaults for a box at `box_ip` on the standard ports.
    #[must_use]
    pub fn new(box_ip: IpAddr) -> Self {
        Self {
            box_ip,
            rdt_port: wire::RDT_PORT,
            tcp_port: wire::TCP_PORT,
            http_port: 80,
            rcvbuf_bytes: 4 * 1024 * 1024,
            config_override: None,
            fallback_rate_hz: wire::INTERNAL_RATE_HZ,
            config_timeout: Duration::from_millis(1500),
            link: LinkConfig::default(),
            record_capacity: 1 << 16,
            event_capacity: 1024,
            drain_batch_max: DRAIN_BATCH_MAX,
        }
    }
}

/// Transport errors.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum TransportError {
    /// Neither HTTP nor TCP gave a configuration.
    #[error("configuration discovery failed: HTTP: {http}; TCP READCALINFO: {tcp}")]
    Config {
        /// The HTTP failure.
        http: String,
        /// The TCP failure.
        tcp: String,
    },
    /// The UDP socket could not be set up.
    #[error("UDP socket setup ({step}): {source}")]
    Socket {
        /// Which step failed.
        step: &'static str,
        /// The OS error.
        #[source]
        source: io::Error,
    },
    /// The receive task has ended.
    #[error("the receive task has ended")]
    Closed,
}

/// Why an HTTP read failed.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum HttpError {
    /// TCP connect or IO failed.
    #[error("io: {0}")]
    Io(#[from] io::Error),
    /// HTTP protocol error.
    #[error("http: {0}")]
    Hyper(#[from] hyper::Error),
    /// Request could not be built.
    #[error("request: {0}")]
    Request(#[from] hyper::http::Error),
    /// Non-success status.
    #[error("status {status}")]
    Status {
        /// The status code.
        status: u16,
    },
    /// Timed out.
    #[error("timed out after {timeout_ms} ms")]
    Timeout {
        /// The timeout.
        timeout_ms: u64,
    },
    /// The page was not usable.
    #[error("{0}")]
    Page(#[from] ConfigError),
}

/// Performs one HTTP/1.1 GET with hyper and returns the status and body.
pub async fn http_get(
    addr: SocketAddr,
    path_and_query: &str,
    timeout: Duration,
) -> Result<(u16, Bytes), HttpError> {
    let fut = async {
        let stream = TcpStream::connect(addr).await?;
        let io = hyper_util::rt::TokioIo::new(stream);
        let (mut sender, conn) =
            hyper::client::conn::http1::handshake::<_, Empty<Bytes>>(io).await?;
        let conn_task = tokio::spawn(async move {
            // The connection ends when the exchange is over; its error is reported by the request.
            let _ = conn.await;
        });
        let req = hyper::Request::builder()
            .method("GET")
            .uri(path_and_query)
            .header(hyper::header::HOST, addr.to_string())
            .body(Empty::<Bytes>::new())?;
        let resp = sender.send_request(req).await?;
        let status = resp.status().as_u16();
        let body = resp.into_body().collect().await?.to_bytes();
        drop(sender);
        conn_task.abort();
        Ok::<_, HttpError>((status, body))
    };
    match tokio::time::timeout(timeout, fut).await {
        Ok(r) => r,
        Err(_) => Err(HttpError::Timeout {
            timeout_ms: u64::try_from(timeout.as_millis()).unwrap_or(u64::MAX),
        }),
    }
}

/// Reads the active configuration over HTTP as ATI's demo does: `netftapi2.xml`, then
/// `netftapi2.xml?index=<setcfgsel>`.
pub async fn read_config_http(
    addr: SocketAddr,
    timeout: Duration,
) -> Result<DeviceConfig, HttpError> {
    let page = |index| Request::Netftapi2 { index }.to_target();
    let (status, body) = http_get(addr, &page(None), timeout).await?;
    if status != 200 {
        return Err(HttpError::Status { status });
    }
    let first = parse_netftapi2(&String::from_utf8_lossy(&body))?;
    let Some(sel) = first.active_config else {
        return Ok(first);
    };
    let (status, body) = http_get(addr, &page(Some(sel)), timeout).await?;
    if status != 200 {
        return Err(HttpError::Status { status });
    }
    let mut cfg = parse_netftapi2(&String::from_utf8_lossy(&body))?;
    // Box-level fields come from the main page.
    cfg.runstat = first.runstat.or(cfg.runstat);
    cfg.active_config = Some(sel);
    Ok(cfg)
}

/// Sends one 20-byte TCP command and reads a reply of `reply_len` bytes.
pub async fn tcp_exchange(
    addr: SocketAddr,
    command: &TcpCommand,
    reply_len: usize,
    timeout: Duration,
) -> io::Result<Vec<u8>> {
    let fut = async {
        let mut s = TcpStream::connect(addr).await?;
        s.write_all(&command.encode()).await?;
        let mut buf = vec![0u8; reply_len];
        s.read_exact(&mut buf).await?;
        Ok(buf)
    };
    tokio::time::timeout(timeout, fut)
        .await
        .unwrap_or_else(|_| Err(io::Error::new(io::ErrorKind::TimedOut, "tcp exchange")))
}

/// Reads calibration information with TCP READCALINFO.
pub async fn read_calinfo(addr: SocketAddr, timeout: Duration) -> io::Result<CalInfo> {
    let bytes = tcp_exchange(
        addr,
        &TcpCommand::ReadCalInfo,
        wire::CALINFO_REPLY_LEN,
        timeout,
    )
    .await?;
    CalInfo::decode(&bytes).map_err(|e| io::Error::new(io::ErrorKind::InvalidData, e))
}

/// Discovers the active configuration: override, else HTTP, else TCP READCALINFO.
pub async fn discover_config(cfg: &TransportConfig) -> Result<DeviceConfig, TransportError> {
    if let Some(o) = &cfg.config_override {
        return Ok(o.clone());
    }
    let http_addr = SocketAddr::new(cfg.box_ip, cfg.http_port);
    let http_err = match read_config_http(http_addr, cfg.config_timeout).await {
        Ok(c) => return Ok(c),
        Err(e) => e.to_string(),
    };
    tracing::warn!(%http_addr, error = %http_err, "netftapi2.xml unavailable, falling back to READCALINFO");
    let tcp_addr = SocketAddr::new(cfg.box_ip, cfg.tcp_port);
    match read_calinfo(tcp_addr, cfg.config_timeout).await {
        Ok(cal) => Ok(DeviceConfig::from_calinfo(&cal, cfg.fallback_rate_hz)),
        Err(e) => Err(TransportError::Config {
            http: http_err,
            tcp: e.to_string(),
        }),
    }
}

/// Builds the UDP socket: large `SO_RCVBUF`, non-blocking, bound to an ephemeral port, connected to
/// the box. Returns the socket and the granted receive buffer size.
pub fn rdt_socket(
    box_addr: SocketAddr,
    rcvbuf_bytes: usize,
) -> Result<(UdpSocket, usize), TransportError> {
    use socket2::{Domain, Protocol, Socket, Type};
    let step =
        |step: &'static str| move |source: io::Error| TransportError::Socket { step, source };
    let sock = Socket::new(
        Domain::for_address(box_addr),
        Type::DGRAM,
        Some(Protocol::UDP),
    )
    .map_err(step("socket"))?;
    sock.set_recv_buffer_size(rcvbuf_bytes)
        .map_err(step("SO_RCVBUF"))?;
    let granted = sock.recv_buffer_size().map_err(step("SO_RCVBUF read"))?;
    sock.set_nonblocking(true).map_err(step("nonblocking"))?;
    let local: SocketAddr = match box_addr {
        SocketAddr::V4(_) => (Ipv4Addr::UNSPECIFIED, 0).into(),
        SocketAddr::V6(_) => (Ipv6Addr::UNSPECIFIED, 0).into(),
    };
    sock.bind(&local.into()).map_err(step("bind"))?;
    sock.connect(&box_addr.into()).map_err(step("connect"))?;
    let udp = UdpSocket::from_std(sock.into()).map_err(step("tokio"))?;
    if granted < rcvbuf_bytes {
        tracing::warn!(
            requested = rcvbuf_bytes,
            granted,
            "SO_RCVBUF smaller than requested; raise net.core.rmem_max"
        );
    }
    Ok((udp, granted))
}

/// What an [`RdtSocket`] counted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct SocketCounters {
    /// Datagrams received.
    pub datagrams: u64,
    /// ICMP port-unreachable reports (the box's port closed: a reboot, another client).
    pub connection_refused: u64,
    /// Other receive and send errors.
    pub socket_errors: u64,
    /// The most datagrams one [`RdtSocket::drain`] read.
    pub max_drain_batch: usize,
}

/// The RDT socket as palpate drives it, the one receive and send path of the runner and of
/// [`NetFtStream`]: set up by [`rdt_socket`], woken by [`RdtSocket::readable`], then drained of every
/// queued datagram (up to a bound, so that nothing else starves) before anything else runs.
#[derive(Debug)]
pub(crate) struct RdtSocket {
    sock: UdpSocket,
    buf: Vec<u8>,
    granted_rcvbuf_bytes: usize,
    drain_batch_max: usize,
    counters: SocketCounters,
}

impl RdtSocket {
    /// Opens the socket to `box_addr` with `rcvbuf_bytes` of receive buffer requested; one drain
    /// reads at most `drain_batch_max` datagrams.
    ///
    /// # Errors
    /// A socket setup step failed ([`TransportError::Socket`] names it).
    pub(crate) fn open(
        box_addr: SocketAddr,
        rcvbuf_bytes: usize,
        drain_batch_max: usize,
    ) -> Result<Self, TransportError> {
        let (sock, granted_rcvbuf_bytes) = rdt_socket(box_addr, rcvbuf_bytes)?;
        Ok(Self {
            sock,
            buf: vec![0; RECV_BUF_BYTES],
            granted_rcvbuf_bytes,
            drain_batch_max: drain_batch_max.max(1),
            counters: SocketCounters::default(),
        })
    }

    /// The granted `SO_RCVBUF`, bytes.
    #[must_use]
    pub(crate) const fn granted_rcvbuf_bytes(&self) -> usize {
        self.granted_rcvbuf_bytes
    }

    /// The local address.
    ///
    /// # Errors
    /// The OS could not say.
    pub(crate) fn local_addr(&self) -> io::Result<SocketAddr> {
        self.sock.local_addr()
    }

    /// What the socket counted so far.
    #[must_use]
    pub(crate) const fn counters(&self) -> &SocketCounters {
        &self.counters
    }

    /// Waits until a datagram (or an error report) can be read. Cancel-safe: for `select!`.
    ///
    /// # Errors
    /// The socket failed.
    pub(crate) async fn readable(&self) -> io::Result<()> {
        self.sock.readable().await
    }

    /// Reads every datagram queued now (at most the batch bound), handing each to `f`; returns how
    /// many. Port-unreachable reports are counted and skipped; another error ends the drain.
    pub(crate) fn drain(&mut self, mut f: impl FnMut(&[u8])) -> usize {
        let mut batch = 0;
        while batch < self.drain_batch_max {
            match self.sock.try_recv(&mut self.buf) {
                Ok(n) => {
                    batch += 1;
                    self.counters.datagrams += 1;
                    f(self.buf.get(..n).unwrap_or_default());
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => {
                    self.counters.connection_refused += 1;
                }
                Err(e) => {
                    self.counters.socket_errors += 1;
                    tracing::debug!(error = %e, "RDT receive failed");
                    break;
                }
            }
        }
        self.counters.max_drain_batch = self.counters.max_drain_batch.max(batch);
        batch
    }

    /// Sends one request to the box; a failure is counted (the link's retries and staleness
    /// watchdog handle the consequences).
    pub(crate) async fn send(&mut self, request: &[u8]) {
        match self.sock.send(request).await {
            Ok(_) => {}
            Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => {
                self.counters.connection_refused += 1;
            }
            Err(e) => {
                self.counters.socket_errors += 1;
                tracing::debug!(error = %e, "RDT send failed");
            }
        }
    }
}

/// What the transport knows about the connection.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Diagnostics {
    /// Link counters (per class).
    pub counters: LinkCounters,
    /// Link state.
    pub state: LinkState,
    /// The configuration in use.
    pub config: DeviceConfig,
    /// Requested receive buffer.
    pub rcvbuf_requested_bytes: usize,
    /// Granted receive buffer.
    pub rcvbuf_granted_bytes: usize,
    /// In-order records per second over the last full second.
    pub rate_hz: f64,
    /// Samples waiting in the recording channel.
    pub record_backlog: usize,
    /// Samples not recorded because the recording channel was full.
    pub records_overflow: u64,
    /// Events not delivered because the event channel was full.
    pub events_overflow: u64,
    /// Largest number of datagrams drained in one batch.
    pub max_drain_batch: usize,
    /// `ConnectionRefused` seen on send or receive (transient: the box's port was closed).
    pub connection_refused: u64,
    /// Other socket errors.
    pub socket_errors: u64,
    /// The newest status word.
    pub last_status: Status,
    /// The newest status word, decoded.
    pub last_status_text: String,
    /// Age of the newest valid record when this snapshot was taken.
    pub latest_age: Option<Duration>,
}

enum Command {
    Tare(Duration),
    DeviceBias,
    ResetLatch,
    Restart,
    Diagnostics(oneshot::Sender<Diagnostics>),
    Shutdown(oneshot::Sender<Diagnostics>),
}

/// A running RDT stream. Dropping it stops the stream.
#[derive(Debug)]
pub struct NetFtStream {
    cmd: mpsc::Sender<Command>,
    latest: watch::Receiver<Option<Sample>>,
    records: Option<mpsc::Receiver<Sample>>,
    events: Option<mpsc::Receiver<Event>>,
    diag: watch::Receiver<Diagnostics>,
    config: DeviceConfig,
    local_addr: SocketAddr,
    task: Option<tokio::task::JoinHandle<()>>,
}

impl std::fmt::Debug for Command {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Command")
    }
}

impl NetFtStream {
    /// Opens the box through a [`NetftDriver`], spawns the task that drives its link and sends the
    /// start request (retried by the link until data flows).
    pub async fn start(cfg: TransportConfig) -> Result<Self, TransportError> {
        let driver = NetftDriver::open(&cfg, Instant::now()).await?;
        let device = driver.config().clone();
        let local_addr = driver
            .local_addr()
            .map_err(|source| TransportError::Socket {
                step: "local_addr",
                source,
            })?;
        let link = driver.link(cfg.link.clone());
        let (cmd_tx, cmd_rx) = mpsc::channel(64);
        let (latest_tx, latest_rx) = watch::channel(None);
        let (rec_tx, rec_rx) = if cfg.record_capacity > 0 {
            let (t, r) = mpsc::channel(cfg.record_capacity);
            (Some(t), Some(r))
        } else {
            (None, None)
        };
        let (ev_tx, ev_rx) = mpsc::channel(cfg.event_capacity.max(1));
        let diag0 = Diagnostics {
            counters: LinkCounters::default(),
            state: LinkState::Idle,
            config: device.clone(),
            rcvbuf_requested_bytes: driver.requested_rcvbuf_bytes(),
            rcvbuf_granted_bytes: driver.granted_rcvbuf_bytes(),
            rate_hz: 0.0,
            record_backlog: 0,
            records_overflow: 0,
            events_overflow: 0,
            max_drain_batch: 0,
            connection_refused: 0,
            socket_errors: 0,
            last_status: Status::HEALTHY,
            last_status_text: Status::HEALTHY.to_string(),
            latest_age: None,
        };
        let (diag_tx, diag_rx) = watch::channel(diag0.clone());
        let task = Task {
            driver,
            link,
            cmd: cmd_rx,
            latest: latest_tx,
            records: rec_tx,
            events: ev_tx,
            diag_tx,
            diag: diag0,
            rate_window_start: Duration::ZERO,
            rate_window_count: 0,
            last_publish: Duration::ZERO,
        };
        let handle = tokio::spawn(task.run());
        Ok(Self {
            cmd: cmd_tx,
            latest: latest_rx,
            records: rec_rx,
            events: Some(ev_rx),
            diag: diag_rx,
            config: device,
            local_addr,
            task: Some(handle),
        })
    }

    /// The configuration in use.
    #[must_use]
    pub const fn config(&self) -> &DeviceConfig {
        &self.config
    }

    /// The local address of the UDP socket.
    #[must_use]
    pub const fn local_addr(&self) -> SocketAddr {
        self.local_addr
    }

    /// The newest in-order sample (for control).
    #[must_use]
    pub fn latest(&self) -> Option<Sample> {
        *self.latest.borrow()
    }

    /// A receiver of the newest sample (`changed()` wakes on every new one).
    #[must_use]
    pub fn subscribe_latest(&self) -> watch::Receiver<Option<Sample>> {
        self.latest.clone()
    }

    /// Takes the recording channel: every accepted sample, in arrival order.
    pub const fn take_records(&mut self) -> Option<mpsc::Receiver<Sample>> {
        self.records.take()
    }

    /// Takes the channel of non-sample events (faults, clears, tare results).
    pub const fn take_events(&mut self) -> Option<mpsc::Receiver<Event>> {
        self.events.take()
    }

    /// The diagnostics published by the task (at most 50 ms old while data flows).
    #[must_use]
    pub fn diagnostics_snapshot(&self) -> Diagnostics {
        self.diag.borrow().clone()
    }

    /// Exact diagnostics, asked of the task.
    pub async fn diagnostics(&self) -> Result<Diagnostics, TransportError> {
        let (tx, rx) = oneshot::channel();
        self.cmd
            .send(Command::Diagnostics(tx))
            .await
            .map_err(|_| TransportError::Closed)?;
        rx.await.map_err(|_| TransportError::Closed)
    }

    /// Waits until a sample is visible or `timeout` passes; returns it.
    pub async fn wait_for_sample(&self, timeout: Duration) -> Option<Sample> {
        let mut rx = self.latest.clone();
        let fut = async {
            loop {
                if let Some(s) = *rx.borrow_and_update() {
                    return Some(s);
                }
                if rx.changed().await.is_err() {
                    return None;
                }
            }
        };
        tokio::time::timeout(timeout, fut).await.ok().flatten()
    }

    /// Host tare over `window` (result arrives as [`Event::TareDone`]).
    pub async fn tare(&self, window: Duration) -> Result<(), TransportError> {
        self.send(Command::Tare(window)).await
    }

    /// Sends the device bias request (0x0042).
    pub async fn device_bias(&self) -> Result<(), TransportError> {
        self.send(Command::DeviceBias).await
    }

    /// Sends the latch reset (0x0041).
    pub async fn reset_latch(&self) -> Result<(), TransportError> {
        self.send(Command::ResetLatch).await
    }

    /// Sends a fresh start request.
    pub async fn restart(&self) -> Result<(), TransportError> {
        self.send(Command::Restart).await
    }

    async fn send(&self, c: Command) -> Result<(), TransportError> {
        self.cmd.send(c).await.map_err(|_| TransportError::Closed)
    }

    /// Sends stop, ends the task and returns the final diagnostics.
    pub async fn shutdown(mut self) -> Result<Diagnostics, TransportError> {
        let (tx, rx) = oneshot::channel();
        self.cmd
            .send(Command::Shutdown(tx))
            .await
            .map_err(|_| TransportError::Closed)?;
        let d = rx.await.map_err(|_| TransportError::Closed)?;
        if let Some(t) = self.task.take() {
            // The task has already answered; a join error here would be a panic we cannot add to.
            let _ = t.await;
        }
        Ok(d)
    }
}

/// The stream's task: one [`NetftDriver`] and its link; commands arrive as the driver's other
/// future.
struct Task {
    driver: NetftDriver,
    link: Link,
    cmd: mpsc::Receiver<Command>,
    latest: watch::Sender<Option<Sample>>,
    records: Option<mpsc::Sender<Sample>>,
    events: mpsc::Sender<Event>,
    diag_tx: watch::Sender<Diagnostics>,
    diag: Diagnostics,
    rate_window_start: Duration,
    rate_window_count: u64,
    last_publish: Duration,
}

const RECV_BUF_BYTES: usize = 65_536;

impl Task {
    fn drain_events(&mut self) {
        let mut newest = None;
        while let Some(ev) = self.link.poll_event() {
            match ev {
                Event::Sample(s) => {
                    if s.order == super::link::Order::InOrder {
                        newest = Some(s);
                        self.rate_window_count += 1;
                    }
                    if let Some(tx) = &self.records
                        && tx.try_send(s).is_err()
                    {
                        self.diag.records_overflow += 1;
                    }
                }
                other => {
                    if self.events.try_send(other).is_err() {
                        self.diag.events_overflow += 1;
                    }
                }
            }
        }
        if let Some(s) = newest {
            self.latest.send_replace(Some(s));
        }
    }

    fn snapshot(&mut self, now: Duration) -> Diagnostics {
        let span = now.saturating_sub(self.rate_window_start);
        if span >= Duration::from_secs(1) {
            self.diag.rate_hz = self.rate_window_count as f64 / span.as_secs_f64();
            self.rate_window_start = now;
            self.rate_window_count = 0;
        }
        self.diag.counters = *self.link.counters();
        let socket = self.driver.socket_counters();
        self.diag.connection_refused = socket.connection_refused;
        self.diag.socket_errors = socket.socket_errors;
        self.diag.max_drain_batch = socket.max_drain_batch;
        self.diag.state = self.link.state();
        self.diag.last_status = self.link.last_status();
        self.diag.last_status_text = self.diag.last_status.to_string();
        self.diag.latest_age = self.link.last_valid_at().map(|t| now.saturating_sub(t));
        self.diag.record_backlog = self
            .records
            .as_ref()
            .map_or(0, |tx| tx.max_capacity() - tx.capacity());
        self.diag.clone()
    }

    fn publish(&mut self, now: Duration, force: bool) {
        if force || now.saturating_sub(self.last_publish) >= Duration::from_millis(50) {
            self.last_publish = now;
            let d = self.snapshot(now);
            self.diag_tx.send_replace(d);
        }
    }

    async fn run(mut self) {
        let now = self.driver.now();
        self.link.start(now);
        loop {
            let wake = self
                .driver
                .wait(&mut self.link, None, self.cmd.recv())
                .await;
            if let Wake::Other(cmd) = wake {
                let now = self.driver.now();
                match cmd {
                    None => {
                        self.link.stop(now);
                        self.driver.flush(&mut self.link).await;
                        return;
                    }
                    Some(Command::Shutdown(tx)) => {
                        self.link.stop(now);
                        self.driver.flush(&mut self.link).await;
                        self.drain_events();
                        let d = self.snapshot(now);
                        let _ = tx.send(d);
                        return;
                    }
                    Some(Command::Diagnostics(tx)) => {
                        self.drain_events();
                        let d = self.snapshot(now);
                        let _ = tx.send(d);
                    }
                    Some(Command::Tare(w)) => self.link.tare(now, w),
                    Some(Command::DeviceBias) => self.link.device_bias(),
                    Some(Command::ResetLatch) => self.link.reset_latch(),
                    Some(Command::Restart) => self.link.start(now),
                }
            }
            self.drain_events();
            let now = self.driver.now();
            self.publish(now, false);
        }
    }
}
