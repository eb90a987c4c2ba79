//! Loop statistics, raw: sensor-sample arrival → robot command latency and the iteration periods
//! as measured; their readers take the percentiles.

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
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_figures_are_kept_raw() {
        let mut stats = LoopStats::default();
        let t0 = Instant::now();
        let at = [0, 120, 242, 361].map(|ms| t0 + Duration::from_millis(ms));
        stats.set_iterations(&at);
        assert_eq!(stats.iteration_period_ms, vec![120.0, 122.0, 119.0]);
        stats.datagram_gap(Duration::from_millis(12));
        stats.datagram_gap(Duration::from_millis(3));
        assert_eq!(stats.max_datagram_gap_ms, 12.0);
        assert_eq!(stats.datagram_gaps_over_10ms, 1);
        stats.push_latency(Duration::from_micros(250));
        assert_eq!(stats.command_latency_us, vec![250.0]);
    }
}
