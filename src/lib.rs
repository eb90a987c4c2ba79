//! # palpate — the PC side of a palpation cell, its emulated twin, and the tools around them
//!
//! This package joins the three crates: the pure `palpate-controller`, the `palpate-adapters`
//! (codecs, link state machines, transports) and the `palpate-mock-hw` device models, used here
//! under the names `controller`, `adapters` and `mock_hw`. Its tree shows what is pure and what does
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
//! - [`cli`] — the `palpate` command line (the default feature `cli`; without it the library
//!   builds without clap and the other command-line crates).
//!
//! Nothing outside [`host`] drives the session or the bridge, and no trial runs anywhere else: the
//! world, the runner and the replay differ only in where the host's inputs come from and where its
//! outputs go. The bench tools that look at one device (`palpate netft`, `palpate robot`) drive the
//! same device drivers as the runner, around one pure link each, with no session.
//!
//! ## Example: one trial in the virtual-time world
//!
//! The world runs the host against the emulated robot, Net F/T box and phantom in virtual time,
//! with no socket and no clock: the default static indentation on `nodule-12`, seeded.
//!
//! ```
//! use controller::{EndReason, Mode};
//! use palpate::host::trace::NullSink;
//! use palpate::sim::world::{World, WorldConfig};
//!
//! let config = WorldConfig::default();
//! let report = World::new(config, Mode::Static)?.run(&mut NullSink);
//! let trial = report.outcome.expect("the trial ends");
//! assert_eq!(trial.outcome.reason, EndReason::StaticComplete);
//! assert_eq!(trial.safety_violation, None);
//! // The static stiffness (kPa), the threshold of an autonomous trial at the same site.
//! assert!(trial.outcome.summary.threshold_kpa.is_some_and(|e_kpa| e_kpa > 0.0));
//! # Ok::<(), palpate::sim::world::WorldError>(())
//! ```

pub mod analysis;
#[cfg(feature = "cli")]
pub mod cli;
pub mod host;
pub mod rt;
pub mod sim;
