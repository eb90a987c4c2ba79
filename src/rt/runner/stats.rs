//! Loop statistics: sensor-sample arrival → robot command latency, and iteration-period jitter.

use std::time::Duration;

use serde::Serialize;
use tokio::time::Instant;

/// Most latency samples kept (a 75 s trial at one command per 120 ms needs well under 10 000).
const LATENCY_SAMPLES_MAX: usize = 1 << 20;

/// What the runner measured in one trial.
#[derive(Debug, Clone, Default, Serialize)]
pub struct LoopStats {
    /// Datagram arrival → the move it caused written to the robot socket, microseconds.
    pub command_latency_us: Vec<f64>,
    /// Real time between consecutive iteration records, milliseconds.
    pub iteration_period_ms: Vec<f64>,
    /// Datagrams read.
    pub datagrams: u64,
    /// Samples seen while no trial ran (probe).
    pub idle_samples: u64,
    /// Largest batch of datagrams drained at once.
    pub max_drain_batch: usize,
    /// Socket errors on the RDT socket.
    pub socket_errors: u64,
    /// Longest gap between two datagram arrivals, milliseconds (the box sends one per millisecond:
    /// a long gap is the host not scheduling the sender or the runner).
    pub max_datagram_gap_ms: f64,
    /// Datagram gaps longer than 10 ms.
    pub datagram_gaps_over_10ms: u64,
}

pub use crate::analysis::stats::percentile;

impl LoopStats {
    pub(crate) fn push_latency(&mut self, d: Duration) {
        if self.command_latency_us.len() < LATENCY_SAMPLES_MAX {
            self.command_latency_us.push(d.as_secs_f64() * 1e6);
        }
    }

    pub(crate) fn datagram_gap(&mut self, gap: Duration) {
        let ms = gap.as_secs_f64() * 1000.0;
        self.max_datagram_gap_ms = self.max_datagram_gap_ms.max(ms);
        if ms > 10.0 {
            self.datagram_gaps_over_10ms += 1;
        }
    }

    pub(crate) fn set_iterations(&mut self, at: &[Instant]) {
        self.iteration_period_ms = at
            .windows(2)
            .filter_map(|w| match w {
                [a, b] => Some(b.saturating_duration_since(*a).as_secs_f64() * 1000.0),
                _ => None,
            })
            .collect();
    }

    /// Latency percentile, microseconds.
    pub fn latency_us(&self, p: f64) -> Option<f64> {
        percentile(&self.command_latency_us, p)
    }

    /// Jitter percentile: |period − nominal|, milliseconds.
    pub fn jitter_ms(&self, p: f64, nominal_ms: f64) -> Option<f64> {
        let jitter: Vec<f64> = self
            .iteration_period_ms
            .iter()
            .map(|t| (t - nominal_ms).abs())
            .collect();
        percentile(&jitter, p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_percentiles() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(percentile(&v, 50.0), Some(50.0));
        assert_eq!(percentile(&v, 99.0), Some(99.0));
        assert_eq!(percentile(&v, 100.0), Some(100.0));
        assert_eq!(percentile(&[], 50.0), None);
        assert_eq!(percentile(&[3.0, f64::NAN, 1.0], 0.0), Some(1.0));
    }

    #[test]
    fn jitter_is_the_deviation_from_the_nominal_period() {
        let stats = LoopStats {
            iteration_period_ms: vec![120.0, 121.5, 119.0, 120.2],
            ..LoopStats::default()
        };
        assert_eq!(stats.jitter_ms(100.0, 120.0), Some(1.5));
    }
}
