//! # palpate — the PC side of a palpation cell, its emulated twin, and the tools around them
//!
//! This package joins the three crates: the pure `controller`, the `adapters` (codecs, link state
//! machines, transports) and the `mock-hw` device models. Its tree shows what is pure and what does
//! IO:
//!
//! - [`host`] — **pure**: the one PC-side core ([`host::Host`]: both link state machines, the
//!   session with the controller and the safety monitor, the Fanuc bridge), the trace vocabulary,
//!   frames and the cell geometry. It never reads a clock, never blocks, never opens a socket.
//! - [`sim`] — **pure**: the seeded virtual-time world (the host plus the device models and a
//!   network emulator), the fault campaign. Every random choice comes from one printed seed.
//! - [`rt`] — **IO**: the real-time tokio runner (the host plus both device drivers of `adapters`
//!   and the clock), what the bench tools read beyond the drivers, MCAP recording, replay (the host
//!   plus recorded inputs), the in-process emulators and the cell configuration.
//! - [`analysis`] — the paper's experiment protocol and its sweep over a grid of settings,
//!   statistics, figures and AR fitting.
//! - [`cli`] — the `palpate` command line.
//!
//! Nothing outside [`host`] drives the session or the bridge, and no trial runs anywhere else: the
//! world, the runner and the replay differ only in where the host's inputs come from and where its
//! outputs go. The bench tools that look at one device (`palpate netft`, `palpate robot`) drive the
//! same device drivers as the runner, around one pure link each, with no session.

pub mod analysis;
#[cfg(feature = "cli")]
pub mod cli;
pub mod host;
pub mod rt;
pub mod sim;
