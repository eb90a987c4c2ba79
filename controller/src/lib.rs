//! # palpate-controller — the palpation controller, pure and sans-IO
//!
//! This crate is the decision-making core of palpate: surface contact, static indentation and the autonomous
//! AR-modulated palpation loop of Konstantinova et al. (paper Fig. 5), with every safety ending the paper leaves
//! implicit. It is a deterministic state machine: inputs in, outputs out.
//!
//! **What it never does:** no IO, no sockets, no files, no tokio or any async runtime, no clock reads, no sleeps,
//! no threads, no locks, no unseeded randomness (the AR noise comes from a ChaCha8 generator seeded by the config).
//! Time is only ever an input ([`Timestamp`], nanoseconds on the caller's monotonic clock). Given the same config,
//! mode and input sequence it produces the same outputs, bit for bit.
//!
//! ## Run-loop contract (str0m / quinn-proto style)
//!
//! 1. `let mut c = Controller::new(config, mode, now)?;` — this already queues the first command.
//! 2. **Drain:** call [`Controller::poll`] until it returns `None`, acting on every output: send each
//!    [`Command`] to the robot (in order), log each [`Event`], stop on [`Output::Finished`].
//! 3. **Wait** until the next input arrives or until [`Controller::poll_timeout`], whichever is first.
//!    `None` means there is no deadline (only after `Finished`).
//! 4. **Mutate:** pass what happened to [`Controller::handle`] with the current `now` — a force sample (stamped
//!    with its measurement time), robot feedback or acknowledgement, a fault — or call
//!    [`Controller::handle_timeout`] when the deadline passed. Go to 2.
//!
//! Every `handle` call must be followed by draining `poll()` until `None`. Calling `handle_timeout` early (or twice)
//! is a no-op; `handle` processes expired deadlines before the input, so a late call is safe too. `now` never goes
//! backwards (an earlier `now` is treated as the previous one).
//!
//! Commands are issued one at a time: the next `MoveTo` follows only the `MoveDone` of the previous one. The single
//! exception is an ending: a [`Command::Stop`] is emitted for the move in flight and the retract `MoveTo` supersedes
//! it. Every ending emits a retract before [`Output::Finished`]; after `Finished` nothing moves and `handle` ignores
//! all input. The output queue is bounded ([`MAX_QUEUED_OUTPUTS`]): undrained events beyond it are dropped and
//! counted, commands never.
//!
//! Frame: robot user frame, mm, z up; the probe descends in −z and `depth_mm = contact_z_mm − z_mm`. No commanded
//! position is ever deeper than `limits.depth_limit_mm` (≤ 6 mm) below the higher of the detected contact and the
//! surface estimate ([`surface`]), or below `geometry.z_floor_mm`: a step that would be is refused, never clamped
//! to a different size.
//!
//! ## Example: a static trial against a toy cell
//!
//! The loop below is the whole contract: a robot that finishes each move 10 ms after it was sent
//! and a sensor that samples a tissue (F = 0.1 N·mm^-1.5 · d^1.5, surface 10 mm below the start) once a
//! millisecond. The controller finds the contact, indents, measures and retracts.
//!
//! ```
//! use std::time::Duration;
//! use palpate_controller::{Command, Config, Controller, EndReason, Input, Mode, Output, Timestamp};
//!
//! let config = Config::default();
//! let surface_z_mm = config.geometry.start_mm[2] - 10.0;
//! let mut z_mm = config.geometry.start_mm[2];
//! let mut c = Controller::new(config, Mode::Static, Timestamp::ZERO)?;
//! let mut in_flight: Option<(u32, f64, Timestamp)> = None; // seq, target z, done at
//! let mut outcome = None;
//! let mut t_ms = 0;
//! while outcome.is_none() {
//!     let now = Timestamp::from_ms(t_ms);
//!     // Mutate: what happened since the last turn, with the current time.
//!     if let Some((seq, target_z_mm, done_at)) = in_flight
//!         && now >= done_at
//!     {
//!         z_mm = target_z_mm;
//!         in_flight = None;
//!         c.handle(now, Input::MoveDone { seq });
//!     }
//!     let depth_mm = (surface_z_mm - z_mm).max(0.0);
//!     c.handle(now, Input::Force { sample_time: now, fz_n: 0.1 * depth_mm.powf(1.5) });
//!     // Drain: send every command, stop on Finished.
//!     while let Some(out) = c.poll() {
//!         match out {
//!             Output::Command(Command::MoveTo { seq, target_mm, .. }) => {
//!                 in_flight = Some((seq, target_mm[2], now.saturating_add(Duration::from_millis(10))));
//!             }
//!             Output::Command(Command::Stop) => in_flight = None,
//!             Output::Finished(o) => outcome = Some(o),
//!             _ => {} // events: log them
//!         }
//!     }
//!     t_ms += 1; // wait: the next sample is the next input (poll_timeout is never later here)
//! }
//! let outcome = outcome.unwrap();
//! assert_eq!(outcome.reason, EndReason::StaticComplete);
//! let contact_z_mm = outcome.summary.contact_z_mm.unwrap();
//! assert!((contact_z_mm - surface_z_mm).abs() < 1.0);
//! // A static trial's stiffness (kPa) is the threshold of the autonomous trial at the same site.
//! let stiffness_kpa = outcome.summary.threshold_kpa.unwrap();
//! assert!(stiffness_kpa > 0.0);
//! assert!(matches!(Mode::after_static(&outcome.summary), Some(Mode::Autonomous { .. })));
//! # Ok::<(), palpate_controller::ConfigError>(())
//! ```

pub mod ar;
pub mod config;
mod controller;
mod io;
pub mod stiffness;
pub mod surface;
mod time;
mod timer;

pub use crate::ar::{
    ArError, ArFit, ArModel, ArSign, FitError, Root, Roots, fit_least_squares, fit_yule_walker,
};
pub use crate::config::{
    Ar, ArFeedback, Autonomous, Config, ConfigError, Contact, DEPTH_LIMIT_MAX_MM, DepthReference,
    Geometry, LateralAxis, LateralRange, Limits, Speeds, StaticIndentation, Stiffness, SurfaceFit,
};
pub use crate::controller::{Controller, MAX_QUEUED_OUTPUTS};
pub use crate::io::{
    Command, EndReason, Event, Input, IterationRecord, Mode, MoveKind, Outcome, Output, Phase,
    StepStats, Summary, Warning,
};
pub use crate::stiffness::{StiffnessFormula, hertz_force_n, hertz_modulus_kpa, paper_eq2_kpa};
pub use crate::surface::{
    RestPoint, SurfaceEstimate, SurfaceFitFailure, SurfaceSource, fit_surface,
};
pub use crate::time::Timestamp;
