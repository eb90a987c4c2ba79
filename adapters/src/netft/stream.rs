//! [`NetFtStream`]: a task around [`NetftDriver`] for callers that want channels instead of a
//! loop of their own.
//!
//! Stream contract: the task runs [`NetftDriver::wait`] with the command channel as its other
//! future; on readiness the driver drains the socket (bounded batch) before looking at anything
//! else; every in-order sample is published on a `watch` channel (newest wins, for control) and
//! every sample is offered to a bounded recording channel (overflow counted, never blocking).
//! Dropping the handle or calling [`NetFtStream::shutdown`] sends the RDT stop request.

use std::net::SocketAddr;
use std::time::Duration;

use tokio::sync::{mpsc, oneshot, watch};
use tokio::time::Instant;

use super::config::DeviceConfig;
use super::driver::{NetftDriver, Wake};
use super::link::{Event, Link, LinkCounters, LinkState, Sample};
use super::transport::{TransportConfig, TransportError};
use super::wire::Status;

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
