//! The Net F/T wire formats (pure): RDT over UDP 49152, the TCP command interface on 49151,
//! unit codes and the conversion from counts to N and N·m.
//!
//! Every multi-byte field is big-endian. Decoders take any byte slice and return a typed
//! [`WireError`] naming the bad field; they never panic.
//!
//! One file per concern, every item re-exported here: `rdt` (requests, records, datagrams and
//! sequence arithmetic), `status` (the status word), `units` (unit codes and the counts scaling),
//! `tcp` (the commands and replies of port 49151).

use thiserror::Error;

mod rdt;
mod status;
mod tcp;
mod units;

pub use rdt::*;
pub use status::*;
pub use tcp::*;
pub use units::*;

/// UDP port of the RDT interface.
pub const RDT_PORT: u16 = 49152;
/// TCP port of the command interface.
pub const TCP_PORT: u16 = 49151;
/// Header of every RDT request and of every TCP reply.
pub const HEADER: u16 = 0x1234;
/// Length of an RDT request.
pub const RDT_REQUEST_LEN: usize = 8;
/// Length of one RDT record.
pub const RDT_RECORD_LEN: usize = 36;
/// Largest number of records a box packs into one buffered datagram (`comrdtbsiz` 1..=40).
pub const RDT_BUFFER_MAX: usize = 40;
/// Length of every TCP command.
pub const TCP_COMMAND_LEN: usize = 20;
/// Length of the READFT reply.
pub const READFT_REPLY_LEN: usize = 16;
/// Length of the READCALINFO reply.
pub const CALINFO_REPLY_LEN: usize = 24;
/// Length of the reply to WRITETRANSFORM and WRITETHRESHOLD.
pub const WRITE_REPLY_LEN: usize = 4;
/// The internal sample rate of the box (ft_sequence counts at this rate).
pub const INTERNAL_RATE_HZ: u32 = 7000;

/// A decoding error. Each variant names the offending field.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[non_exhaustive]
pub enum WireError {
    /// The message has the wrong length.
    #[error("{message}: length {len_bytes} bytes, expected {expected}")]
    Length {
        /// Which message was being decoded.
        message: &'static str,
        /// Length received.
        len_bytes: usize,
        /// What was expected, in words.
        expected: &'static str,
    },
    /// The 0x1234 header is wrong.
    #[error("{message}: header 0x{found:04x}, expected 0x1234")]
    Header {
        /// Which message was being decoded.
        message: &'static str,
        /// Header found.
        found: u16,
    },
    /// An unknown RDT command code.
    #[error("RDT request: unknown command 0x{code:04x}")]
    RdtCommand {
        /// The command code found at bytes 2–3.
        code: u16,
    },
    /// An unknown TCP command code.
    #[error("TCP command: unknown command code {code} at byte 0")]
    TcpCommand {
        /// The command byte.
        code: u8,
    },
    /// A field holds a value outside its domain.
    #[error("{message}: field `{field}` has invalid value {value}")]
    Field {
        /// Which message was being decoded.
        message: &'static str,
        /// The field name.
        field: &'static str,
        /// The raw value.
        value: i64,
    },
}

fn be_u16(b: &[u8], at: usize) -> u16 {
    match b.get(at..at + 2) {
        Some(&[x, y]) => u16::from_be_bytes([x, y]),
        _ => 0,
    }
}

fn be_u32(b: &[u8], at: usize) -> u32 {
    match b.get(at..at + 4) {
        Some(&[a, c, d, e]) => u32::from_be_bytes([a, c, d, e]),
        _ => 0,
    }
}

fn check_len(
    message: &'static str,
    b: &[u8],
    len: usize,
    expected: &'static str,
) -> Result<(), WireError> {
    if b.len() == len {
        Ok(())
    } else {
        Err(WireError::Length {
            message,
            len_bytes: b.len(),
            expected,
        })
    }
}
