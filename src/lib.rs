//! # palpate — the glue between the controller and the adapters
//!
//! This package joins the three crates: the pure `controller`, the `adapters` (codecs, link state
//! machines, transports) and the `mock-hw` device models. It holds the glue that turns controller
//! outputs into adapter requests and adapter events into controller inputs (written once), the seeded
//! virtual-time **world** that runs all of them in one thread, the real-time tokio **runner**, and the
//! CLI.
//!
//! The world never opens a socket, never reads the clock and draws every random choice from one
//! printed seed; the runner differs from it only in IO and clock.

pub mod campaign;
pub mod cellconfig;
pub mod cli;
pub mod embedded;
pub mod experiment;
pub mod figures;
pub mod fitar;
pub mod frames;
pub mod geometry;
pub mod glue;
mod mcapread;
pub mod realtime;
pub mod recording;
pub mod replay;
pub mod runner;
pub mod safety;
pub mod session;
pub mod stats;
pub mod trace;
pub mod world;
