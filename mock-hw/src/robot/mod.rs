//! The Fanuc R-J3iB robot emulator.
//!
//! - [`model`]: the pure robot + KAREL-server model (time as input, seeded), speaking through
//!   `adapters::fanuc::wire`;
//! - [`faults`]: the one seeded fault-knob struct;
//! - [`pair`]: the pure link + robot pair in virtual time (deterministic tests, virtual-time worlds);
//! - [`server`]: tokio loopback servers (TCP motion/state on 127.0.0.1, or one serial line / pty).
//!
//! What is emulated and how to switch each fault on: `docs/protocol-fanuc.md`.

pub mod faults;
pub mod model;
pub mod pair;
pub mod server;

pub(crate) use faults::probability;
pub use faults::{AlarmMidMove, FaultKnobs, KnobError};
pub use model::{Output, RobotConfig, RobotModel, Trapezoid, Workspace};
pub use pair::Pair;
pub use server::{RobotAddrs, RobotServer, RobotSnapshot, spawn_line, spawn_pty, spawn_tcp};
