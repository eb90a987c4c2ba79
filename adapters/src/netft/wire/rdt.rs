//! RDT over UDP 49152: the 8-byte request, the 36-byte record, datagrams of one or more records,
//! and the wrap-aware distance between two sequence numbers.

use super::status::Status;
use super::{HEADER, RDT_RECORD_LEN, RDT_REQUEST_LEN, WireError, be_u16, be_u32, check_len};

/// An RDT command (bytes 2–3 of the request).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum RdtCommand {
    /// 0x0000: stop streaming.
    Stop,
    /// 0x0001: single block (one record per datagram regardless of the buffer size).
    SingleBlock,
    /// 0x0002: high-speed real-time streaming.
    RealTime,
    /// 0x0003: high-speed buffered streaming (`comrdtbsiz` records per datagram).
    Buffered,
    /// 0x0004: multi-unit (synchronised) streaming.
    MultiUnit,
    /// 0x0041: reset the threshold (monitor condition) latch.
    ResetLatch,
    /// 0x0042: set the software bias to the current reading.
    SetBias,
}

impl RdtCommand {
    /// Every command, in code order.
    pub const ALL: [Self; 7] = [
        Self::Stop,
        Self::SingleBlock,
        Self::RealTime,
        Self::Buffered,
        Self::MultiUnit,
        Self::ResetLatch,
        Self::SetBias,
    ];

    /// The wire code.
    #[must_use]
    pub const fn code(self) -> u16 {
        match self {
            Self::Stop => 0x0000,
            Self::SingleBlock => 0x0001,
            Self::RealTime => 0x0002,
            Self::Buffered => 0x0003,
            Self::MultiUnit => 0x0004,
            Self::ResetLatch => 0x0041,
            Self::SetBias => 0x0042,
        }
    }

    /// Decodes a wire code.
    pub const fn from_code(code: u16) -> Result<Self, WireError> {
        Ok(match code {
            0x0000 => Self::Stop,
            0x0001 => Self::SingleBlock,
            0x0002 => Self::RealTime,
            0x0003 => Self::Buffered,
            0x0004 => Self::MultiUnit,
            0x0041 => Self::ResetLatch,
            0x0042 => Self::SetBias,
            _ => return Err(WireError::RdtCommand { code }),
        })
    }

    /// True for the commands that start a stream.
    #[must_use]
    pub const fn starts_stream(self) -> bool {
        matches!(
            self,
            Self::SingleBlock | Self::RealTime | Self::Buffered | Self::MultiUnit
        )
    }
}

/// An RDT request: `12 34 | command u16 | sample_count u32` (0 = infinite).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct RdtRequest {
    /// The command.
    pub command: RdtCommand,
    /// Number of samples (records, or datagrams in buffered mode); 0 = until stopped.
    pub sample_count: u32,
}

impl RdtRequest {
    /// A request with sample count 0.
    #[must_use]
    pub const fn new(command: RdtCommand) -> Self {
        Self {
            command,
            sample_count: 0,
        }
    }

    /// Encodes the 8 request bytes.
    #[must_use]
    pub fn encode(&self) -> [u8; RDT_REQUEST_LEN] {
        let mut out = [0u8; RDT_REQUEST_LEN];
        out[0..2].copy_from_slice(&HEADER.to_be_bytes());
        out[2..4].copy_from_slice(&self.command.code().to_be_bytes());
        out[4..8].copy_from_slice(&self.sample_count.to_be_bytes());
        out
    }

    /// Decodes an 8-byte request.
    pub fn decode(bytes: &[u8]) -> Result<Self, WireError> {
        check_len("RDT request", bytes, RDT_REQUEST_LEN, "8")?;
        let header = be_u16(bytes, 0);
        if header != HEADER {
            return Err(WireError::Header {
                message: "RDT request",
                found: header,
            });
        }
        let command = RdtCommand::from_code(be_u16(bytes, 2))?;
        Ok(Self {
            command,
            sample_count: be_u32(bytes, 4),
        })
    }
}

/// One 36-byte RDT record, counts kept raw.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
pub struct RdtRecord {
    /// Position in the current output stream (1 for the first record after a start).
    pub rdt_sequence: u32,
    /// Internal sample number: 7000/s from power-up, not reset by a request.
    pub ft_sequence: u32,
    /// The status word.
    pub status: Status,
    /// Fx Fy Fz Tx Ty Tz in counts (divide by counts-per-force / counts-per-torque).
    pub counts: [i32; 6],
}

impl RdtRecord {
    /// Encodes the record into 36 bytes.
    #[must_use]
    #[inline]
    pub fn encode(&self) -> [u8; RDT_RECORD_LEN] {
        let mut out = [0u8; RDT_RECORD_LEN];
        self.encode_into(&mut out);
        out
    }

    /// Encodes the record into a 36-byte array.
    #[inline]
    pub fn encode_into(&self, out: &mut [u8; RDT_RECORD_LEN]) {
        out[0..4].copy_from_slice(&self.rdt_sequence.to_be_bytes());
        out[4..8].copy_from_slice(&self.ft_sequence.to_be_bytes());
        out[8..12].copy_from_slice(&self.status.0.to_be_bytes());
        for (chunk, c) in out[12..36].chunks_exact_mut(4).zip(self.counts) {
            chunk.copy_from_slice(&c.to_be_bytes());
        }
    }

    /// Appends the 36 record bytes to a buffer.
    #[inline]
    pub fn append_to(&self, buf: &mut Vec<u8>) {
        buf.extend_from_slice(&self.encode());
    }

    /// Decodes exactly 36 bytes.
    pub fn decode(bytes: &[u8]) -> Result<Self, WireError> {
        check_len("RDT record", bytes, RDT_RECORD_LEN, "36")?;
        let mut counts = [0i32; 6];
        for (i, c) in counts.iter_mut().enumerate() {
            *c = be_u32(bytes, 12 + 4 * i) as i32;
        }
        Ok(Self {
            rdt_sequence: be_u32(bytes, 0),
            ft_sequence: be_u32(bytes, 4),
            status: Status(be_u32(bytes, 8)),
            counts,
        })
    }
}

/// Checks a datagram of N back-to-back records and returns an iterator over them.
///
/// A length of 0 or one that is not a multiple of 36 is an error (no partial salvage).
pub fn decode_datagram(
    bytes: &[u8],
) -> Result<impl ExactSizeIterator<Item = RdtRecord> + '_, WireError> {
    if bytes.is_empty() || !bytes.len().is_multiple_of(RDT_RECORD_LEN) {
        return Err(WireError::Length {
            message: "RDT datagram",
            len_bytes: bytes.len(),
            expected: "a non-zero multiple of 36",
        });
    }
    Ok(bytes
        .chunks_exact(RDT_RECORD_LEN)
        .map(|c| RdtRecord::decode(c).unwrap_or_default()))
}

/// Decodes a datagram into a vector of records.
pub fn decode_datagram_vec(bytes: &[u8]) -> Result<Vec<RdtRecord>, WireError> {
    Ok(decode_datagram(bytes)?.collect())
}

/// Encodes records back to back into one datagram.
#[must_use]
pub fn encode_datagram(records: &[RdtRecord]) -> Vec<u8> {
    let mut out = Vec::with_capacity(records.len() * RDT_RECORD_LEN);
    for r in records {
        r.append_to(&mut out);
    }
    out
}

/// Wrapping signed distance from `from` to `to` on a 32-bit sequence circle.
#[must_use]
pub const fn seq_delta(from: u32, to: u32) -> i32 {
    to.wrapping_sub(from) as i32
}
