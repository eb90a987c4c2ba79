//! The robot's byte streams ([`RobotIo`]: one implementation generic over `AsyncRead + AsyncWrite`,
//! used for TCP (two connections: motion and state) and RS-232 (one line carrying the same
//! frames)), which the [`super::driver::FanucDriver`] owns.

use std::io;
use std::net::SocketAddr;
use std::pin::Pin;
use std::time::Duration;

use thiserror::Error;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};

use crate::fanuc::link::{ArmError, MoveError, Port};

/// A transport or client failure.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum TransportError {
    /// Socket or serial I/O.
    #[error("i/o: {0}")]
    Io(#[from] io::Error),
    #[cfg(feature = "serial")]
    /// Opening the serial port.
    #[error("serial: {0}")]
    Serial(#[from] tokio_serial::Error),
    /// The driver task ended.
    #[error("driver task ended")]
    Closed,
    /// The link refused the move.
    #[error(transparent)]
    Move(#[from] MoveError),
    /// The link refused to start arming.
    #[error(transparent)]
    Arm(#[from] ArmError),
    /// A robot endpoint could not be reached.
    #[error("{endpoint} {addr}: {source}")]
    Connect {
        /// Which endpoint (`fanuc-motion`, `fanuc-state`, `fanuc-serial`).
        endpoint: &'static str,
        /// The address or device path.
        addr: String,
        /// The cause.
        #[source]
        source: io::Error,
    },
}

/// A byte stream to the robot (TCP or serial).
pub trait RobotStream: AsyncRead + AsyncWrite + Unpin + Send {}
impl<T: AsyncRead + AsyncWrite + Unpin + Send> RobotStream for T {}

/// What [`RobotIo::read`] got.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobotRead {
    /// `len` bytes arrived on `port`: [`RobotIo::bytes`] holds them until the next read.
    Bytes {
        /// Which port.
        port: Port,
        /// How many.
        len: usize,
    },
    /// The stream on `port` ended or failed; it is dropped.
    Closed {
        /// Which port.
        port: Port,
    },
}

/// The robot's byte streams as palpate drives them, the one connect, read and write path of the
/// runner and of [`FanucClient`](super::client::FanucClient): TCP with `TCP_NODELAY` to the motion and state servers, or one
/// serial line carrying both.
pub struct RobotIo {
    motion: Option<Pin<Box<dyn RobotStream>>>,
    state: Option<Pin<Box<dyn RobotStream>>>,
    motion_buf: Vec<u8>,
    state_buf: Vec<u8>,
}

impl std::fmt::Debug for RobotIo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RobotIo")
            .field("motion", &self.motion.is_some())
            .field("state", &self.state.is_some())
            .finish()
    }
}

/// Bytes read from one port at a time (a simple_message frame is at most 68 bytes).
const READ_BUF_BYTES: usize = 4096;

impl RobotIo {
    /// Streams already open: `state` is `None` when the state frames share the motion stream (a
    /// serial line).
    pub fn new(
        motion: Pin<Box<dyn RobotStream>>,
        state: Option<Pin<Box<dyn RobotStream>>>,
    ) -> Self {
        Self {
            motion: Some(motion),
            state,
            motion_buf: vec![0; READ_BUF_BYTES],
            state_buf: vec![0; READ_BUF_BYTES],
        }
    }

    /// Connects to the motion and state servers over TCP (`TCP_NODELAY`), each within `timeout`.
    ///
    /// # Errors
    /// [`TransportError::Connect`] naming the endpoint that failed.
    pub async fn connect_tcp(
        motion_addr: SocketAddr,
        state_addr: SocketAddr,
        timeout: Duration,
    ) -> Result<Self, TransportError> {
        let motion = connect_one("fanuc-motion", motion_addr, timeout).await?;
        let state = connect_one("fanuc-state", state_addr, timeout).await?;
        Ok(Self::new(Box::pin(motion), Some(Box::pin(state))))
    }

    #[cfg(feature = "serial")]
    /// Opens a serial line (8N1, no flow control) carrying motion and state frames.
    ///
    /// # Errors
    /// [`TransportError::Connect`] naming the device.
    pub fn open_serial(path: &str, baud_rate: u32) -> Result<Self, TransportError> {
        use tokio_serial::SerialPortBuilderExt;
        let line = tokio_serial::new(path, baud_rate)
            .open_native_async()
            .map_err(|e| TransportError::Connect {
                endpoint: "fanuc-serial",
                addr: path.to_owned(),
                source: io::Error::other(e.to_string()),
            })?;
        Ok(Self::new(Box::pin(line), None))
    }

    /// Whether the motion stream (the serial line) is still open.
    #[must_use]
    pub fn motion_open(&self) -> bool {
        self.motion.is_some()
    }

    /// Waits for bytes on either port. Cancel-safe (for `select!`); pending forever when both
    /// streams are gone.
    pub async fn read(&mut self) -> RobotRead {
        let result = tokio::select! {
            r = read_some(&mut self.motion, &mut self.motion_buf) => (Port::Motion, r),
            r = read_some(&mut self.state, &mut self.state_buf) => (Port::State, r),
        };
        match result {
            (port, Ok(len)) if len > 0 => RobotRead::Bytes { port, len },
            (port, _) => {
                match port {
                    Port::Motion => self.motion = None,
                    Port::State => self.state = None,
                }
                RobotRead::Closed { port }
            }
        }
    }

    /// The bytes of the last [`RobotRead::Bytes`] on `port`.
    #[must_use]
    pub fn bytes(&self, port: Port, len: usize) -> &[u8] {
        let buf = match port {
            Port::Motion => &self.motion_buf,
            Port::State => &self.state_buf,
        };
        buf.get(..len).unwrap_or_default()
    }

    /// Writes one message to the motion port (the serial line) and flushes it. `Ok(false)`: there
    /// is no motion stream any more (the message is dropped).
    ///
    /// # Errors
    /// The write failed: the stream is dropped now, and the caller tells the link the port closed.
    pub async fn write(&mut self, bytes: &[u8]) -> io::Result<bool> {
        let Some(m) = self.motion.as_mut() else {
            return Ok(false);
        };
        let result = match m.write_all(bytes).await {
            Ok(()) => m.flush().await,
            Err(e) => Err(e),
        };
        match result {
            Ok(()) => Ok(true),
            Err(e) => {
                self.motion = None;
                Err(e)
            }
        }
    }

    /// Shuts the motion stream down (TCP FIN) and drops both streams.
    pub async fn shutdown(&mut self) {
        if let Some(mut m) = self.motion.take() {
            let _ = m.shutdown().await;
        }
        self.state = None;
    }
}

async fn connect_one(
    endpoint: &'static str,
    addr: SocketAddr,
    timeout: Duration,
) -> Result<tokio::net::TcpStream, TransportError> {
    let err = |source| TransportError::Connect {
        endpoint,
        addr: addr.to_string(),
        source,
    };
    let stream = tokio::time::timeout(timeout, tokio::net::TcpStream::connect(addr))
        .await
        .map_err(|_| err(io::Error::new(io::ErrorKind::TimedOut, "connect timed out")))?
        .map_err(err)?;
    stream.set_nodelay(true).map_err(err)?;
    Ok(stream)
}

async fn read_some<S: AsyncRead + Unpin>(
    stream: &mut Option<S>,
    buf: &mut [u8],
) -> io::Result<usize> {
    match stream.as_mut() {
        Some(s) => s.read(buf).await,
        None => std::future::pending().await,
    }
}
