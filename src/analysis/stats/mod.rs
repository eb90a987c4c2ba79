//! Statistics for the palpation experiment: the exact rank-sum test, the order statistics the
//! reports and the bench tools share, and the percentiles of the real-time runner's raw loop
//! figures ([`LoopStats`]).

pub mod ranksum;

use crate::rt::runner::LoopStats;

/// The finite values, sorted.
fn sorted_finite(values: &[f64]) -> Vec<f64> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    v
}

/// The `p`-th percentile (0..=100, nearest rank) of the finite `values`; `None` when there are none.
pub fn percentile(values: &[f64], p: f64) -> Option<f64> {
    let v = sorted_finite(values);
    if v.is_empty() {
        return None;
    }
    let rank = ((p / 100.0) * v.len() as f64).ceil() as usize;
    v.get(rank.clamp(1, v.len()) - 1).copied()
}

/// The median of the finite `values` (the mean of the middle two for an even count); `None` when
/// there are none.
pub fn median(values: &[f64]) -> Option<f64> {
    let v = sorted_finite(values);
    if v.is_empty() {
        return None;
    }
    let mid = v.len() / 2;
    Some(if v.len().is_multiple_of(2) {
        f64::midpoint(v[mid - 1], v[mid])
    } else {
        v[mid]
    })
}

/// The `p`-th percentile of the runner's datagram-arrival → command latency in `stats`,
/// microseconds.
pub fn latency_us(stats: &LoopStats, p: f64) -> Option<f64> {
    percentile(&stats.command_latency_us, p)
}

/// The `p`-th percentile of the runner's iteration jitter in `stats`: |period − `nominal_ms`|,
/// milliseconds.
pub fn jitter_ms(stats: &LoopStats, p: f64, nominal_ms: f64) -> Option<f64> {
    let jitter: Vec<f64> = stats
        .iteration_period_ms
        .iter()
        .map(|t| (t - nominal_ms).abs())
        .collect();
    percentile(&jitter, p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_are_nearest_rank() {
        let v: Vec<f64> = (1..=100).rev().map(f64::from).collect();
        assert_eq!(percentile(&v, 50.0), Some(50.0));
        assert_eq!(percentile(&v, 99.0), Some(99.0));
        assert_eq!(percentile(&[3.0], 99.0), Some(3.0));
        assert_eq!(percentile(&[], 50.0), None);
        assert_eq!(percentile(&[1.0, 2.0, 3.0, 4.0], 50.0), Some(2.0));
        assert_eq!(percentile(&v, 100.0), Some(100.0));
        assert_eq!(percentile(&[3.0, f64::NAN, 1.0], 0.0), Some(1.0));
    }

    #[test]
    fn loop_latency_and_jitter_percentiles() {
        let stats = LoopStats {
            command_latency_us: vec![300.0, 100.0, 200.0],
            iteration_period_ms: vec![120.0, 121.5, 119.0, 120.2],
            ..LoopStats::default()
        };
        assert_eq!(latency_us(&stats, 50.0), Some(200.0));
        assert_eq!(latency_us(&stats, 100.0), Some(300.0));
        assert_eq!(jitter_ms(&stats, 100.0, 120.0), Some(1.5));
        assert_eq!(jitter_ms(&LoopStats::default(), 99.0, 120.0), None);
    }

    #[test]
    fn medians_of_odd_and_even_sets_skip_non_finite_values() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(median(&[f64::NAN, 5.0]), Some(5.0));
        assert_eq!(median(&[f64::NAN]), None);
    }
}
