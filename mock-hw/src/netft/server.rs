//! Loopback servers (tokio) around the pure box model: UDP RDT, TCP 49151 and HTTP.
//!
//! Each server binds the address it is given (port 0 = any free port) and returns the bound
//! address before serving, so tests wait on readiness, never on sleeps. All three share one model
//! behind a mutex and one clock (model time = time since [`MockClock`] was made).

use std::io;
use std::net::{Ipv4Addr, SocketAddr};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::Duration;

use bytes::Bytes;
use http_body_util::Full;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, UdpSocket};
use tokio::sync::watch;
use tokio::task::JoinHandle;
use tokio::time::Instant;

use adapters::netft::wire;

use super::faults::{FaultOptions, Injected};
use super::model::NetFtBox;
use super::settings::NetFtOptions;
use super::source::ForceSource;

/// The model type the servers share.
pub type BoxModel = NetFtBox<Box<dyn ForceSource + Send>>;

/// A model shared by the servers.
#[derive(Clone)]
pub struct SharedModel(Arc<Mutex<BoxModel>>);

impl std::fmt::Debug for SharedModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("SharedModel")
    }
}

impl SharedModel {
    /// Wraps a model.
    #[must_use]
    pub fn new(model: BoxModel) -> Self {
        Self(Arc::new(Mutex::new(model)))
    }

    /// Locks the model (a poisoned lock is recovered: the model has no invariants a panic breaks
    /// half-way that matter for a test double).
    pub fn lock(&self) -> MutexGuard<'_, BoxModel> {
        self.0.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// The shared clock: model time is the time since this was created.
#[derive(Debug, Clone, Copy)]
pub struct MockClock {
    epoch: Instant,
}

impl MockClock {
    /// A clock starting now.
    #[must_use]
    pub fn start() -> Self {
        Self {
            epoch: Instant::now(),
        }
    }

    /// Model time now.
    #[must_use]
    pub fn now(&self) -> Duration {
        self.epoch.elapsed()
    }

    /// The instant of a model time.
    #[must_use]
    pub fn instant(&self, t: Duration) -> Instant {
        self.epoch + t
    }
}

/// A log of datagram send instants: `(rdt_sequence of the datagram's last record, instant)`.
pub type SendLog = Arc<Mutex<Vec<(u32, std::time::Instant)>>>;

/// Serves RDT on UDP. Returns the bound address and the task.
pub async fn spawn_udp(
    model: SharedModel,
    clock: MockClock,
    addr: SocketAddr,
    mut shutdown: watch::Receiver<bool>,
    send_log: Option<SendLog>,
) -> io::Result<(SocketAddr, JoinHandle<()>)> {
    let sock = UdpSocket::bind(addr).await?;
    let local = sock.local_addr()?;
    let task = tokio::spawn(async move {
        let mut sock = Some(sock);
        let mut buf = vec![0u8; 2048];
        let mut out = Vec::with_capacity(1024);
        loop {
            let Some(s) = sock.as_ref() else { return };
            let deadline = model.lock().next_deadline().map(|t| clock.instant(t));
            let sleep = adapters::runtime::sleep_until(deadline);
            tokio::select! {
                biased;
                _ = shutdown.changed() => return,
                r = s.recv_from(&mut buf) => {
                    if let Ok((n, peer)) = r {
                        let now = clock.now();
                        // The box ignores bad requests; the model counts them.
                        let _ = model.lock().handle_rdt_request(now, peer, buf.get(..n).unwrap_or(&[]));
                    }
                }
                () = sleep => {}
            }
            let now = clock.now();
            let closed_until = {
                let mut m = model.lock();
                out.clear();
                while out.len() < 4096 {
                    match m.poll_datagram(now) {
                        Some(d) => out.push(d),
                        None => break,
                    }
                }
                m.faults()
                    .port_closed
                    .filter(|w| w.contains(now))
                    .map(|w| w.end())
            };
            for (peer, bytes) in out.drain(..) {
                // Loopback send errors (the client went away) are not the box's problem.
                let _ = s.send_to(&bytes, peer).await;
                if let Some(log) = &send_log {
                    let rdt = bytes
                        .len()
                        .checked_sub(wire::RDT_RECORD_LEN)
                        .and_then(|at| bytes.get(at..at + 4))
                        .and_then(|b| <[u8; 4]>::try_from(b).ok())
                        .map_or(0, u32::from_be_bytes);
                    log.lock()
                        .unwrap_or_else(PoisonError::into_inner)
                        .push((rdt, std::time::Instant::now()));
                }
            }
            if let Some(until) = closed_until {
                // Close the port: the kernel answers ICMP port unreachable until we rebind.
                drop(sock.take());
                tokio::select! {
                    _ = shutdown.changed() => return,
                    () = tokio::time::sleep_until(clock.instant(until)) => {}
                }
                match UdpSocket::bind(local).await {
                    Ok(s) => sock = Some(s),
                    Err(e) => {
                        tracing::error!(error = %e, %local, "mock Net F/T could not reopen its UDP port");
                        return;
                    }
                }
            }
        }
    });
    Ok((local, task))
}

/// Serves the TCP 49151 command interface. Returns the bound address and the task.
pub async fn spawn_tcp(
    model: SharedModel,
    clock: MockClock,
    addr: SocketAddr,
    mut shutdown: watch::Receiver<bool>,
) -> io::Result<(SocketAddr, JoinHandle<()>)> {
    let listener = TcpListener::bind(addr).await?;
    let local = listener.local_addr()?;
    let task = tokio::spawn(async move {
        loop {
            let accepted = tokio::select! {
                _ = shutdown.changed() => return,
                a = listener.accept() => a,
            };
            let Ok((mut stream, _)) = accepted else {
                continue;
            };
            let model = model.clone();
            let mut shutdown = shutdown.clone();
            tokio::spawn(async move {
                let mut cmd = [0u8; wire::TCP_COMMAND_LEN];
                loop {
                    let r = tokio::select! {
                        _ = shutdown.changed() => return,
                        r = stream.read_exact(&mut cmd) => r,
                    };
                    if r.is_err() {
                        return;
                    }
                    let reply = model.lock().handle_tcp_command(clock.now(), &cmd);
                    let Ok(reply) = reply else { return };
                    if stream.write_all(&reply).await.is_err() {
                        return;
                    }
                }
            });
        }
    });
    Ok((local, task))
}

/// Serves the web interface (XML pages and CGI settings) with hyper. Returns the bound address and
/// the task.
pub async fn spawn_http(
    model: SharedModel,
    clock: MockClock,
    addr: SocketAddr,
    mut shutdown: watch::Receiver<bool>,
) -> io::Result<(SocketAddr, JoinHandle<()>)> {
    let listener = TcpListener::bind(addr).await?;
    let local = listener.local_addr()?;
    let task = tokio::spawn(async move {
        loop {
            let accepted = tokio::select! {
                _ = shutdown.changed() => return,
                a = listener.accept() => a,
            };
            let Ok((stream, _)) = accepted else { continue };
            let model = model.clone();
            tokio::spawn(async move {
                let svc = hyper::service::service_fn(
                    move |req: hyper::Request<hyper::body::Incoming>| {
                        let model = model.clone();
                        async move {
                            let target = req.uri().path_and_query().map_or_else(
                                || req.uri().path().to_owned(),
                                |p| p.as_str().to_owned(),
                            );
                            let reply = if req.method() == hyper::Method::GET {
                                model.lock().handle_http_get(clock.now(), &target)
                            } else {
                                super::model::HttpReply {
                                    status: 405,
                                    content_type: "text/plain",
                                    location: None,
                                    body: "GET only".into(),
                                }
                            };
                            let mut b = hyper::Response::builder()
                                .status(reply.status)
                                .header(hyper::header::CONTENT_TYPE, reply.content_type);
                            if let Some(loc) = &reply.location {
                                b = b.header(hyper::header::LOCATION, loc.as_str());
                            }
                            b.body(Full::new(Bytes::from(reply.body)))
                        }
                    },
                );
                let io = hyper_util::rt::TokioIo::new(stream);
                // A client hanging up mid-request is not an error of the box.
                let _ = hyper::server::conn::http1::Builder::new()
                    .serve_connection(io, svc)
                    .await;
            });
        }
    });
    Ok((local, task))
}

/// Ports for [`MockNetFt::spawn`] (0 = any free port); all servers bind 127.0.0.1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MockPorts {
    /// RDT UDP port.
    pub udp: u16,
    /// TCP command port.
    pub tcp: u16,
    /// HTTP port.
    pub http: u16,
    /// Log every datagram's send instant (for latency benchmarks).
    pub log_send_times: bool,
}

/// A complete emulated Net F/T box on 127.0.0.1: UDP RDT, TCP 49151 and HTTP.
#[derive(Debug)]
pub struct MockNetFt {
    model: SharedModel,
    clock: MockClock,
    udp_addr: SocketAddr,
    tcp_addr: SocketAddr,
    http_addr: SocketAddr,
    shutdown: watch::Sender<bool>,
    tasks: Vec<JoinHandle<()>>,
    send_log: Option<SendLog>,
}

impl MockNetFt {
    /// Builds the model and spawns the three servers.
    pub async fn spawn(
        opts: NetFtOptions,
        source: Box<dyn ForceSource + Send>,
        ports: MockPorts,
    ) -> io::Result<Self> {
        let clock = MockClock::start();
        let model = SharedModel::new(NetFtBox::new(opts, source));
        let (tx, rx) = watch::channel(false);
        let ip = Ipv4Addr::LOCALHOST;
        let send_log = ports
            .log_send_times
            .then(|| Arc::new(Mutex::new(Vec::with_capacity(1 << 20))));
        let (udp_addr, t1) = spawn_udp(
            model.clone(),
            clock,
            (ip, ports.udp).into(),
            rx.clone(),
            send_log.clone(),
        )
        .await?;
        let (tcp_addr, t2) =
            spawn_tcp(model.clone(), clock, (ip, ports.tcp).into(), rx.clone()).await?;
        let (http_addr, t3) = spawn_http(model.clone(), clock, (ip, ports.http).into(), rx).await?;
        Ok(Self {
            model,
            clock,
            udp_addr,
            tcp_addr,
            http_addr,
            shutdown: tx,
            tasks: vec![t1, t2, t3],
            send_log,
        })
    }

    /// The RDT address.
    #[must_use]
    pub const fn udp_addr(&self) -> SocketAddr {
        self.udp_addr
    }

    /// The TCP command address.
    #[must_use]
    pub const fn tcp_addr(&self) -> SocketAddr {
        self.tcp_addr
    }

    /// The HTTP address.
    #[must_use]
    pub const fn http_addr(&self) -> SocketAddr {
        self.http_addr
    }

    /// Model time now.
    #[must_use]
    pub fn now(&self) -> Duration {
        self.clock.now()
    }

    /// The shared model.
    #[must_use]
    pub fn model(&self) -> &SharedModel {
        &self.model
    }

    /// What has been injected so far.
    #[must_use]
    pub fn injected(&self) -> Injected {
        *self.model.lock().injected()
    }

    /// Replaces the fault knobs.
    pub fn set_faults(&self, faults: FaultOptions) {
        self.model.lock().set_faults(faults);
    }

    /// The send log, if enabled.
    #[must_use]
    pub fn send_log(&self) -> Option<&SendLog> {
        self.send_log.as_ref()
    }

    /// Stops the servers.
    pub async fn shutdown(mut self) {
        let _ = self.shutdown.send(true);
        for t in self.tasks.drain(..) {
            let _ = t.await;
        }
    }
}

impl Drop for MockNetFt {
    fn drop(&mut self) {
        let _ = self.shutdown.send(true);
    }
}
