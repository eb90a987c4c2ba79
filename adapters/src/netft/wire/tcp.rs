//! The TCP command interface on port 49151: the 20-byte commands and their replies.

use super::status::Status;
use super::units::{AngleUnit, DistanceUnit, ForceUnit, Scaling, TorqueUnit};
use super::{
    CALINFO_REPLY_LEN, HEADER, READFT_REPLY_LEN, TCP_COMMAND_LEN, WRITE_REPLY_LEN, WireError,
    be_u16, be_u32, check_len,
};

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
