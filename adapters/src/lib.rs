//! # adapters — device adapters for palpate
//!
//! Contract: for each device a **pure wire codec**, a **pure connection
//! state machine** that takes time as an input, and a **thin tokio transport**. The codecs are the one
//! definition of each wire format; `mock-hw` speaks through them too.
//!
//! This crate never knows about the palpation controller, never reads the clock inside a codec or a
//! state machine, and never panics on bytes from the wire.

pub mod fanuc;
pub mod netft;
#[cfg(feature = "tokio")]
pub mod runtime;
