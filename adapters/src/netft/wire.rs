//! The Net F/T wire formats (pure): RDT over UDP 49152, the TCP command interface on 49151,
//! unit codes and the conversion from counts to N and N·m.
//!
//! Every multi-byte field is big-endian. Decoders take any byte slice and return a typed
//! [`WireError`] naming the bad field; they never panic.

use thiserror::Error;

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

// ---------------------------------------------------------------------------------------------
// RDT
// ---------------------------------------------------------------------------------------------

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

// ---------------------------------------------------------------------------------------------
// Status word
// ---------------------------------------------------------------------------------------------

/// The 32-bit RDT status word (Net F/T manual table 17.1, as transcribed; not the Axia layout).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
pub struct Status(pub u32);

/// Named status bits: `(bit, name)`, most significant first.
pub const STATUS_BITS: [(u8, &str); 31] = [
    (31, "error summary"),
    (30, "CPU or RAM error"),
    (29, "digital board error"),
    (28, "analog board error"),
    (27, "serial link error"),
    (26, "program memory verification error"),
    (25, "halted due to configuration errors"),
    (24, "settings validation error"),
    (23, "configuration incompatible with calibration"),
    (22, "network communication failure"),
    (21, "CAN communication error"),
    (20, "RDT communication error"),
    (19, "EtherNet/IP protocol failure"),
    (18, "DeviceNet protocol failure"),
    (17, "transducer saturation or A/D error"),
    (16, "monitor condition latched"),
    (14, "watchdog timeout"),
    (13, "stack check error"),
    (12, "serial EEPROM failure"),
    (11, "serial flash failure"),
    (10, "analog board watchdog timeout"),
    (9, "excessive strain-gage excitation current"),
    (8, "insufficient strain-gage excitation current"),
    (7, "artificial analog ground out of range"),
    (6, "analog board power supply too high"),
    (5, "analog board power supply too low"),
    (4, "serial link data unavailable"),
    (3, "reference voltage or power monitoring error"),
    (2, "internal temperature error"),
    (1, "HTTP protocol failure"),
    (15, "unlisted bit 15"),
];

impl Status {
    /// Bit 31: error summary (also set together with the latch bit 16).
    pub const ERROR_SUMMARY: u32 = 1 << 31;
    /// Bit 17: transducer saturation (or A/D error).
    pub const SATURATION: u32 = 1 << 17;
    /// Bit 16: monitor condition latched (not an error).
    pub const LATCHED: u32 = 1 << 16;
    /// The healthy value.
    pub const HEALTHY: Self = Self(0);
    /// Healthy with a latched monitor condition.
    pub const HEALTHY_LATCHED: Self = Self(Self::ERROR_SUMMARY | Self::LATCHED);

    /// True for 0x00000000 and 0x80010000.
    #[must_use]
    pub const fn is_healthy(self) -> bool {
        self.0 == 0 || self.0 == Self::HEALTHY_LATCHED.0
    }

    /// True when any bit other than the summary and the latch is set.
    #[must_use]
    pub const fn is_error(self) -> bool {
        self.0 & !(Self::ERROR_SUMMARY | Self::LATCHED) != 0
    }

    /// Bit 17.
    #[must_use]
    pub const fn is_saturated(self) -> bool {
        self.0 & Self::SATURATION != 0
    }

    /// Bit 16.
    #[must_use]
    pub const fn is_latched(self) -> bool {
        self.0 & Self::LATCHED != 0
    }

    /// True when an error other than saturation is set.
    #[must_use]
    pub const fn has_device_error(self) -> bool {
        self.0 & !(Self::ERROR_SUMMARY | Self::LATCHED | Self::SATURATION) != 0
    }

    /// Names of the set bits, most significant first.
    #[must_use]
    pub fn names(self) -> Vec<&'static str> {
        STATUS_BITS
            .iter()
            .filter(|(bit, _)| self.0 & (1u32 << bit) != 0)
            .map(|(_, n)| *n)
            .collect()
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "0x{:08x}", self.0)?;
        let names = self.names();
        if !names.is_empty() {
            write!(f, " ({})", names.join(", "))?;
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Units and scaling
// ---------------------------------------------------------------------------------------------

/// Force unit codes (TCP calinfo, `cfgfu`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum ForceUnit {
    /// 1: pound-force.
    Lbf,
    /// 2: newton.
    N,
    /// 3: kilopound-force.
    Klbf,
    /// 4: kilonewton.
    Kn,
    /// 5: kilogram-force.
    Kgf,
    /// 6: gram-force.
    Gf,
}

impl ForceUnit {
    /// Every unit.
    pub const ALL: [Self; 6] = [
        Self::Lbf,
        Self::N,
        Self::Klbf,
        Self::Kn,
        Self::Kgf,
        Self::Gf,
    ];

    /// The wire code (1-based).
    #[must_use]
    pub const fn code(self) -> u8 {
        match self {
            Self::Lbf => 1,
            Self::N => 2,
            Self::Klbf => 3,
            Self::Kn => 4,
            Self::Kgf => 5,
            Self::Gf => 6,
        }
    }

    /// Decodes a wire code.
    pub const fn from_code(code: u8) -> Result<Self, WireError> {
        Ok(match code {
            1 => Self::Lbf,
            2 => Self::N,
            3 => Self::Klbf,
            4 => Self::Kn,
            5 => Self::Kgf,
            6 => Self::Gf,
            _ => {
                return Err(WireError::Field {
                    message: "units",
                    field: "force_unit",
                    value: code as i64,
                });
            }
        })
    }

    /// One unit in newtons.
    #[must_use]
    pub const fn to_newton(self) -> f64 {
        match self {
            Self::Lbf => 4.448_221_615_260_5,
            Self::N => 1.0,
            Self::Klbf => 4_448.221_615_260_5,
            Self::Kn => 1_000.0,
            Self::Kgf => 9.806_65,
            Self::Gf => 0.009_806_65,
        }
    }

    /// The name used in `scfgfu`.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Lbf => "lbf",
            Self::N => "N",
            Self::Klbf => "klbf",
            Self::Kn => "kN",
            Self::Kgf => "kgf",
            Self::Gf => "gf",
        }
    }

    /// Parses an `scfgfu` string (case-insensitive).
    #[must_use]
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL
            .into_iter()
            .find(|u| u.name().eq_ignore_ascii_case(name.trim()))
    }
}

/// Torque unit codes (TCP calinfo, `cfgtu`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum TorqueUnit {
    /// 1: pound-force inch.
    LbfIn,
    /// 2: pound-force foot.
    LbfFt,
    /// 3: newton metre.
    Nm,
    /// 4: newton millimetre.
    Nmm,
    /// 5: kilogram-force centimetre.
    KgfCm,
    /// 6: kilonewton metre.
    KNm,
}

impl TorqueUnit {
    /// Every unit.
    pub const ALL: [Self; 6] = [
        Self::LbfIn,
        Self::LbfFt,
        Self::Nm,
        Self::Nmm,
        Self::KgfCm,
        Self::KNm,
    ];

    /// The wire code (1-based).
    #[must_use]
    pub const fn code(self) -> u8 {
        match self {
            Self::LbfIn => 1,
            Self::LbfFt => 2,
            Self::Nm => 3,
            Self::Nmm => 4,
            Self::KgfCm => 5,
            Self::KNm => 6,
        }
    }

    /// Decodes a wire code.
    pub const fn from_code(code: u8) -> Result<Self, WireError> {
        Ok(match code {
            1 => Self::LbfIn,
            2 => Self::LbfFt,
            3 => Self::Nm,
            4 => Self::Nmm,
            5 => Self::KgfCm,
            6 => Self::KNm,
            _ => {
                return Err(WireError::Field {
                    message: "units",
                    field: "torque_unit",
                    value: code as i64,
                });
            }
        })
    }

    /// One unit in newton metres.
    #[must_use]
    pub const fn to_newton_metre(self) -> f64 {
        match self {
            Self::LbfIn => 0.112_984_829_027_616_7,
            Self::LbfFt => 1.355_817_948_331_400_4,
            Self::Nm => 1.0,
            Self::Nmm => 0.001,
            Self::KgfCm => 0.098_066_5,
            Self::KNm => 1_000.0,
        }
    }

    /// The name used in `scfgtu`.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::LbfIn => "lbf-in",
            Self::LbfFt => "lbf-ft",
            Self::Nm => "Nm",
            Self::Nmm => "Nmm",
            Self::KgfCm => "kgf-cm",
            Self::KNm => "kNm",
        }
    }

    /// Parses an `scfgtu` string (case-insensitive; `N-m`, `Nm`, `N-mm`, `Nmm` all accepted).
    #[must_use]
    pub fn from_name(name: &str) -> Option<Self> {
        let squashed: String = name
            .trim()
            .chars()
            .filter(|c| *c != '-' && *c != '·' && *c != ' ')
            .collect();
        Self::ALL.into_iter().find(|u| {
            let n: String = u.name().chars().filter(|c| *c != '-').collect();
            n.eq_ignore_ascii_case(&squashed)
        })
    }
}

/// Distance unit codes (WRITETRANSFORM, `cfgtdu`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum DistanceUnit {
    /// 1
    Inch,
    /// 2
    Foot,
    /// 3
    Millimetre,
    /// 4
    Centimetre,
    /// 5
    Metre,
}

impl DistanceUnit {
    /// The wire code.
    #[must_use]
    pub const fn code(self) -> u8 {
        match self {
            Self::Inch => 1,
            Self::Foot => 2,
            Self::Millimetre => 3,
            Self::Centimetre => 4,
            Self::Metre => 5,
        }
    }

    /// Decodes a wire code.
    pub const fn from_code(code: u8) -> Result<Self, WireError> {
        Ok(match code {
            1 => Self::Inch,
            2 => Self::Foot,
            3 => Self::Millimetre,
            4 => Self::Centimetre,
            5 => Self::Metre,
            _ => {
                return Err(WireError::Field {
                    message: "WRITETRANSFORM",
                    field: "dist_units",
                    value: code as i64,
                });
            }
        })
    }

    /// The name used in `scfgtdu`.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Inch => "in",
            Self::Foot => "ft",
            Self::Millimetre => "mm",
            Self::Centimetre => "cm",
            Self::Metre => "m",
        }
    }
}

/// Angle unit codes (WRITETRANSFORM, `cfgtau`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum AngleUnit {
    /// 1
    Degrees,
    /// 2
    Radians,
}

impl AngleUnit {
    /// The wire code.
    #[must_use]
    pub const fn code(self) -> u8 {
        match self {
            Self::Degrees => 1,
            Self::Radians => 2,
        }
    }

    /// Decodes a wire code.
    pub const fn from_code(code: u8) -> Result<Self, WireError> {
        Ok(match code {
            1 => Self::Degrees,
            2 => Self::Radians,
            _ => {
                return Err(WireError::Field {
                    message: "WRITETRANSFORM",
                    field: "angle_units",
                    value: code as i64,
                });
            }
        })
    }

    /// The name used in `scfgtau`.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Degrees => "degrees",
            Self::Radians => "radians",
        }
    }
}

/// Conversion from 32-bit RDT counts to SI units, from the active configuration
/// (`cfgcpf`, `cfgcpt`, `scfgfu`, `scfgtu`; never the calibration's `calcpf`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Scaling {
    /// Counts per force unit (`cfgcpf`).
    pub counts_per_force: u32,
    /// Counts per torque unit (`cfgcpt`).
    pub counts_per_torque: u32,
    /// Force unit of the configuration.
    pub force_unit: ForceUnit,
    /// Torque unit of the configuration.
    pub torque_unit: TorqueUnit,
}

impl Default for Scaling {
    fn default() -> Self {
        Self {
            counts_per_force: 1_000_000,
            counts_per_torque: 1_000_000,
            force_unit: ForceUnit::N,
            torque_unit: TorqueUnit::Nm,
        }
    }
}

impl Scaling {
    /// Newtons per force count.
    #[must_use]
    pub fn force_n_per_count(&self) -> f64 {
        self.force_unit.to_newton() / f64::from(self.counts_per_force.max(1))
    }

    /// Newton metres per torque count.
    #[must_use]
    pub fn torque_nm_per_count(&self) -> f64 {
        self.torque_unit.to_newton_metre() / f64::from(self.counts_per_torque.max(1))
    }

    /// Counts → `[Fx Fy Fz (N), Tx Ty Tz (N·m)]`.
    #[must_use]
    pub fn to_si(&self, counts: &[i32; 6]) -> [f64; 6] {
        let f = self.force_n_per_count();
        let t = self.torque_nm_per_count();
        let mut out = [0.0; 6];
        for (i, (o, c)) in out.iter_mut().zip(counts).enumerate() {
            *o = f64::from(*c) * if i < 3 { f } else { t };
        }
        out
    }

    /// `[N, N·m]` → counts, rounded (half away from zero) and saturated to i32.
    #[must_use]
    pub fn to_counts(&self, wrench_si: &[f64; 6]) -> [i32; 6] {
        counts_from_si(
            wrench_si,
            self.force_n_per_count(),
            self.torque_nm_per_count(),
        )
    }
}

/// [`Scaling::to_counts`] with its two factors given ([`Scaling::force_n_per_count`],
/// [`Scaling::torque_nm_per_count`]): an encoder that converts every sample computes them once.
/// The result is exactly `to_counts`'s.
#[must_use]
#[inline]
pub fn counts_from_si(
    wrench_si: &[f64; 6],
    force_n_per_count: f64,
    torque_nm_per_count: f64,
) -> [i32; 6] {
    let mut out = [0i32; 6];
    for (i, (o, w)) in out.iter_mut().zip(wrench_si).enumerate() {
        *o = round_to_i32(
            w / if i < 3 {
                force_n_per_count
            } else {
                torque_nm_per_count
            },
        );
    }
    out
}

/// `v.round() as i32` (half away from zero, saturating, NaN → 0), without the call to `round`
/// that the baseline x86-64 target makes for it (it has no rounding instruction).
///
/// Adding the largest double below ½ with `v`'s sign and truncating rounds half away from zero for
/// every double: below ½ in magnitude the sum stays below 1; at a tie it rounds up to the next
/// integer; from 2^52 on, where every double is an integer, the addend is less than half an ulp
/// and the sum rounds back to `v`. `as` then truncates, saturates and maps NaN to 0.
#[inline]
fn round_to_i32(v: f64) -> i32 {
    /// ½ − 2^−54, the largest double below ½.
    const JUST_BELOW_HALF: f64 = 0.499_999_999_999_999_94;
    (v + JUST_BELOW_HALF.copysign(v)) as i32
}

// ---------------------------------------------------------------------------------------------
// TCP 49151
// ---------------------------------------------------------------------------------------------

/// A 20-byte TCP command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum TcpCommand {
    /// 0: read one 16-bit sample.
    ReadFt {
        /// Bit i enables monitor condition i.
        mc_enable: u16,
        /// Bit 0 bias, bit 1 clear the monitor latch.
        sys_commands: u16,
    },
    /// 1: read calibration information.
    ReadCalInfo,
    /// 2: write the tool transform (displacements and rotations ×100).
    WriteTransform {
        /// Distance unit code.
        dist_units: DistanceUnit,
        /// Angle unit code.
        angle_units: AngleUnit,
        /// dx dy dz rx ry rz, each ×100.
        transform_x100: [i16; 6],
    },
    /// 3: write a monitor-condition threshold.
    WriteThreshold {
        /// Threshold index (0..=31 in the protocol; 16 conditions on the Net F/T).
        index: u8,
        /// Axis 0 Fx … 5 Tz.
        axis: u8,
        /// Output code.
        output_code: u8,
        /// +1 greater than, −1 less than.
        comparison: i8,
        /// Threshold in 16-bit counts (× scale factor / counts per unit = value).
        compare_value: i16,
    },
}

/// `sys_commands` bit 0 of READFT: bias.
pub const SYS_BIAS: u16 = 1 << 0;
/// `sys_commands` bit 1 of READFT: clear the monitor-condition latch.
pub const SYS_CLEAR_LATCH: u16 = 1 << 1;

impl TcpCommand {
    /// The command byte.
    #[must_use]
    pub const fn code(&self) -> u8 {
        match self {
            Self::ReadFt { .. } => 0,
            Self::ReadCalInfo => 1,
            Self::WriteTransform { .. } => 2,
            Self::WriteThreshold { .. } => 3,
        }
    }

    /// Encodes the 20 command bytes.
    #[must_use]
    pub fn encode(&self) -> [u8; TCP_COMMAND_LEN] {
        let mut out = [0u8; TCP_COMMAND_LEN];
        out[0] = self.code();
        match *self {
            Self::ReadFt {
                mc_enable,
                sys_commands,
            } => {
                out[16..18].copy_from_slice(&mc_enable.to_be_bytes());
                out[18..20].copy_from_slice(&sys_commands.to_be_bytes());
            }
            Self::ReadCalInfo => {}
            Self::WriteTransform {
                dist_units,
                angle_units,
                transform_x100,
            } => {
                out[1] = dist_units.code();
                out[2] = angle_units.code();
                for (chunk, v) in out[3..15].chunks_exact_mut(2).zip(transform_x100) {
                    chunk.copy_from_slice(&v.to_be_bytes());
                }
            }
            Self::WriteThreshold {
                index,
                axis,
                output_code,
                comparison,
                compare_value,
            } => {
                out[1] = index;
                out[2] = axis;
                out[3] = output_code;
                out[4] = comparison.to_be_bytes()[0];
                out[5..7].copy_from_slice(&compare_value.to_be_bytes());
            }
        }
        out
    }

    /// Decodes 20 command bytes (reserved bytes are ignored).
    pub fn decode(bytes: &[u8]) -> Result<Self, WireError> {
        check_len("TCP command", bytes, TCP_COMMAND_LEN, "20")?;
        let code = bytes.first().copied().unwrap_or(0xff);
        let byte = |i: usize| bytes.get(i).copied().unwrap_or(0);
        Ok(match code {
            0 => Self::ReadFt {
                mc_enable: be_u16(bytes, 16),
                sys_commands: be_u16(bytes, 18),
            },
            1 => Self::ReadCalInfo,
            2 => {
                let mut transform_x100 = [0i16; 6];
                for (i, v) in transform_x100.iter_mut().enumerate() {
                    *v = be_u16(bytes, 3 + 2 * i) as i16;
                }
                Self::WriteTransform {
                    dist_units: DistanceUnit::from_code(byte(1))?,
                    angle_units: AngleUnit::from_code(byte(2))?,
                    transform_x100,
                }
            }
            3 => {
                let axis = byte(2);
                if axis > 5 {
                    return Err(WireError::Field {
                        message: "WRITETHRESHOLD",
                        field: "axis",
                        value: i64::from(axis),
                    });
                }
                let comparison = byte(4) as i8;
                if comparison != 1 && comparison != -1 {
                    return Err(WireError::Field {
                        message: "WRITETHRESHOLD",
                        field: "comparison",
                        value: i64::from(comparison),
                    });
                }
                Self::WriteThreshold {
                    index: byte(1),
                    axis,
                    output_code: byte(3),
                    comparison,
                    compare_value: be_u16(bytes, 5) as i16,
                }
            }
            _ => return Err(WireError::TcpCommand { code }),
        })
    }
}

/// Reply to READFT (16 bytes): upper 16 status bits and six 16-bit values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct ReadFtReply {
    /// The upper 16 bits of the status word.
    pub status_hi: u16,
    /// Fx Fy Fz Tx Ty Tz; value = count × scale factor / counts per unit.
    pub counts16: [i16; 6],
}

impl ReadFtReply {
    /// Encodes the 16 reply bytes.
    #[must_use]
    pub fn encode(&self) -> [u8; READFT_REPLY_LEN] {
        let mut out = [0u8; READFT_REPLY_LEN];
        out[0..2].copy_from_slice(&HEADER.to_be_bytes());
        out[2..4].copy_from_slice(&self.status_hi.to_be_bytes());
        for (chunk, v) in out[4..16].chunks_exact_mut(2).zip(self.counts16) {
            chunk.copy_from_slice(&v.to_be_bytes());
        }
        out
    }

    /// Decodes 16 reply bytes.
    pub fn decode(bytes: &[u8]) -> Result<Self, WireError> {
        check_len("READFT reply", bytes, READFT_REPLY_LEN, "16")?;
        let header = be_u16(bytes, 0);
        if header != HEADER {
            return Err(WireError::Header {
                message: "READFT reply",
                found: header,
            });
        }
        let mut counts16 = [0i16; 6];
        for (i, v) in counts16.iter_mut().enumerate() {
            *v = be_u16(bytes, 4 + 2 * i) as i16;
        }
        Ok(Self {
            status_hi: be_u16(bytes, 2),
            counts16,
        })
    }

    /// The status as a 32-bit word (lower half zero).
    #[must_use]
    pub const fn status(&self) -> Status {
        Status((self.status_hi as u32) << 16)
    }
}

/// Reply to READCALINFO (24 bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct CalInfo {
    /// Force unit.
    pub force_unit: ForceUnit,
    /// Torque unit.
    pub torque_unit: TorqueUnit,
    /// Counts per force unit (32-bit RDT counts).
    pub counts_per_force: u32,
    /// Counts per torque unit.
    pub counts_per_torque: u32,
    /// 16-bit scale factors for the TCP READFT values.
    pub scale_factors: [u16; 6],
}

impl CalInfo {
    /// Encodes the 24 reply bytes.
    #[must_use]
    pub fn encode(&self) -> [u8; CALINFO_REPLY_LEN] {
        let mut out = [0u8; CALINFO_REPLY_LEN];
        out[0..2].copy_from_slice(&HEADER.to_be_bytes());
        out[2] = self.force_unit.code();
        out[3] = self.torque_unit.code();
        out[4..8].copy_from_slice(&self.counts_per_force.to_be_bytes());
        out[8..12].copy_from_slice(&self.counts_per_torque.to_be_bytes());
        for (chunk, v) in out[12..24].chunks_exact_mut(2).zip(self.scale_factors) {
            chunk.copy_from_slice(&v.to_be_bytes());
        }
        out
    }

    /// Decodes 24 reply bytes.
    pub fn decode(bytes: &[u8]) -> Result<Self, WireError> {
        check_len("READCALINFO reply", bytes, CALINFO_REPLY_LEN, "24")?;
        let header = be_u16(bytes, 0);
        if header != HEADER {
            return Err(WireError::Header {
                message: "READCALINFO reply",
                found: header,
            });
        }
        let mut scale_factors = [0u16; 6];
        for (i, v) in scale_factors.iter_mut().enumerate() {
            *v = be_u16(bytes, 12 + 2 * i);
        }
        Ok(Self {
            force_unit: ForceUnit::from_code(bytes.get(2).copied().unwrap_or(0))?,
            torque_unit: TorqueUnit::from_code(bytes.get(3).copied().unwrap_or(0))?,
            counts_per_force: be_u32(bytes, 4),
            counts_per_torque: be_u32(bytes, 8),
            scale_factors,
        })
    }

    /// The RDT scaling implied by this calibration information.
    #[must_use]
    pub const fn scaling(&self) -> Scaling {
        Scaling {
            counts_per_force: self.counts_per_force,
            counts_per_torque: self.counts_per_torque,
            force_unit: self.force_unit,
            torque_unit: self.torque_unit,
        }
    }

    /// READFT 16-bit values → SI (`actual = v × scale / counts_per_unit`).
    #[must_use]
    pub fn readft_to_si(&self, counts16: &[i16; 6]) -> [f64; 6] {
        let s = self.scaling();
        let mut out = [0.0; 6];
        for (i, ((o, v), sf)) in out
            .iter_mut()
            .zip(counts16)
            .zip(self.scale_factors)
            .enumerate()
        {
            let per = if i < 3 {
                s.force_n_per_count()
            } else {
                s.torque_nm_per_count()
            };
            *o = f64::from(*v) * f64::from(sf) * per;
        }
        out
    }
}

/// Reply to WRITETRANSFORM / WRITETHRESHOLD (4 bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct WriteReply {
    /// The command byte echoed.
    pub command: u8,
    /// 0 = success.
    pub status: u8,
}

impl WriteReply {
    /// Encodes the 4 reply bytes.
    #[must_use]
    pub fn encode(&self) -> [u8; WRITE_REPLY_LEN] {
        let h = HEADER.to_be_bytes();
        [h[0], h[1], self.command, self.status]
    }

    /// Decodes 4 reply bytes.
    pub fn decode(bytes: &[u8]) -> Result<Self, WireError> {
        check_len("write reply", bytes, WRITE_REPLY_LEN, "4")?;
        let header = be_u16(bytes, 0);
        if header != HEADER {
            return Err(WireError::Header {
                message: "write reply",
                found: header,
            });
        }
        Ok(Self {
            command: bytes.get(2).copied().unwrap_or(0),
            status: bytes.get(3).copied().unwrap_or(0),
        })
    }
}

/// Wrapping signed distance from `from` to `to` on a 32-bit sequence circle.
#[must_use]
pub const fn seq_delta(from: u32, to: u32) -> i32 {
    to.wrapping_sub(from) as i32
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The reference: what `to_counts` computed before it had its own rounding.
    fn reference(v: f64) -> i32 {
        v.round() as i32
    }

    #[test]
    fn rounding_matches_f64_round_at_the_edges() {
        let edges = [
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.5,
            -1.5,
            2.5,
            -2.5,
            0.499_999_999_999_999_94,
            -0.499_999_999_999_999_94,
            0.500_000_000_000_000_1,
            4_503_599_627_370_495.5,
            -4_503_599_627_370_495.5,
            4_503_599_627_370_496.0,
            2_251_799_813_685_247.5,
            -2_251_799_813_685_247.5,
            2_251_799_813_685_248.5,
            9_007_199_254_740_993.0,
            2_147_483_646.5,
            2_147_483_647.49,
            2_147_483_647.5,
            -2_147_483_648.5,
            -2_147_483_648.49,
            1e300,
            -1e300,
            f64::MIN_POSITIVE,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        for v in edges {
            assert_eq!(round_to_i32(v), reference(v), "{v:e}");
        }
    }

    fn cases() -> ProptestConfig {
        let env = std::env::var("PROPTEST_CASES")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(0);
        ProptestConfig::with_cases(env.max(10_000))
    }

    proptest! {
        #![proptest_config(cases())]

        #[test]
        fn rounding_matches_f64_round_everywhere(bits in any::<u64>()) {
            let v = f64::from_bits(bits);
            prop_assert_eq!(round_to_i32(v), reference(v));
        }

        #[test]
        fn rounding_matches_f64_round_near_halves(k in -3_000_000_000_i64..3_000_000_000, ulps in -2_i64..=2) {
            let half = k as f64 + 0.5;
            let v = f64::from_bits((half.to_bits() as i64 + ulps) as u64);
            prop_assert_eq!(round_to_i32(v), reference(v));
        }

        #[test]
        fn counts_from_si_is_to_counts(w in proptest::array::uniform6(-40.0_f64..40.0), cpf in 1_u32..10_000_000, cpt in 1_u32..10_000_000) {
            let s = Scaling { counts_per_force: cpf, counts_per_torque: cpt, ..Scaling::default() };
            let expected: Vec<i32> = w
                .iter()
                .enumerate()
                .map(|(i, x)| {
                    let per = if i < 3 { s.force_n_per_count() } else { s.torque_nm_per_count() };
                    reference(x / per)
                })
                .collect();
            prop_assert_eq!(s.to_counts(&w).to_vec(), expected);
        }
    }
}
