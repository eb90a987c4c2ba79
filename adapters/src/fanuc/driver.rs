//! The one async driver of an R-J3iB: [`FanucDriver::open`] (TCP to the motion and state servers,
//! or one serial line) and one wait → feed → flush loop around a pure peer.
//!
//! The peer is the simple_message state machine: the [`Link`] itself for a client of one robot, or
//! whatever holds the link (palpate's host, which drives a whole cell). The driver owns only the
//! streams and the clock; the peer owns every decision, the envelope and the depth limit among
//! them. Everything that talks to a robot goes through it: the real-time runner (which feeds the
//! host from [`FanucDriver::feed`] inside its own `select!` over both devices), the bench tools and
//! [`super::client::FanucClient`] (which call [`FanucDriver::wait`]).
//!
//! ```no_run
//! # async fn demo() -> Result<(), palpate_adapters::fanuc::TransportError> {
//! use std::time::Duration;
//! use palpate_adapters::fanuc::driver::{FanucDriver, RobotAddress, Wake};
//! use palpate_adapters::fanuc::{Envelope, Event, Link, LinkConfig, Pose, Termination};
//!
//! let address = RobotAddress::Tcp {
//!     motion: "192.168.0.2:11000".parse().unwrap(),
//!     state: "192.168.0.2:11002".parse().unwrap(),
//!     timeout: Duration::from_secs(5),
//! };
//! let mut robot = FanucDriver::open(&address, tokio::time::Instant::now()).await?;
//! // The cell's own envelope: the box, the depth floor, the step and speed limits (mm, mm/s).
//! let envelope = Envelope {
//!     x_min_mm: 300.0, x_max_mm: 500.0, y_min_mm: -100.0, y_max_mm: 100.0,
//!     z_min_box_mm: 0.0, z_max_mm: 150.0, z_floor_mm: 34.0,
//!     step_max_mm: 2.0, speed_max_mm_s: 25.0,
//! };
//! let mut link = Link::new(LinkConfig::new(envelope), robot.now());
//! link.arm(robot.now()).unwrap();
//! // Turn the loop until the robot has accepted the RESET.
//! loop {
//!     robot.wait(&mut link, None, std::future::pending::<()>()).await;
//!     if let Some(Event::Armed) = link.poll_event() {
//!         break;
//!     }
//! }
//! let target = Pose { x_mm: 400.0, y_mm: 0.0, z_mm: 60.0, w_deg: 180.0, p_deg: 0.0, r_deg: 0.0 };
//! link.send_move(robot.now(), target, 10.0, Termination::Fine).unwrap();
//! let until = robot.now() + Duration::from_secs(2);
//! while robot.now() < until {
//!     if let Wake::Timer = robot.wait(&mut link, Some(until), std::future::pending::<()>()).await {
//!         continue;
//!     }
//! }
//! link.stop(robot.now());
//! robot.close(&mut link).await;
//! # Ok(()) }
//! ```

use std::future::Future;
use std::net::SocketAddr;
use std::time::Duration;

use tokio::time::Instant;

use super::link::{Link, Port};
use super::transport::{RobotIo, RobotRead, TransportError};
use crate::runtime::{earliest, sleep_until};

/// What a [`FanucDriver`] drives: the simple_message state machine, or anything that holds one.
pub trait RobotPeer {
    /// The peer's next deadline (time since the driver's epoch), if it has one.
    fn poll_timeout(&self) -> Option<Duration>;
    /// Bytes arrived on `port` at `now`.
    fn handle_bytes(&mut self, now: Duration, port: Port, bytes: &[u8]);
    /// The stream on `port` ended (closed by the robot, or a write to it failed).
    fn handle_closed(&mut self, now: Duration, port: Port);
    /// The deadline of [`RobotPeer::poll_timeout`] has passed at `now`.
    fn handle_timeout(&mut self, now: Duration);
    /// The next message for the motion port (the serial line), sent at `now`.
    fn poll_transmit(&mut self, now: Duration) -> Option<Vec<u8>>;
}

impl RobotPeer for Link {
    fn poll_timeout(&self) -> Option<Duration> {
        Self::poll_timeout(self)
    }

    fn handle_bytes(&mut self, now: Duration, port: Port, bytes: &[u8]) {
        Self::handle_bytes(self, now, port, bytes);
    }

    fn handle_closed(&mut self, now: Duration, port: Port) {
        self.handle_disconnect(now, port);
    }

    fn handle_timeout(&mut self, now: Duration) {
        Self::handle_timeout(self, now);
    }

    fn poll_transmit(&mut self, _now: Duration) -> Option<Vec<u8>> {
        Self::poll_transmit(self)
    }
}

/// Where the robot is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RobotAddress {
    /// The KAREL socket servers: motion (commands, replies, heartbeats) and state (STATUS,
    /// CART_STATE) over TCP, each connected within `timeout`.
    Tcp {
        /// The motion server.
        motion: SocketAddr,
        /// The state server.
        state: SocketAddr,
        /// How long each connect may take.
        timeout: Duration,
    },
    #[cfg(feature = "serial")]
    /// One RS-232 line (8N1, no flow control) carrying both.
    Serial {
        /// The device path.
        path: String,
        /// The baud rate.
        baud_rate: u32,
    },
}

impl std::fmt::Display for RobotAddress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Tcp { motion, state, .. } => write!(f, "tcp {motion} (motion), {state} (state)"),
            #[cfg(feature = "serial")]
            Self::Serial { path, baud_rate } => write!(f, "serial {path} at {baud_rate} Bd"),
        }
    }
}

/// What ended one [`FanucDriver::wait`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake<T> {
    /// Bytes arrived on `port`; the peer has them, and [`FanucDriver::last_bytes`] shows them.
    Bytes {
        /// Which port.
        port: Port,
        /// How many.
        len: usize,
    },
    /// The stream on `port` closed; the peer was told.
    Closed {
        /// Which port.
        port: Port,
    },
    /// A deadline passed (the caller's or the peer's); the peer's was handled.
    Timer,
    /// The caller's other future completed first, with this output.
    Other(T),
}

/// A robot: its streams and where they go.
#[derive(Debug)]
pub struct FanucDriver {
    epoch: Instant,
    io: RobotIo,
    address: Option<RobotAddress>,
    reconnects: u32,
}

impl FanucDriver {
    /// Connects to the robot at `address`. Nothing is sent: the peer speaks first.
    ///
    /// # Errors
    /// [`TransportError::Connect`] naming the endpoint that failed.
    pub async fn open(address: &RobotAddress, epoch: Instant) -> Result<Self, TransportError> {
        Ok(Self {
            epoch,
            io: connect(address).await?,
            address: Some(address.clone()),
            reconnects: 0,
        })
    }

    /// Drives streams already open (a test's duplex pipe, a pre-opened line); such a driver cannot
    /// reconnect.
    #[must_use]
    pub const fn over(io: RobotIo, epoch: Instant) -> Self {
        Self {
            epoch,
            io,
            address: None,
            reconnects: 0,
        }
    }

    /// Time since the driver's epoch.
    #[must_use]
    pub fn now(&self) -> Duration {
        self.epoch.elapsed()
    }

    /// Whether the motion stream (the serial line) is still open.
    #[must_use]
    pub fn connected(&self) -> bool {
        self.io.motion_open()
    }

    /// Reconnections made by [`FanucDriver::reconnect`].
    #[must_use]
    pub const fn reconnects(&self) -> u32 {
        self.reconnects
    }

    /// Waits for bytes on either port. Cancel-safe: for a caller's own `select!` over several
    /// devices, followed by [`FanucDriver::feed`].
    pub async fn read(&mut self) -> RobotRead {
        self.io.read().await
    }

    /// The bytes of the last [`RobotRead::Bytes`] (or [`Wake::Bytes`]) on `port`.
    #[must_use]
    pub fn last_bytes(&self, port: Port, len: usize) -> &[u8] {
        self.io.bytes(port, len)
    }

    /// Hands what [`FanucDriver::read`] got to `peer`.
    pub fn feed<P: RobotPeer + ?Sized>(&mut self, read: RobotRead, peer: &mut P) {
        let now = self.now();
        match read {
            RobotRead::Bytes { port, len } => {
                peer.handle_bytes(now, port, self.io.bytes(port, len))
            }
            RobotRead::Closed { port } => peer.handle_closed(now, port),
        }
    }

    /// Writes every message `peer` has; a failed write tells the peer the motion port closed.
    pub async fn flush<P: RobotPeer + ?Sized>(&mut self, peer: &mut P) {
        while let Some(bytes) = peer.poll_transmit(self.now()) {
            if self.io.write(&bytes).await.is_err() {
                let now = self.now();
                peer.handle_closed(now, Port::Motion);
            }
        }
    }

    /// One turn of the loop: writes what `peer` transmits; waits for robot bytes, the peer's
    /// deadline, `until` (time since the epoch) or `other`, whichever comes first; feeds what
    /// arrived; handles the peer's deadline if it has passed; and writes what the peer transmits
    /// then. `other` goes first when several are ready; it is dropped when something else wakes
    /// the driver, so it must be cancel-safe.
    pub async fn wait<P, F>(
        &mut self,
        peer: &mut P,
        until: Option<Duration>,
        other: F,
    ) -> Wake<F::Output>
    where
        P: RobotPeer + ?Sized,
        F: Future,
    {
        self.flush(peer).await;
        let at = earliest(peer.poll_timeout(), until);
        let epoch = self.epoch;
        let wake = tokio::select! {
            biased;
            out = other => Wake::Other(out),
            read = self.io.read() => {
                self.feed(read, peer);
                match read {
                    RobotRead::Bytes { port, len } => Wake::Bytes { port, len },
                    RobotRead::Closed { port } => Wake::Closed { port },
                }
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

    /// Connects again (after a connection closed). Tell the link
    /// ([`Link::handle_connect`], both ports) afterwards; a latched link stays latched.
    ///
    /// # Errors
    /// [`TransportError::Connect`] naming the endpoint that failed, or [`TransportError::Closed`]
    /// for a driver made with [`FanucDriver::over`].
    pub async fn reconnect(&mut self) -> Result<(), TransportError> {
        let address = self.address.clone().ok_or(TransportError::Closed)?;
        self.io.shutdown().await;
        self.io = connect(&address).await?;
        self.reconnects += 1;
        Ok(())
    }

    /// Writes what `peer` still transmits and closes the streams (the robot's server sees the
    /// client go).
    pub async fn close<P: RobotPeer + ?Sized>(mut self, peer: &mut P) {
        self.flush(peer).await;
        self.io.shutdown().await;
    }
}

async fn connect(address: &RobotAddress) -> Result<RobotIo, TransportError> {
    match address {
        RobotAddress::Tcp {
            motion,
            state,
            timeout,
        } => RobotIo::connect_tcp(*motion, *state, *timeout).await,
        #[cfg(feature = "serial")]
        RobotAddress::Serial { path, baud_rate } => RobotIo::open_serial(path, *baud_rate),
    }
}
