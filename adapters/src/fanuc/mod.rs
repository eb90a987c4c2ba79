//! Fanuc R-J3iB: simple_message over TCP and RS-232.
//!
//! - [`wire`]: the codec (pure), the one definition of every frame;
//! - [`layout`]: the layout table of every frame (the codec's accepted lengths, the docs' tables);
//! - [`names`]: serde for the static field names inside errors (so a link checkpoint round-trips);
//! - [`envelope`]: the Cartesian safety envelope (pure), shared with the robot emulator;
//! - [`link`]: the PC-side connection state machine (pure, `Duration` time input);
//! - [`transport`]: the robot's byte streams, generic over `AsyncRead + AsyncWrite` (TCP, serial);
//! - [`client`]: [`FanucClient`], a task over the driver, with channels;
//! - [`driver`]: the one driver of a robot — open (TCP or serial) and the wait → feed → flush loop
//!   around the link or anything that holds it.
//!
//! Byte tables: `docs/protocol-fanuc.md`. Robot side: `adapters/karel/`, `docs/real-cell.md`.

#[cfg(feature = "tokio")]
pub mod client;
#[cfg(feature = "tokio")]
pub mod driver;
pub mod envelope;
pub mod layout;
pub mod link;
pub mod names;
#[cfg(feature = "tokio")]
pub mod transport;
pub mod wire;

#[cfg(feature = "tokio")]
pub use client::{FanucClient, Snapshot};
pub use envelope::{Envelope, EnvelopeError};
pub use link::{ArmError, Event, Fault, Link, LinkConfig, MoveError, Port};
#[cfg(feature = "tokio")]
pub use transport::TransportError;
pub use wire::{Body, CommType, Decoder, Frame, Pose, ReplyCode, Termination, WireError};
