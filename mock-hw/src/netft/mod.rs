//! The ATI Net F/T box emulator.
//!
//! - [`model`] (pure): the box — ft_sequence at 7000 Hz from power-up, rdt_sequence from 1 per
//!   start, sample counts, rate rounding, buffered mode, last requester wins, bias, threshold latch,
//!   Nano17 SI-12-0.12 saturation, TCP 49151 replies, the web pages and CGI settings. Bytes and
//!   `now` in; datagrams, replies and [`model::NetFtBox::next_deadline`] out. Every byte goes through
//!   `adapters::netft` (`wire` for RDT and TCP 49151, `http` and `config` for the web server).
//! - [`settings`]: what the box is configured with — calibrations, [`settings::NetFtOptions`], the
//!   stored [`settings::Settings`].
//! - [`source`]: the [`source::ForceSource`] trait (scripted profiles, constant wrenches,
//!   closures; the tissue phantom through `palpate`'s world and embedded emulators).
//! - `noise` (private): the seeded ziggurat normal generator behind the sensor noise.
//! - [`faults`]: one seeded [`faults::FaultOptions`] struct and the [`faults::Injected`] tally.
//! - [`server`] (tokio): UDP RDT, TCP 49151 and HTTP loopback servers on 127.0.0.1.

pub mod faults;
pub mod model;
mod noise;
pub mod server;
pub mod settings;
pub mod source;

pub use faults::{FaultOptions, Injected, Window};
pub use model::{HttpReply, NetFtBox};
pub use server::{MockNetFt, MockPorts, SharedModel, spawn_http, spawn_tcp, spawn_udp};
pub use settings::{
    CONFIG_SLOTS, Calibration, ConfigSlot, MONITOR_CONDITIONS, NetFtOptions, Settings, Threshold,
    rounded_rate_hz,
};
pub use source::{ConstantWrench, ForceSource, ScriptedProfile};
