//! [`FanucClient`]: a task around [`FanucDriver`] for callers that want channels instead of a loop
//! of their own.
//!
//! The client's task owns the link and turns [`FanucDriver::wait`] with the command channel as its
//! other future: after each turn it publishes the link's events and a [`Snapshot`]. Time is
//! `Instant::elapsed` since the task's epoch.

use std::net::SocketAddr;
use std::pin::Pin;
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncWrite};
use tokio::sync::{mpsc, oneshot, watch};
use tokio::task::JoinHandle;
use tokio::time::Instant;

use crate::fanuc::driver::{FanucDriver, Wake};
use crate::fanuc::link::{ArmError, Event, Fault, Link, LinkConfig, MoveError};
use crate::fanuc::transport::{RobotIo, RobotStream, TransportError};
use crate::fanuc::wire::{CartState, Pose, RobotStatus, Termination};

/// Depth of the event channel; older events are dropped (and counted) when the caller lags.
const EVENT_CHANNEL_DEPTH: usize = 1024;
/// How long [`FanucClient::connect_tcp`] waits for each server.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(5);

/// Latest link state, published after every loop iteration.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Snapshot {
    /// Armed.
    pub armed: bool,
    /// Latching fault, if latched.
    pub latched: Option<Fault>,
    /// Latest STATUS.
    pub status: Option<RobotStatus>,
    /// Latest CART_STATE.
    pub state: Option<CartState>,
    /// Moves in flight.
    pub moves_in_flight: usize,
    /// Events dropped because the caller did not read them.
    pub events_dropped: u64,
}

enum Command {
    Move {
        target: Pose,
        speed_mm_s: f32,
        termination: Termination,
        reply: oneshot::Sender<Result<i32, MoveError>>,
    },
    Arm {
        reply: oneshot::Sender<Result<(), ArmError>>,
    },
    Stop,
    Ping,
}

/// Handle to a running Fanuc link.
///
/// One connection per client: after a disconnect the link stays latched and its reads stop; build
/// a new client to reconnect (the robot re-accepts after a disconnect).
#[derive(Debug)]
pub struct FanucClient {
    commands: mpsc::Sender<Command>,
    events: mpsc::Receiver<Event>,
    snapshot: watch::Receiver<Snapshot>,
    task: JoinHandle<()>,
}

impl std::fmt::Debug for Command {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Move { .. } => "Move",
            Self::Arm { .. } => "Arm",
            Self::Stop => "Stop",
            Self::Ping => "Ping",
        })
    }
}

impl FanucClient {
    /// Drive a link over a motion stream and an optional separate state stream (None: the state
    /// frames arrive on the motion stream, as on serial).
    pub fn spawn<M, S>(config: LinkConfig, motion: M, state: Option<S>) -> Self
    where
        M: AsyncRead + AsyncWrite + Unpin + Send + 'static,
        S: AsyncRead + AsyncWrite + Unpin + Send + 'static,
    {
        let state = state.map(|s| -> Pin<Box<dyn RobotStream>> { Box::pin(s) });
        Self::over(config, RobotIo::new(Box::pin(motion), state))
    }

    /// Drive a link over `io` (the streams [`RobotIo`] opened).
    pub fn over(config: LinkConfig, io: RobotIo) -> Self {
        let (cmd_tx, cmd_rx) = mpsc::channel(64);
        let (ev_tx, ev_rx) = mpsc::channel(EVENT_CHANNEL_DEPTH);
        let (snap_tx, snap_rx) = watch::channel(Snapshot::default());
        let driver = FanucDriver::over(io, Instant::now());
        let task = tokio::spawn(drive(config, driver, cmd_rx, ev_tx, snap_tx));
        Self {
            commands: cmd_tx,
            events: ev_rx,
            snapshot: snap_rx,
            task,
        }
    }

    /// Connect to the motion and state servers over TCP (nodelay).
    ///
    /// # Errors
    /// Connection failures.
    pub async fn connect_tcp(
        config: LinkConfig,
        motion_addr: SocketAddr,
        state_addr: SocketAddr,
    ) -> Result<Self, TransportError> {
        let io = RobotIo::connect_tcp(motion_addr, state_addr, CONNECT_TIMEOUT).await?;
        Ok(Self::over(config, io))
    }

    #[cfg(feature = "serial")]
    /// Drive a link over one serial line carrying motion and state frames.
    pub fn from_serial(config: LinkConfig, line: tokio_serial::SerialStream) -> Self {
        Self::spawn::<_, tokio_serial::SerialStream>(config, line, None)
    }

    #[cfg(feature = "serial")]
    /// Open a serial port (8N1, no flow control) and drive a link over it.
    ///
    /// # Errors
    /// The port cannot be opened.
    pub fn open_serial(
        config: LinkConfig,
        path: &str,
        baud_rate: u32,
    ) -> Result<Self, TransportError> {
        Ok(Self::over(config, RobotIo::open_serial(path, baud_rate)?))
    }

    /// Send a move (see [`Link::send_move`]); returns its seq.
    ///
    /// # Errors
    /// The link's refusal, or [`TransportError::Closed`].
    pub async fn send_move(
        &self,
        target: Pose,
        speed_mm_s: f32,
        termination: Termination,
    ) -> Result<i32, TransportError> {
        let (reply, rx) = oneshot::channel();
        self.commands
            .send(Command::Move {
                target,
                speed_mm_s,
                termination,
                reply,
            })
            .await
            .map_err(|_| TransportError::Closed)?;
        Ok(rx.await.map_err(|_| TransportError::Closed)??)
    }

    /// Start (re-)arming (see [`Link::arm`]); wait for [`Event::Armed`] or [`Event::ArmRefused`].
    ///
    /// # Errors
    /// The link's refusal, or [`TransportError::Closed`].
    pub async fn arm(&self) -> Result<(), TransportError> {
        let (reply, rx) = oneshot::channel();
        self.commands
            .send(Command::Arm { reply })
            .await
            .map_err(|_| TransportError::Closed)?;
        Ok(rx.await.map_err(|_| TransportError::Closed)??)
    }

    /// Latch a stop.
    ///
    /// # Errors
    /// [`TransportError::Closed`].
    pub async fn stop(&self) -> Result<(), TransportError> {
        self.commands
            .send(Command::Stop)
            .await
            .map_err(|_| TransportError::Closed)
    }

    /// Send a PING.
    ///
    /// # Errors
    /// [`TransportError::Closed`].
    pub async fn ping(&self) -> Result<(), TransportError> {
        self.commands
            .send(Command::Ping)
            .await
            .map_err(|_| TransportError::Closed)
    }

    /// Next event (None when the driver ended).
    pub async fn next_event(&mut self) -> Option<Event> {
        self.events.recv().await
    }

    /// Latest snapshot.
    pub fn snapshot(&self) -> Snapshot {
        self.snapshot.borrow().clone()
    }

    /// Wait until the snapshot satisfies `pred` (or the driver ends).
    ///
    /// # Errors
    /// [`TransportError::Closed`].
    pub async fn wait_for(
        &mut self,
        pred: impl Fn(&Snapshot) -> bool,
    ) -> Result<Snapshot, TransportError> {
        let snap = self
            .snapshot
            .wait_for(|s| pred(s))
            .await
            .map_err(|_| TransportError::Closed)?;
        Ok(snap.clone())
    }

    /// Stop the driver task (connections close).
    pub async fn shutdown(self) {
        self.task.abort();
        let _ = self.task.await;
    }
}

/// The client's task: one [`FanucDriver`] and its link; commands arrive as the driver's other
/// future.
async fn drive(
    config: LinkConfig,
    mut driver: FanucDriver,
    mut commands: mpsc::Receiver<Command>,
    events: mpsc::Sender<Event>,
    snapshot: watch::Sender<Snapshot>,
) {
    let mut link = Link::new(config, driver.now());
    let mut dropped = 0_u64;
    loop {
        while let Some(event) = link.poll_event() {
            if events.try_send(event).is_err() {
                dropped += 1;
            }
        }
        snapshot.send_replace(Snapshot {
            armed: link.is_armed(),
            latched: link.latched().cloned(),
            status: link.latest_status().map(|(_, s)| s),
            state: link.latest_state().map(|(_, s)| s),
            moves_in_flight: link.moves_in_flight(),
            events_dropped: dropped,
        });
        let Wake::Other(command) = driver.wait(&mut link, None, commands.recv()).await else {
            continue;
        };
        let now = driver.now();
        match command {
            None => return,
            Some(Command::Move {
                target,
                speed_mm_s,
                termination,
                reply,
            }) => {
                let _ = reply.send(link.send_move(now, target, speed_mm_s, termination));
            }
            Some(Command::Arm { reply }) => {
                let _ = reply.send(link.arm(now));
            }
            Some(Command::Stop) => link.stop(now),
            Some(Command::Ping) => link.ping(),
        }
    }
}
