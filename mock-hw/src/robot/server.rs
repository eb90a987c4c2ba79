//! Loopback servers (tokio) around [`RobotModel`]: motion and state over TCP, or both over one serial
//! line (a pseudo-terminal in tests). Time is `Instant::elapsed` since the server started.

use std::io;
use std::net::SocketAddr;

use adapters::fanuc::link::Port;
use adapters::fanuc::wire::{Pose, RobotStatus};
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{mpsc, watch};
use tokio::task::JoinHandle;
use tokio::time::Instant;

use crate::robot::faults::FaultKnobs;
use crate::robot::model::{Output, RobotConfig, RobotModel};

/// What the robot looks like now (published after every loop iteration).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotSnapshot {
    /// True tool pose.
    pub pose: Pose,
    /// STATUS as it would be published.
    pub status: RobotStatus,
    /// Last completed move seq (−1 none).
    pub done_seq: i32,
    /// Moves accepted.
    pub moves_accepted: u64,
    /// Moves completed.
    pub moves_completed: u64,
    /// KAREL server latched.
    pub latched: bool,
    /// A motion client is connected.
    pub motion_connected: bool,
    /// Connections accepted so far on the motion port.
    pub motion_accepts: u64,
}

#[derive(Debug, Clone, Copy)]
enum Control {
    EStop,
    ReleaseEStop,
    Alarm(i32),
    Knobs(FaultKnobs),
}

/// Bound TCP addresses of a loopback robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RobotAddrs {
    /// Motion server.
    pub motion: SocketAddr,
    /// State server.
    pub state: SocketAddr,
}

/// Handle to a running loopback robot; dropping it leaves the task running until [`RobotServer::shutdown`].
#[derive(Debug)]
pub struct RobotServer {
    control: mpsc::Sender<Control>,
    snapshot: watch::Receiver<RobotSnapshot>,
    task: JoinHandle<()>,
}

impl RobotServer {
    /// Latest snapshot.
    pub fn snapshot(&self) -> RobotSnapshot {
        *self.snapshot.borrow()
    }

    /// A receiver of the snapshots, to wait on them without borrowing the server mutably.
    pub fn watch(&self) -> watch::Receiver<RobotSnapshot> {
        self.snapshot.clone()
    }

    /// Wait until the snapshot satisfies `pred`; `None` if the server ended.
    pub async fn wait_for(
        &mut self,
        pred: impl Fn(&RobotSnapshot) -> bool,
    ) -> Option<RobotSnapshot> {
        self.snapshot.wait_for(|s| pred(s)).await.ok().map(|s| *s)
    }

    /// Press the E-stop.
    pub async fn estop(&self) {
        let _ = self.control.send(Control::EStop).await;
    }

    /// Release the E-stop (RESET still needed).
    pub async fn release_estop(&self) {
        let _ = self.control.send(Control::ReleaseEStop).await;
    }

    /// Raise an alarm.
    pub async fn alarm(&self, alarm_code: i32) {
        let _ = self.control.send(Control::Alarm(alarm_code)).await;
    }

    /// Replace the fault knobs.
    pub async fn set_knobs(&self, knobs: FaultKnobs) {
        let _ = self.control.send(Control::Knobs(knobs)).await;
    }

    /// Stop the server (connections close).
    pub async fn shutdown(self) {
        self.task.abort();
        let _ = self.task.await;
    }
}

/// Bind motion and state listeners (port 0 picks free ports) and serve one robot model.
///
/// # Errors
/// Bind failures.
pub async fn spawn_tcp(
    config: RobotConfig,
    knobs: FaultKnobs,
    motion_addr: SocketAddr,
    state_addr: SocketAddr,
) -> io::Result<(RobotServer, RobotAddrs)> {
    let motion = TcpListener::bind(motion_addr).await?;
    let state = TcpListener::bind(state_addr).await?;
    let addrs = RobotAddrs {
        motion: motion.local_addr()?,
        state: state.local_addr()?,
    };
    let (control_tx, control_rx) = mpsc::channel(16);
    let epoch = Instant::now();
    let model = RobotModel::new(config, knobs, epoch.elapsed());
    let (snap_tx, snap_rx) = watch::channel(snapshot_of(&model, false, 0));
    let task = tokio::spawn(serve_tcp(model, epoch, motion, state, control_rx, snap_tx));
    Ok((
        RobotServer {
            control: control_tx,
            snapshot: snap_rx,
            task,
        },
        addrs,
    ))
}

/// Serve one robot model over one line carrying motion and state frames (serial, pty, duplex).
/// The line counts as connected from the start; a close request from the model only stops output.
pub fn spawn_line<L>(config: RobotConfig, knobs: FaultKnobs, line: L) -> RobotServer
where
    L: AsyncRead + AsyncWrite + Unpin + Send + 'static,
{
    let (control_tx, control_rx) = mpsc::channel(16);
    let epoch = Instant::now();
    let model = RobotModel::new(config, knobs, epoch.elapsed());
    let (snap_tx, snap_rx) = watch::channel(snapshot_of(&model, false, 0));
    let task = tokio::spawn(serve_line(model, epoch, line, control_rx, snap_tx));
    RobotServer {
        control: control_tx,
        snapshot: snap_rx,
        task,
    }
}

/// Create a pseudo-terminal pair, serve a robot on one end and return the other end for the adapter.
///
/// # Errors
/// The pty cannot be created.
pub fn spawn_pty(
    config: RobotConfig,
    knobs: FaultKnobs,
) -> Result<(RobotServer, tokio_serial::SerialStream), tokio_serial::Error> {
    let (robot_end, client_end) = tokio_serial::SerialStream::pair()?;
    Ok((spawn_line(config, knobs, robot_end), client_end))
}

fn snapshot_of(model: &RobotModel, motion_connected: bool, motion_accepts: u64) -> RobotSnapshot {
    RobotSnapshot {
        pose: model.tool_position(),
        status: model.status(),
        done_seq: model.done_seq(),
        moves_accepted: model.moves_accepted(),
        moves_completed: model.moves_completed(),
        latched: model.is_latched(),
        motion_connected,
        motion_accepts,
    }
}

fn apply_control(model: &mut RobotModel, now: std::time::Duration, control: Control) {
    match control {
        Control::EStop => model.inject_estop(now),
        Control::ReleaseEStop => model.release_estop(now),
        Control::Alarm(code) => model.inject_alarm(now, code),
        Control::Knobs(knobs) => model.set_knobs(knobs),
    }
}

async fn read_opt(stream: &mut Option<TcpStream>, buf: &mut [u8]) -> io::Result<usize> {
    match stream.as_mut() {
        Some(s) => s.read(buf).await,
        None => std::future::pending().await,
    }
}

async fn accept_if(listener: &TcpListener, wanted: bool) -> io::Result<TcpStream> {
    if !wanted {
        return std::future::pending().await;
    }
    let (stream, _) = listener.accept().await?;
    stream.set_nodelay(true)?;
    Ok(stream)
}

async fn serve_tcp(
    mut model: RobotModel,
    epoch: Instant,
    motion_listener: TcpListener,
    state_listener: TcpListener,
    mut control: mpsc::Receiver<Control>,
    snapshot: watch::Sender<RobotSnapshot>,
) {
    let now = || epoch.elapsed();
    let mut streams: [Option<TcpStream>; 2] = [None, None];
    let mut motion_buf = vec![0_u8; 4096];
    let mut state_buf = vec![0_u8; 4096];
    let mut accepts = 0_u64;
    loop {
        model.advance(now());
        while let Some(output) = model.poll_transmit() {
            match output {
                Output::Send { port, bytes } => {
                    let index = usize::from(port == Port::State);
                    let Some(slot) = streams.get_mut(index) else {
                        continue;
                    };
                    let Some(stream) = slot.as_mut() else {
                        continue;
                    };
                    if stream.write_all(&bytes).await.is_err() || stream.flush().await.is_err() {
                        *slot = None;
                        model.disconnect(now(), port);
                    }
                }
                Output::Close { port } => {
                    let index = usize::from(port == Port::State);
                    if let Some(slot) = streams.get_mut(index) {
                        *slot = None;
                    }
                }
            }
        }
        let motion_connected = streams.first().is_some_and(Option::is_some);
        snapshot.send_replace(snapshot_of(&model, motion_connected, accepts));
        let deadline = epoch + model.next_deadline();
        let [motion, state] = &mut streams;
        let want_motion = motion.is_none();
        let want_state = state.is_none();
        tokio::select! {
            accepted = accept_if(&motion_listener, want_motion) => if let Ok(stream) = accepted {
                *motion = Some(stream);
                accepts += 1;
                model.connect(now(), Port::Motion);
            },
            accepted = accept_if(&state_listener, want_state) => if let Ok(stream) = accepted {
                *state = Some(stream);
                model.connect(now(), Port::State);
            },
            read = read_opt(motion, &mut motion_buf) => match read {
                Ok(n) if n > 0 => model.handle_bytes(now(), Port::Motion, motion_buf.get(..n).unwrap_or_default()),
                _ => {
                    *motion = None;
                    model.disconnect(now(), Port::Motion);
                }
            },
            read = read_opt(state, &mut state_buf) => match read {
                Ok(n) if n > 0 => model.handle_bytes(now(), Port::State, state_buf.get(..n).unwrap_or_default()),
                _ => {
                    *state = None;
                    model.disconnect(now(), Port::State);
                }
            },
            () = tokio::time::sleep_until(deadline) => {}
            command = control.recv() => match command {
                Some(c) => apply_control(&mut model, now(), c),
                None => return,
            },
        }
    }
}

async fn serve_line<L>(
    mut model: RobotModel,
    epoch: Instant,
    mut line: L,
    mut control: mpsc::Receiver<Control>,
    snapshot: watch::Sender<RobotSnapshot>,
) where
    L: AsyncRead + AsyncWrite + Unpin + Send + 'static,
{
    let now = || epoch.elapsed();
    model.connect(now(), Port::Motion);
    model.connect(now(), Port::State);
    let mut buf = vec![0_u8; 4096];
    let mut open = true;
    loop {
        model.advance(now());
        while let Some(output) = model.poll_transmit() {
            match output {
                Output::Send { bytes, .. } if open => {
                    if line.write_all(&bytes).await.is_err() || line.flush().await.is_err() {
                        open = false;
                    }
                }
                Output::Send { .. } => {}
                Output::Close { .. } => {}
            }
        }
        snapshot.send_replace(snapshot_of(&model, open, 1));
        let deadline = epoch + model.next_deadline();
        tokio::select! {
            read = line.read(&mut buf), if open => match read {
                Ok(n) if n > 0 => model.handle_bytes(now(), Port::Motion, buf.get(..n).unwrap_or_default()),
                _ => {
                    open = false;
                    model.disconnect(now(), Port::Motion);
                    model.disconnect(now(), Port::State);
                }
            },
            () = tokio::time::sleep_until(deadline) => {}
            command = control.recv() => match command {
                Some(c) => apply_control(&mut model, now(), c),
                None => return,
            },
        }
    }
}
