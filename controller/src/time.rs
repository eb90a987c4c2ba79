//! Time as a value: [`Timestamp`] is nanoseconds on the caller's monotonic clock.
//!
//! The controller never reads a clock. The caller passes `now` into every entry point and stamps force samples with
//! the time they were taken; the epoch is whatever the caller chooses (simulation start, process start, ...).

use core::time::Duration;

use serde::{Deserialize, Serialize};

/// A point in time: nanoseconds since the caller's epoch (monotonic, never wall-clock).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize,
)]
#[serde(transparent)]
pub struct Timestamp(pub u64);

impl Timestamp {
    /// The epoch.
    pub const ZERO: Self = Self(0);

    /// Nanoseconds since the epoch.
    pub const fn from_nanos(ns: u64) -> Self {
        Self(ns)
    }

    /// Milliseconds since the epoch.
    pub const fn from_ms(ms: u64) -> Self {
        Self(ms.saturating_mul(1_000_000))
    }

    /// Seconds since the epoch; negative or NaN give the epoch, huge values saturate.
    pub fn from_secs_f64(secs: f64) -> Self {
        Self(secs_to_nanos(secs))
    }

    /// Nanoseconds since the epoch.
    pub const fn as_nanos(self) -> u64 {
        self.0
    }

    /// Seconds since the epoch.
    #[allow(
        clippy::cast_precision_loss,
        reason = "u64 ns to f64 s is exact below 2^53 ns (104 days)"
    )]
    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 * 1e-9
    }

    /// Milliseconds since the epoch (fractional).
    #[allow(
        clippy::cast_precision_loss,
        reason = "u64 ns to f64 ms is exact below 2^53 ns (104 days)"
    )]
    pub fn as_ms_f64(self) -> f64 {
        self.0 as f64 * 1e-6
    }

    /// `self + d`, saturating at the end of time.
    pub fn saturating_add(self, d: Duration) -> Self {
        let ns = u64::try_from(d.as_nanos()).unwrap_or(u64::MAX);
        Self(self.0.saturating_add(ns))
    }

    /// `self - earlier`, zero if `earlier` is later.
    pub const fn saturating_duration_since(self, earlier: Self) -> Duration {
        Duration::from_nanos(self.0.saturating_sub(earlier.0))
    }
}

/// Seconds (f64) to nanoseconds, saturating; NaN and negative give 0.
#[allow(
    clippy::cast_possible_truncation,
    clippy::cast_sign_loss,
    reason = "clamped to [0, u64::MAX] before the cast; `as` saturates anyway"
)]
pub(crate) fn secs_to_nanos(secs: f64) -> u64 {
    if secs.is_nan() || secs <= 0.0 {
        return 0;
    }
    let ns = (secs * 1e9).round();
    if ns >= 1.8e19 { u64::MAX } else { ns as u64 }
}

/// Milliseconds (f64) to a [`Duration`], saturating; NaN and negative give zero.
pub(crate) fn ms_to_duration(ms: f64) -> Duration {
    Duration::from_nanos(secs_to_nanos(ms * 1e-3))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversions_round_trip() {
        assert_eq!(Timestamp::from_ms(120).as_nanos(), 120_000_000);
        assert_eq!(Timestamp::from_secs_f64(1.5), Timestamp::from_ms(1500));
        assert_eq!(Timestamp::from_secs_f64(-3.0), Timestamp::ZERO);
        assert_eq!(Timestamp::from_secs_f64(f64::NAN), Timestamp::ZERO);
        assert_eq!(Timestamp::from_secs_f64(1e300), Timestamp(u64::MAX));
        assert!((Timestamp::from_ms(2500).as_secs_f64() - 2.5).abs() < 1e-12);
        assert_eq!(
            Timestamp(u64::MAX - 1).saturating_add(Duration::from_secs(1)),
            Timestamp(u64::MAX)
        );
        assert_eq!(
            Timestamp::from_ms(1).saturating_duration_since(Timestamp::from_ms(2)),
            Duration::ZERO
        );
        assert_eq!(ms_to_duration(0.25), Duration::from_micros(250));
    }
}
