//! What the box is configured with: its transducer calibrations, the options of the model, and the
//! settings it stores (rate, buffer size, filter, configuration slots, bias, monitor conditions),
//! which persist across a reboot. Plain data; [`super::model::NetFtBox`] owns and changes them.

use std::time::Duration;

use adapters::netft::wire::{self, Scaling};

use super::faults::FaultOptions;

/// A transducer calibration.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Calibration {
    /// Serial number (`calsn`).
    pub serial: String,
    /// Part number (`calpn`), e.g. `SI-12-0.12`.
    pub part: String,
    /// Sensing range per axis: Fx Fy Fz in N, Tx Ty Tz in N·m.
    pub range_si: [f64; 6],
    /// Counts per force in the calibration's native unit (N).
    pub calcpf: u32,
    /// Counts per torque in the calibration's native unit (N-mm).
    pub calcpt: u32,
    /// 16-bit scale factors for TCP READFT (counts32 per count16).
    pub scale_factors: [u16; 6],
    /// Calibration date (`caldt`).
    pub date: String,
}

/// [`Calibration::nano17_si_12_0_12`]'s sensing ranges and scale factors, for a box without
/// calibrations (which [`super::model::NetFtBox`] reads as that calibration).
pub(super) const NANO17_RANGE_SI: [f64; 6] = [12.0, 12.0, 17.0, 0.12, 0.12, 0.12];
pub(super) const NANO17_SCALE_FACTORS: [u16; 6] = [15_260, 15_260, 15_260, 92, 92, 92];

impl Calibration {
    /// Nano17 SI-12-0.12: ±12 N (Fx, Fy), ±17 N (Fz), ±120 N·mm.
    #[must_use]
    pub fn nano17_si_12_0_12() -> Self {
        Self {
            serial: "FT24093".into(),
            part: "SI-12-0.12".into(),
            range_si: NANO17_RANGE_SI,
            calcpf: 1_000_000,
            calcpt: 1_000,
            scale_factors: NANO17_SCALE_FACTORS,
            date: "2026-01-15".into(),
        }
    }

    /// Nano17 SI-25-0.25: ±25 N (Fx, Fy), ±35 N (Fz), ±250 N·mm.
    #[must_use]
    pub fn nano17_si_25_0_25() -> Self {
        Self {
            serial: "FT24094".into(),
            part: "SI-25-0.25".into(),
            range_si: [25.0, 25.0, 35.0, 0.25, 0.25, 0.25],
            calcpf: 1_000_000,
            calcpt: 1_000,
            scale_factors: [15_260, 15_260, 15_260, 92, 92, 92],
            date: "2026-01-15".into(),
        }
    }
}

/// One configuration slot (`config.cgi?cfgid=`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ConfigSlot {
    /// Name (`cfgnam`).
    pub name: String,
    /// Calibration used (`cfgcalsel`).
    pub calibration: u32,
    /// Units and counts per unit of the RDT output.
    pub scaling: Scaling,
    /// Tool transform dx dy dz rx ry rz (`cfgtfx`).
    pub transform: [f64; 6],
}

impl Default for ConfigSlot {
    fn default() -> Self {
        Self {
            name: "Nano17 N/Nm".into(),
            calibration: 0,
            scaling: Scaling::default(),
            transform: [0.0; 6],
        }
    }
}

/// Options of the box model.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NetFtOptions {
    /// Model time of power-up.
    pub power_on: Duration,
    /// Internal sample rate (7000 Hz on a real box; raise only for ingest benchmarks).
    pub internal_rate_hz: u32,
    /// Initial `comrdtrate` (rounded as the box does).
    pub rdt_rate_hz: u32,
    /// Initial `comrdtbsiz` (1..=40).
    pub rdt_buffer_size: u32,
    /// Standard deviation of the force noise (N); 1/320 N is the SI-12-0.12 resolution.
    pub noise_force_n: f64,
    /// Standard deviation of the torque noise (N·m).
    pub noise_torque_nm: f64,
    /// Seed of the noise generator (separate from the fault seed).
    pub noise_seed: u64,
    /// Calibrations (`cfgcalsel` selects one); the first is the default.
    pub calibrations: Vec<Calibration>,
    /// Faults.
    pub faults: FaultOptions,
    /// Largest number of datagrams generated but not yet released.
    pub max_in_flight: usize,
}

impl Default for NetFtOptions {
    fn default() -> Self {
        Self {
            power_on: Duration::ZERO,
            internal_rate_hz: wire::INTERNAL_RATE_HZ,
            rdt_rate_hz: wire::INTERNAL_RATE_HZ,
            rdt_buffer_size: 1,
            noise_force_n: 1.0 / 320.0,
            noise_torque_nm: 1.0 / 64_000.0,
            noise_seed: 1,
            calibrations: vec![
                Calibration::nano17_si_12_0_12(),
                Calibration::nano17_si_25_0_25(),
            ],
            faults: FaultOptions::default(),
            max_in_flight: 1 << 16,
        }
    }
}

/// A monitor condition written with WRITETHRESHOLD.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Threshold {
    /// Axis 0..=5.
    pub axis: u8,
    /// +1 greater than, −1 less than.
    pub comparison: i8,
    /// Threshold in 16-bit counts.
    pub compare_value: i16,
    /// Output code.
    pub output_code: u8,
}

/// Number of monitor conditions on a Net F/T.
pub const MONITOR_CONDITIONS: usize = 16;
/// Number of configuration slots.
pub const CONFIG_SLOTS: usize = 16;

/// Stored (persistent) settings of the box.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Settings {
    /// `comrdtrate` as stored (rounded to 7000/n).
    pub rdt_rate_hz: u32,
    /// `comrdtbsiz`.
    pub rdt_buffer_size: u32,
    /// `comrdte`.
    pub rdt_enabled: bool,
    /// `setuserfilter`.
    pub user_filter: u32,
    /// `setcfgsel` (0-based).
    pub active_config: u32,
    /// Configuration slots.
    pub configs: Vec<ConfigSlot>,
    /// `setbias0..5` in counts (the RDT bias 0x0042 writes it too).
    pub bias_counts: [i32; 6],
    /// `setmce` / READFT MCEnable: enabled monitor conditions.
    pub mc_enable: u16,
    /// Monitor conditions.
    pub thresholds: [Option<Threshold>; MONITOR_CONDITIONS],
    /// Last WRITETRANSFORM (units codes and values ×100).
    pub tcp_transform: Option<(u8, u8, [i16; 6])>,
}

/// Rounds a requested RDT rate as the box does: the output is every n-th internal sample with
/// n = internal / requested (integer division), so the rate rounds up to internal / n.
#[must_use]
pub fn rounded_rate_hz(internal_rate_hz: u32, requested_hz: u32) -> (u32, u64) {
    let internal = internal_rate_hz.max(1);
    let req = requested_hz.clamp(1, internal);
    let n = (internal / req).max(1);
    let rate = (f64::from(internal) / f64::from(n)).round() as u32;
    (rate, u64::from(n))
}
