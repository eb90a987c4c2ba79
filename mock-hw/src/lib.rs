//! # mock-hw — emulated devices for palpate
//!
//! Contract: **pure device models** (the Fanuc R-J3iB robot, the
//! ATI Net F/T box, the tissue phantom) that take time as an input and speak only through the
//! `adapters` codecs, so each wire format is defined once; plus thin **loopback servers** (tokio) that
//! wrap the models for real-socket tests.
//!
//! This crate knows nothing of the palpation controller. Device models never read the clock and draw
//! every random number from a seeded generator.

pub mod netft;
pub mod phantom;
pub mod robot;
pub mod seed;
