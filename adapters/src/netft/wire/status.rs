//! The 32-bit RDT status word and its bits.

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
