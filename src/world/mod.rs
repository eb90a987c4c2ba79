//! The seeded virtual-time world: controller, codecs, link state machines and device models in one
//! thread, with a network emulator on every link.

pub mod netem;
