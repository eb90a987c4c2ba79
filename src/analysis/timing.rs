//! Timing figures of one trial, read from its trace, and the comparison of two sets of trials (the
//! virtual-time world against the same emulators run in real time over loopback) by the exact
//! rank-sum test.
//!
//! A [`TimingProbe`] is a [`TraceSink`]: it works the same on a world run, a runner's trial and a
//! replay, on the trace's own clock. It never reads a clock itself.

use std::time::Duration;

use controller::{Event, MoveKind, Phase};
use serde::Serialize;

use super::experiment::{mean, sample_variance};
use super::stats::ranksum::rank_sum_exact;
use super::stats::{median, percentile};
use crate::host::session::{RobotRequest, SessionEvent, SessionOutcome};
use crate::host::trace::{TraceItem, TraceSink};

/// Samples this close before contact are left out of the free-air noise figure (the probe may
/// already touch).
pub const FREE_AIR_MARGIN: Duration = Duration::from_millis(500);

/// What the probe keeps of one iteration.
#[derive(Debug, Clone, Copy)]
struct Iteration {
    steps: u32,
    lateral_moves: u32,
    reached: bool,
    stiffness_kpa: Option<f64>,
    depth_mm: f64,
}

/// Collects the timing of one trial from its trace.
#[derive(Debug, Default, Clone)]
pub struct TimingProbe {
    /// Trace time of every move request of the autonomous phase, with its kind.
    autonomous_moves: Vec<(Duration, MoveKind)>,
    /// Trace time of every force sample.
    samples: Vec<Duration>,
    /// Trace time of every robot state the link delivered.
    states: Vec<Duration>,
    /// Per iteration.
    iterations: Vec<Iteration>,
    /// Iteration index at which the threshold was reached.
    threshold_iteration: Option<u32>,
    /// Where contact was found, z millimetres, and the force that found it, newtons.
    contact: Option<(f64, f64)>,
    /// Normal force of the samples before contact (after the tare), with their trace times.
    free_air: Vec<(Duration, f64)>,
    /// The trace time contact was found.
    contact_at: Option<Duration>,
    autonomous: bool,
    outcome: Option<SessionOutcome>,
}

impl TraceSink for TimingProbe {
    fn record(&mut self, t: Duration, item: TraceItem<'_>) {
        match item {
            TraceItem::Force { normal_force_n, .. } => {
                self.samples.push(t);
                if let Some(f) = normal_force_n.filter(|f| f.is_finite())
                    && self.contact_at.is_none()
                {
                    self.free_air.push((t, f));
                }
            }
            TraceItem::RobotState { .. } => self.states.push(t),
            TraceItem::Request(RobotRequest::Move { kind, .. }) if self.autonomous => {
                self.autonomous_moves.push((t, *kind));
            }
            TraceItem::Event(SessionEvent::Controller(event)) => match event {
                Event::PhaseChanged { phase, .. } => {
                    self.autonomous = *phase == Phase::Palpating;
                }
                Event::Iteration(r) => self.iterations.push(Iteration {
                    steps: r.steps_in_iteration,
                    lateral_moves: r.lateral_moves,
                    reached: r.reached_tolerance,
                    stiffness_kpa: r.stiffness_kpa,
                    depth_mm: r.depth_mm,
                }),
                Event::ThresholdReached { iteration, .. } => {
                    self.threshold_iteration = Some(*iteration);
                }
                Event::ContactFound { z_mm, force_n, .. } => {
                    self.contact = Some((*z_mm, *force_n));
                    self.contact_at = Some(t);
                }
                _ => {}
            },
            TraceItem::Finished(outcome) => self.outcome = Some(outcome.clone()),
            _ => {}
        }
    }
}

fn gaps_ms(times: &[Duration]) -> Vec<f64> {
    times
        .windows(2)
        .filter_map(|w| match w {
            [a, b] => Some(b.saturating_sub(*a).as_secs_f64() * 1000.0),
            _ => None,
        })
        .collect()
}

/// The timing figures of one autonomous trial (and the threshold its static trial gave).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrialTiming {
    /// The seed that named the trial pair.
    pub seed: u64,
    /// The static trial's stiffness, the autonomous trial's threshold, kPa.
    pub threshold_kpa: Option<f64>,
    /// Window mean stiffness, kPa.
    pub window_mean_kpa: Option<f64>,
    /// Window sample variance, kPa².
    pub window_variance_kpa2: Option<f64>,
    /// Stiffness values in the window.
    pub window_n: u32,
    /// Iteration at which the threshold was reached.
    pub threshold_iteration: Option<u32>,
    /// Deepest commanded depth below contact, millimetres.
    pub max_depth_mm: f64,
    /// Where the autonomous trial found contact, z millimetres (user frame).
    pub contact_z_mm: Option<f64>,
    /// The force sample that found it, newtons.
    pub contact_force_n: Option<f64>,
    /// Where the static trial before it found contact, z millimetres.
    pub static_contact_z_mm: Option<f64>,
    /// SD of the normal force before contact (the last [`FREE_AIR_MARGIN`] before it left out),
    /// newtons: the sensor noise as the controller sees it.
    pub free_air_force_sd_n: Option<f64>,
    /// Autonomous iterations.
    pub iterations: u32,
    /// Mean normal steps per iteration.
    pub steps_per_iteration: f64,
    /// Mean pure lateral moves per iteration.
    pub lateral_moves_per_iteration: f64,
    /// Median depth of the iterations, millimetres below contact.
    pub depth_p50_mm: Option<f64>,
    /// Share of iterations that met the force tolerance.
    pub reached_share: f64,
    /// Share of iterations without a stiffness.
    pub no_stiffness_share: f64,
    /// Median interval between two consecutive autonomous move requests, milliseconds. The
    /// controller sends the next move on the previous one's `MoveDone`, so within an iteration this
    /// is the robot's round trip: the request's transit, the motion, the reply's transit.
    pub move_interval_p50_ms: Option<f64>,
    /// Median interval between the robot states the link delivered, milliseconds.
    pub state_interval_p50_ms: Option<f64>,
    /// 99th percentile of the interval between two force samples, milliseconds.
    pub sample_gap_p99_ms: Option<f64>,
}

impl TimingProbe {
    /// The figures, given the threshold of the static trial and the seed that names the pair.
    pub fn timing(&self, seed: u64, threshold_kpa: Option<f64>) -> TrialTiming {
        let summary = self.outcome.as_ref().map(|o| &o.outcome.summary);
        let n = self.iterations.len();
        let share = |f: &dyn Fn(&Iteration) -> bool| {
            if n == 0 {
                0.0
            } else {
                self.iterations.iter().filter(|i| f(i)).count() as f64 / n as f64
            }
        };
        let steps: Vec<f64> = self.iterations.iter().map(|i| f64::from(i.steps)).collect();
        let laterals: Vec<f64> = self
            .iterations
            .iter()
            .map(|i| f64::from(i.lateral_moves))
            .collect();
        let depths: Vec<f64> = self.iterations.iter().map(|i| i.depth_mm).collect();
        let move_times: Vec<Duration> = self.autonomous_moves.iter().map(|(t, _)| *t).collect();
        TrialTiming {
            seed,
            threshold_kpa,
            window_mean_kpa: summary.and_then(|s| s.stiffness_mean_kpa),
            window_variance_kpa2: summary.and_then(|s| s.stiffness_variance_kpa2),
            window_n: summary.map_or(0, |s| s.window_samples),
            threshold_iteration: self.threshold_iteration,
            max_depth_mm: summary.map_or(0.0, |s| s.max_depth_mm),
            contact_z_mm: self.contact.map(|c| c.0),
            contact_force_n: self.contact.map(|c| c.1),
            static_contact_z_mm: None,
            free_air_force_sd_n: self.free_air_sd_n(),
            iterations: u32::try_from(n).unwrap_or(u32::MAX),
            steps_per_iteration: if n == 0 { 0.0 } else { mean(&steps) },
            lateral_moves_per_iteration: if n == 0 { 0.0 } else { mean(&laterals) },
            depth_p50_mm: median(&depths),
            reached_share: share(&|i| i.reached),
            no_stiffness_share: share(&|i| i.stiffness_kpa.is_none()),
            move_interval_p50_ms: median(&gaps_ms(&move_times)),
            state_interval_p50_ms: median(&gaps_ms(&self.states)),
            sample_gap_p99_ms: percentile(&gaps_ms(&self.samples), 99.0),
        }
    }

    fn free_air_sd_n(&self) -> Option<f64> {
        let end = self.contact_at?.checked_sub(FREE_AIR_MARGIN)?;
        let forces: Vec<f64> = self
            .free_air
            .iter()
            .filter(|(t, _)| *t < end)
            .map(|(_, f)| *f)
            .collect();
        sample_variance(&forces).map(f64::sqrt)
    }

    /// Where contact was found, z millimetres.
    pub fn contact_z_mm(&self) -> Option<f64> {
        self.contact.map(|c| c.0)
    }

    /// The session's outcome, once the trace has finished.
    pub fn outcome(&self) -> Option<&SessionOutcome> {
        self.outcome.as_ref()
    }
}

/// A figure of [`TrialTiming`] that the comparison tests.
#[derive(Debug, Clone, Copy)]
pub struct Metric {
    /// Its name (the field's).
    pub name: &'static str,
    /// Its unit, for the table.
    pub unit: &'static str,
    /// Reads it; `None` where the trial has none.
    pub get: fn(&TrialTiming) -> Option<f64>,
}

/// Every figure the comparison tests, in table order.
pub const METRICS: &[Metric] = &[
    Metric {
        name: "threshold_kpa",
        unit: "kPa",
        get: |t| t.threshold_kpa,
    },
    Metric {
        name: "window_mean_kpa",
        unit: "kPa",
        get: |t| t.window_mean_kpa,
    },
    Metric {
        name: "window_variance_kpa2",
        unit: "kPa²",
        get: |t| t.window_variance_kpa2,
    },
    Metric {
        name: "window_n",
        unit: "",
        get: |t| Some(f64::from(t.window_n)),
    },
    Metric {
        name: "threshold_iteration",
        unit: "",
        get: |t| t.threshold_iteration.map(f64::from),
    },
    Metric {
        name: "max_depth_mm",
        unit: "mm",
        get: |t| Some(t.max_depth_mm),
    },
    Metric {
        name: "contact_z_mm",
        unit: "mm",
        get: |t| t.contact_z_mm,
    },
    Metric {
        name: "static_contact_z_mm",
        unit: "mm",
        get: |t| t.static_contact_z_mm,
    },
    Metric {
        name: "contact_force_n",
        unit: "N",
        get: |t| t.contact_force_n,
    },
    Metric {
        name: "free_air_force_sd_n",
        unit: "N",
        get: |t| t.free_air_force_sd_n,
    },
    Metric {
        name: "steps_per_iteration",
        unit: "",
        get: |t| Some(t.steps_per_iteration),
    },
    Metric {
        name: "lateral_moves_per_iteration",
        unit: "",
        get: |t| Some(t.lateral_moves_per_iteration),
    },
    Metric {
        name: "depth_p50_mm",
        unit: "mm",
        get: |t| t.depth_p50_mm,
    },
    Metric {
        name: "reached_share",
        unit: "",
        get: |t| Some(t.reached_share),
    },
    Metric {
        name: "no_stiffness_share",
        unit: "",
        get: |t| Some(t.no_stiffness_share),
    },
    Metric {
        name: "move_interval_p50_ms",
        unit: "ms",
        get: |t| t.move_interval_p50_ms,
    },
    Metric {
        name: "state_interval_p50_ms",
        unit: "ms",
        get: |t| t.state_interval_p50_ms,
    },
    Metric {
        name: "sample_gap_p99_ms",
        unit: "ms",
        get: |t| t.sample_gap_p99_ms,
    },
];

/// One figure of two sets of trials, side by side.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MetricComparison {
    /// The figure's name.
    pub metric: &'static str,
    /// Its unit.
    pub unit: &'static str,
    /// Trials of the first set that have it, and their median.
    pub n_a: usize,
    /// Median over the first set.
    pub median_a: Option<f64>,
    /// Trials of the second set that have it.
    pub n_b: usize,
    /// Median over the second set.
    pub median_b: Option<f64>,
    /// Mean over the first set.
    pub mean_a: Option<f64>,
    /// Mean over the second set.
    pub mean_b: Option<f64>,
    /// Sample SD over the first set.
    pub sd_a: Option<f64>,
    /// Sample SD over the second set.
    pub sd_b: Option<f64>,
    /// Two-sided exact rank-sum p of the first set against the second; `None` when a set is empty.
    pub p_two_sided: Option<f64>,
}

/// Compares every [`METRICS`] figure of `a` against `b`.
pub fn compare(a: &[TrialTiming], b: &[TrialTiming]) -> Vec<MetricComparison> {
    METRICS
        .iter()
        .map(|m| {
            let xa: Vec<f64> = a
                .iter()
                .filter_map(m.get)
                .filter(|v| v.is_finite())
                .collect();
            let xb: Vec<f64> = b
                .iter()
                .filter_map(m.get)
                .filter(|v| v.is_finite())
                .collect();
            let sd = |x: &[f64]| sample_variance(x).map(f64::sqrt);
            let avg = |x: &[f64]| (!x.is_empty()).then(|| mean(x));
            MetricComparison {
                metric: m.name,
                unit: m.unit,
                n_a: xa.len(),
                median_a: median(&xa),
                n_b: xb.len(),
                median_b: median(&xb),
                mean_a: avg(&xa),
                mean_b: avg(&xb),
                sd_a: sd(&xa),
                sd_b: sd(&xb),
                p_two_sided: rank_sum_exact(&xa, &xb).ok().map(|r| r.p_two_sided),
            }
        })
        .collect()
}

/// A Markdown table of a comparison: figure, median (mean ± SD) of each set, p.
pub fn markdown_table(rows: &[MetricComparison], name_a: &str, name_b: &str) -> String {
    fn cell(median: Option<f64>, mean: Option<f64>, sd: Option<f64>, n: usize) -> String {
        match (median, mean) {
            (Some(m), Some(a)) => {
                let sd = sd.map_or_else(String::new, |s| format!(" ± {}", figure(s)));
                format!("{} ({}{sd}, n = {n})", figure(m), figure(a))
            }
            _ => "–".into(),
        }
    }
    let mut out = format!(
        "| figure | {name_a}: median (mean ± SD) | {name_b}: median (mean ± SD) | rank-sum p |\n|---|---|---|---|\n"
    );
    for r in rows {
        let unit = if r.unit.is_empty() {
            String::new()
        } else {
            format!(" ({})", r.unit)
        };
        let p = r
            .p_two_sided
            .map_or_else(|| "–".into(), |p| format!("{p:.3}"));
        out.push_str(&format!(
            "| {}{unit} | {} | {} | {p} |\n",
            r.metric,
            cell(r.median_a, r.mean_a, r.sd_a, r.n_a),
            cell(r.median_b, r.mean_b, r.sd_b, r.n_b),
        ));
    }
    out
}

/// A figure with three significant digits, without a float tail.
fn figure(v: f64) -> String {
    let a = v.abs();
    if a >= 100.0 || a == 0.0 || !a.is_finite() {
        format!("{v:.0}")
    } else {
        // Digits after the point for three significant ones.
        let decimals = (2 - a.log10().floor() as i32).max(0) as usize;
        format!("{v:.decimals$}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn timing(seed: u64, steps: f64) -> TrialTiming {
        TrialTiming {
            seed,
            threshold_kpa: Some(50.0),
            window_mean_kpa: None,
            window_variance_kpa2: None,
            window_n: 0,
            threshold_iteration: None,
            max_depth_mm: 1.0,
            contact_z_mm: None,
            contact_force_n: None,
            static_contact_z_mm: None,
            free_air_force_sd_n: None,
            iterations: 10,
            steps_per_iteration: steps,
            lateral_moves_per_iteration: 0.0,
            depth_p50_mm: None,
            reached_share: 0.5,
            no_stiffness_share: 0.0,
            move_interval_p50_ms: Some(30.0),
            state_interval_p50_ms: None,
            sample_gap_p99_ms: None,
        }
    }

    #[test]
    fn a_shifted_set_is_significant_and_an_equal_one_is_not() {
        let a: Vec<TrialTiming> = (0..8).map(|i| timing(i, 0.3 + 0.01 * i as f64)).collect();
        let b: Vec<TrialTiming> = (0..8).map(|i| timing(i, 0.5 + 0.01 * i as f64)).collect();
        let rows = compare(&a, &b);
        let steps = rows
            .iter()
            .find(|r| r.metric == "steps_per_iteration")
            .expect("steps row");
        assert!(steps.p_two_sided.expect("p") < 0.001, "{steps:?}");
        assert_eq!(steps.n_a, 8);
        let same = compare(&a, &a);
        let steps = same
            .iter()
            .find(|r| r.metric == "steps_per_iteration")
            .expect("steps row");
        assert!(steps.p_two_sided.expect("p") > 0.9, "{steps:?}");
        // A figure no trial has gives no test.
        let window = rows
            .iter()
            .find(|r| r.metric == "window_mean_kpa")
            .expect("window row");
        assert_eq!(window.p_two_sided, None);
        let table = markdown_table(&rows, "world", "loopback");
        assert!(
            table.contains("| steps_per_iteration | 0.335 (0.335 ± 0.0245, n = 8) |"),
            "{table}"
        );
    }

    #[test]
    fn intervals_come_from_the_trace_clock() {
        let mut probe = TimingProbe::default();
        for ms in [0_u64, 1, 2, 4] {
            probe.samples.push(Duration::from_millis(ms));
        }
        probe.autonomous_moves = vec![
            (Duration::from_millis(100), MoveKind::Step),
            (Duration::from_millis(130), MoveKind::Step),
            (Duration::from_millis(170), MoveKind::Lateral),
        ];
        let t = probe.timing(7, Some(40.0));
        assert_eq!(t.move_interval_p50_ms, Some(35.0));
        assert_eq!(t.sample_gap_p99_ms, Some(2.0));
        assert_eq!(t.seed, 7);
        assert_eq!(t.iterations, 0);
    }
}
