//! ATI Net F/T: RDT over UDP, TCP 49151 and HTTP configuration.
//!
//! Layers, each usable on its own:
//! - [`wire`] (pure): every byte layout — RDT requests and records, the status word, the TCP 49151
//!   commands and replies, unit codes, counts → N and N·m. `mock-hw` speaks through it too.
//! - [`link`] (pure, time as input): the RDT connection state machine — wrap-aware sequence classes,
//!   ft_sequence stall/reboot checks, staleness watchdog, start retries, host tare, typed faults.
//! - [`config`] (pure): the box's XML pages both ways — parsing `netftapi2.xml` into the active
//!   [`config::DeviceConfig`], writing `netftapi2.xml` and `netftcalapi.xml` as the box serves them.
//! - [`http`] (pure): the box's HTTP request targets both ways — the XML pages' `?index=` and the
//!   settings CGI pages (`comm.cgi`, `setting.cgi`, `config.cgi`, `moncon.cgi`) as typed parameters.
//! - [`nano17`] (pure): the Nano17's published resolution per calibration.
//! - [`transport`] (tokio): configuration discovery (override, HTTP, TCP READCALINFO), the UDP
//!   socket with a large receive buffer.
//! - [`stream`] (tokio): [`NetFtStream`], a task over the driver, with channels.
//! - [`driver`] (tokio): the one driver of a box — open (discovery, socket) and the wait → feed →
//!   flush loop around the link or anything that holds it.

pub mod config;
#[cfg(feature = "tokio")]
pub mod driver;
pub mod http;
pub mod link;
pub mod nano17;
#[cfg(feature = "tokio")]
pub mod stream;
#[cfg(feature = "tokio")]
pub mod transport;
pub mod wire;

pub use config::{ConfigSource, DeviceConfig};
pub use link::{Event, Fault, FaultKind, Link, LinkConfig, LinkCounters, LinkState, Order, Sample};
#[cfg(feature = "tokio")]
pub use stream::{Diagnostics, NetFtStream};
#[cfg(feature = "tokio")]
pub use transport::{TransportConfig, TransportError};
pub use wire::{RdtCommand, RdtRecord, RdtRequest, Scaling, Status, WireError};
