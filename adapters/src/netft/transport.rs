//! The tokio transport: configuration discovery (HTTP, TCP fallback, override) and the RDT socket
//! (`RdtSocket`: a large receive buffer, drain-all receive, send) that the
//! [`super::driver::NetftDriver`] owns.

use std::io;
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr};
use std::time::Duration;

#[cfg(feature = "http")]
use bytes::Bytes;
#[cfg(feature = "http")]
use http_body_util::{BodyExt, Empty};
use thiserror::Error;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpStream, UdpSocket};

use super::config::DeviceConfig;
#[cfg(feature = "http")]
use super::config::{ConfigError, parse_netftapi2};
#[cfg(feature = "http")]
use super::http::Request;
use super::link::LinkConfig;
use super::wire::{self, CalInfo, TcpCommand};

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

#[cfg(feature = "http")]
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

#[cfg(feature = "http")]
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

#[cfg(feature = "http")]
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
    #[cfg(not(feature = "http"))]
    let http_err = String::from("not read: palpate-adapters is built without its http feature");
    #[cfg(feature = "http")]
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

/// What an `RdtSocket` counted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct SocketCounters {
    /// Datagrams received.
    pub datagrams: u64,
    /// ICMP port-unreachable reports (the box's port closed: a reboot, another client).
    pub connection_refused: u64,
    /// Other receive and send errors.
    pub socket_errors: u64,
    /// The most datagrams one `RdtSocket::drain` read.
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

/// The receive buffer of one datagram, bytes (more than any RDT datagram).
const RECV_BUF_BYTES: usize = 65_536;
