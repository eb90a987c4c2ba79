//! The one async driver of a Net F/T box: [`NetftDriver::open`] (configuration discovery, the RDT
//! socket) and one wait → feed → flush loop around a pure peer.
//!
//! The peer is the RDT state machine: the [`Link`] itself for a client of one box, or whatever
//! holds the link (palpate's host, which drives a whole cell). The driver owns only the IO and the
//! clock; the peer owns every decision. Everything that talks to a box goes through it: the
//! real-time runner (which feeds the host from [`NetftDriver::feed`] inside its own `select!` over
//! both devices), the bench tools and [`super::stream::NetFtStream`] (which call
//! [`NetftDriver::wait`]).
//!
//! Time is the driver's epoch (an [`Instant`] the caller chooses, so two drivers can share one
//! clock) plus [`Instant::elapsed`]: the peer sees `Duration`s since it.
//!
//! ```no_run
//! # async fn demo() -> Result<(), palpate_adapters::netft::TransportError> {
//! use std::time::Duration;
//! use palpate_adapters::netft::driver::{NetftDriver, Wake};
//! use palpate_adapters::netft::{Event, LinkConfig, TransportConfig};
//!
//! // The box at its factory address: discover its configuration, open the RDT socket.
//! let config = TransportConfig::new("192.168.1.1".parse().unwrap());
//! let mut driver = NetftDriver::open(&config, tokio::time::Instant::now()).await?;
//! let mut link = driver.link(LinkConfig::default());
//! link.start(driver.now());
//! let until = driver.now() + Duration::from_secs(1);
//! let mut samples = 0;
//! while driver.now() < until {
//!     // Wait for datagrams or the link's next deadline; nothing else to wait for here.
//!     if let Wake::Other(()) = driver.wait(&mut link, Some(until), std::future::pending()).await {
//!         break;
//!     }
//!     while let Some(event) = link.poll_event() {
//!         if let Event::Sample(s) = event {
//!             samples += 1;
//!             let [fx, fy, fz, ..] = s.wrench;
//!             println!("{fx:.3} {fy:.3} {fz:.3} N");
//!         }
//!     }
//! }
//! link.stop(driver.now());
//! driver.flush(&mut link).await;
//! println!("{samples} samples");
//! # Ok(()) }
//! ```

use std::future::Future;
use std::io;
use std::net::SocketAddr;
use std::time::Duration;

use tokio::time::Instant;

use super::config::DeviceConfig;
use super::link::{Link, LinkConfig};
use super::transport::{
    RdtSocket, SocketCounters, TransportConfig, TransportError, discover_config,
};
use super::wire::{ForceUnit, RDT_REQUEST_LEN, TorqueUnit};
use crate::runtime::{earliest, sleep_until};

/// What a [`NetftDriver`] drives: the RDT state machine, or anything that holds one.
pub trait RdtPeer {
    /// The peer's next deadline (time since the driver's epoch), if it has one.
    fn poll_timeout(&self) -> Option<Duration>;
    /// A datagram arrived at `now`.
    fn handle_datagram(&mut self, now: Duration, bytes: &[u8]);
    /// The deadline of [`RdtPeer::poll_timeout`] has passed at `now`.
    fn handle_timeout(&mut self, now: Duration);
    /// The next request for the box, sent at `now`.
    fn poll_transmit(&mut self, now: Duration) -> Option<[u8; RDT_REQUEST_LEN]>;
}

impl RdtPeer for Link {
    fn poll_timeout(&self) -> Option<Duration> {
        Self::poll_timeout(self)
    }

    fn handle_datagram(&mut self, now: Duration, bytes: &[u8]) {
        // Malformed datagrams are counted and reported (as events) by the link.
        let _ = Self::handle_datagram(self, now, bytes);
    }

    fn handle_timeout(&mut self, now: Duration) {
        Self::handle_timeout(self, now);
    }

    fn poll_transmit(&mut self, _now: Duration) -> Option<[u8; RDT_REQUEST_LEN]> {
        Self::poll_transmit(self)
    }
}

/// What ended one [`NetftDriver::wait`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake<T> {
    /// Datagrams arrived; the peer has them.
    Data,
    /// A deadline passed (the caller's or the peer's); the peer's was handled.
    Timer,
    /// The caller's other future completed first, with this output.
    Other(T),
}

/// A Net F/T box: its discovered configuration and its RDT socket.
#[derive(Debug)]
pub struct NetftDriver {
    epoch: Instant,
    rdt: RdtSocket,
    device: DeviceConfig,
    requested_rcvbuf_bytes: usize,
}

impl NetftDriver {
    /// Discovers the box's active configuration ([`discover_config`]: the override, else HTTP
    /// `netftapi2.xml`, else TCP READCALINFO) and opens the RDT socket to it. The stream is not
    /// started: that is the peer's request.
    ///
    /// # Errors
    /// Discovery failed ([`TransportError::Config`]) or a socket setup step failed
    /// ([`TransportError::Socket`] names it).
    pub async fn open(config: &TransportConfig, epoch: Instant) -> Result<Self, TransportError> {
        let device = discover_config(config).await?;
        if device.scaling.force_unit != ForceUnit::N || device.scaling.torque_unit != TorqueUnit::Nm
        {
            tracing::warn!(
                force = device.scaling.force_unit.name(),
                torque = device.scaling.torque_unit.name(),
                "box units are not N / N·m; converting"
            );
        }
        if let Some(rs) = device.runstat
            && !rs.is_healthy()
        {
            tracing::warn!(runstat = %rs, "box reports a non-healthy runstat");
        }
        let rdt = RdtSocket::open(
            SocketAddr::new(config.box_ip, config.rdt_port),
            config.rcvbuf_bytes,
            config.drain_batch_max,
        )?;
        Ok(Self {
            epoch,
            rdt,
            device,
            requested_rcvbuf_bytes: config.rcvbuf_bytes,
        })
    }

    /// Time since the driver's epoch.
    #[must_use]
    pub fn now(&self) -> Duration {
        self.epoch.elapsed()
    }

    /// The driver's epoch.
    #[must_use]
    pub const fn epoch(&self) -> Instant {
        self.epoch
    }

    /// The configuration in use.
    #[must_use]
    pub const fn config(&self) -> &DeviceConfig {
        &self.device
    }

    /// `base` with the discovered calibration scaling and RDT rate.
    #[must_use]
    pub fn link_config(&self, base: LinkConfig) -> LinkConfig {
        LinkConfig {
            scaling: self.device.scaling,
            rdt_rate_hz: self.device.rdt_rate_hz,
            ..base
        }
    }

    /// A link for this box (configured by [`NetftDriver::link_config`]), made now.
    #[must_use]
    pub fn link(&self, base: LinkConfig) -> Link {
        Link::new(self.link_config(base), self.now())
    }

    /// The requested `SO_RCVBUF`, bytes.
    #[must_use]
    pub const fn requested_rcvbuf_bytes(&self) -> usize {
        self.requested_rcvbuf_bytes
    }

    /// The granted `SO_RCVBUF`, bytes.
    #[must_use]
    pub const fn granted_rcvbuf_bytes(&self) -> usize {
        self.rdt.granted_rcvbuf_bytes()
    }

    /// What the socket counted.
    #[must_use]
    pub const fn socket_counters(&self) -> &SocketCounters {
        self.rdt.counters()
    }

    /// The socket's local address.
    ///
    /// # Errors
    /// The OS could not say.
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.rdt.local_addr()
    }

    /// Waits until datagrams (or an error report) can be read. Cancel-safe: for a caller's own
    /// `select!` over several devices, followed by [`NetftDriver::feed`].
    pub async fn readable(&self) {
        if let Err(e) = self.rdt.readable().await {
            tracing::debug!(error = %e, "RDT socket");
        }
    }

    /// Hands every datagram queued now (up to the batch bound) to `peer`, each at its own receive
    /// time; returns how many.
    pub fn feed<P: RdtPeer + ?Sized>(&mut self, peer: &mut P) -> usize {
        let epoch = self.epoch;
        self.rdt
            .drain(|bytes| peer.handle_datagram(epoch.elapsed(), bytes))
    }

    /// Sends every request `peer` has; returns how many.
    pub async fn flush<P: RdtPeer + ?Sized>(&mut self, peer: &mut P) -> usize {
        let mut sent = 0;
        while let Some(request) = peer.poll_transmit(self.now()) {
            self.rdt.send(&request).await;
            sent += 1;
        }
        sent
    }

    /// One turn of the loop: sends what `peer` transmits; waits for datagrams, the peer's
    /// deadline, `until` (time since the epoch) or `other`, whichever comes first; feeds what
    /// arrived; handles the peer's deadline if it has passed; and sends what the peer transmits
    /// then. `other` goes first when several are ready (a command channel, Ctrl-C); it is dropped
    /// when something else wakes the driver, so it must be cancel-safe.
    pub async fn wait<P, F>(
        &mut self,
        peer: &mut P,
        until: Option<Duration>,
        other: F,
    ) -> Wake<F::Output>
    where
        P: RdtPeer + ?Sized,
        F: Future,
    {
        self.flush(peer).await;
        let at = earliest(peer.poll_timeout(), until);
        let epoch = self.epoch;
        let wake = tokio::select! {
            biased;
            out = other => Wake::Other(out),
            () = self.readable() => {
                self.feed(peer);
                Wake::Data
            }
            () = sleep_until(at.map(|t| epoch + t)) => Wake::Timer,
        };
        let now = self.now();
        if peer.poll_timeout().is_some_and(|t| now >= t) {
            peer.handle_timeout(now);
        }
        self.flush(peer).await;
        wake
    }
}
