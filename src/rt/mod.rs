//! The real-time side, which does IO: the tokio [`runner`] (the [`crate::host::Host`] plus sockets,
//! a serial line and the clock), MCAP [`recording`] and reading ([`mcapread`], [`pb`]), [`replay`] (the host
//! plus a recording's inputs), the in-process emulators of `palpate demo` ([`embedded`]), opt-in
//! real-time scheduling ([`realtime`]), the TOML cell configuration ([`cellconfig`]) and the
//! one-device drivers of the bench tools ([`bench`]). Device states in words are the host's
//! ([`crate::host::words`]).

pub mod bench;
pub mod cellconfig;
pub mod embedded;
pub(crate) mod mcapread;
pub(crate) mod pb;
pub mod realtime;
pub mod recording;
pub mod replay;
pub mod runner;
