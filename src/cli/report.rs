//! What a run leaves behind besides the recording: the figure series, the SVG figures, the summary
//! table and the JSON summary.

use std::path::{Path, PathBuf};
use std::time::Duration;

use controller::{Event, Mode};
use serde::Serialize;

use crate::analysis::figures::{Trace, traces_svg};
use crate::host::session::{SessionEvent, SessionOutcome};
use crate::host::trace::{TraceItem, TraceSink};
use crate::rt::recording::Recorder;

pub use crate::host::trace::Tee;

/// Collects the series the figures need (force downsampled to 50 Hz).
#[derive(Debug, Default)]
pub struct Collector {
    t0: Option<Duration>,
    contact_z_mm: Option<f64>,
    /// `(t_s, stiffness_kpa)` per iteration.
    pub stiffness: Vec<(f64, f64)>,
    /// `(t_s, depth_mm)` from robot states after contact.
    pub depth: Vec<(f64, f64)>,
    /// `(t_s, normal_force_n)`.
    pub force: Vec<(f64, f64)>,
    last_force_t: Option<f64>,
}

const SERIES_MAX: usize = 200_000;

impl TraceSink for Collector {
    fn record(&mut self, t: Duration, item: TraceItem<'_>) {
        let t0 = *self.t0.get_or_insert(t);
        let t_s = t.saturating_sub(t0).as_secs_f64();
        match item {
            TraceItem::Force {
                normal_force_n: Some(normal_force_n),
                ..
            } if normal_force_n.is_finite()
                && self.force.len() < SERIES_MAX
                && self.last_force_t.is_none_or(|last| t_s - last >= 0.02) =>
            {
                self.last_force_t = Some(t_s);
                self.force.push((t_s, normal_force_n));
            }
            TraceItem::RobotState { position_mm, .. } => {
                if let Some(c) = self.contact_z_mm
                    && self.depth.len() < SERIES_MAX
                {
                    self.depth.push((t_s, c - position_mm[2]));
                }
            }
            TraceItem::Event(SessionEvent::Controller(Event::ContactFound { z_mm, .. })) => {
                self.contact_z_mm = Some(*z_mm);
            }
            TraceItem::Event(SessionEvent::Controller(Event::Iteration(r))) => {
                if let Some(k) = r.stiffness_kpa
                    && self.stiffness.len() < SERIES_MAX
                {
                    self.stiffness.push((t_s, k));
                }
            }
            _ => {}
        }
    }
}

impl Collector {
    /// Writes the trial's SVG figures into `dir` with file names starting `name`; returns the paths.
    /// Figures without data are skipped.
    pub fn write_figures(
        &self,
        dir: &Path,
        name: &str,
        threshold_kpa: Option<f64>,
    ) -> std::io::Result<Vec<PathBuf>> {
        let mut written = Vec::new();
        if !self.stiffness.is_empty() {
            let traces = [Trace {
                label: format!("{name} stiffness"),
                points: self.stiffness.clone(),
            }];
            if let Ok(svg) = traces_svg(
                "Stiffness vs time",
                "time (s)",
                "stiffness (kPa)",
                &traces,
                threshold_kpa.map(|k| ("static threshold", k)),
            ) {
                let path = dir.join(format!("{name}-stiffness.svg"));
                std::fs::write(&path, svg)?;
                written.push(path);
            }
        }
        if !self.depth.is_empty() || !self.force.is_empty() {
            let traces = [
                Trace {
                    label: "depth below contact (mm)".into(),
                    points: self.depth.clone(),
                },
                Trace {
                    label: "normal force (N)".into(),
                    points: self.force.clone(),
                },
            ];
            if let Ok(svg) = traces_svg(
                "Depth and force vs time",
                "time (s)",
                "depth (mm) / force (N)",
                &traces,
                None,
            ) {
                let path = dir.join(format!("{name}-depth-force.svg"));
                std::fs::write(&path, svg)?;
                written.push(path);
            }
        }
        Ok(written)
    }
}

/// One trial's summary (a row of the table, an element of the JSON `trials`).
#[derive(Debug, Clone, Serialize)]
pub struct TrialSummary {
    /// `static` or `autonomous`.
    pub mode: &'static str,
    /// Trial duration, seconds (real or simulated, see `clock`).
    pub duration_s: f64,
    /// `real` or `simulated`.
    pub clock: &'static str,
    /// The ending's short name (`completed`, `static_complete`, `force_limit`, …, `interrupted`).
    pub outcome: String,
    /// The ending in words.
    pub reason: String,
    /// Static: the measured stiffness; autonomous: the threshold used, kPa.
    pub threshold_kpa: Option<f64>,
    /// Mean stiffness over the post-threshold window, kPa.
    pub stiffness_mean_kpa: Option<f64>,
    /// Sample variance over the window, kPa².
    pub stiffness_variance_kpa2: Option<f64>,
    /// Stiffness values in the window.
    pub window_samples: u32,
    /// Deepest commanded depth below contact, mm.
    pub max_depth_mm: f64,
    /// Force samples accepted by the controller.
    pub samples: u64,
    /// Faults and warnings (link latches, sensor warnings, the safety monitor's violation).
    pub faults: Vec<String>,
    /// The safety monitor's latched violation, if any.
    pub safety_violation: Option<String>,
    /// Sample arrival → robot command latency p50/p99, microseconds (real-time runs).
    pub latency_p50_us: Option<f64>,
    /// See `latency_p50_us`.
    pub latency_p99_us: Option<f64>,
    /// Iteration-period jitter p99, milliseconds (real-time runs).
    pub jitter_p99_ms: Option<f64>,
    /// Files written.
    pub files: Vec<PathBuf>,
}

impl TrialSummary {
    /// From a session outcome (None: no outcome, e.g. given up).
    pub fn new(
        mode: Mode,
        outcome: Option<&SessionOutcome>,
        duration_s: f64,
        clock: &'static str,
        interrupted: bool,
    ) -> Self {
        let mode_name = mode.name();
        let (name, reason) = match (outcome, interrupted) {
            (_, true) => (
                "interrupted".to_owned(),
                "interrupted by Ctrl-C (SIGINT)".to_owned(),
            ),
            (Some(o), false) => (
                o.outcome.reason.name().to_owned(),
                o.outcome.reason.describe(),
            ),
            (None, false) => (
                "no_outcome".to_owned(),
                "the trial did not finish".to_owned(),
            ),
        };
        let s = outcome.map(|o| &o.outcome.summary);
        Self {
            mode: mode_name,
            duration_s,
            clock,
            outcome: name,
            reason,
            threshold_kpa: s.and_then(|s| s.threshold_kpa),
            stiffness_mean_kpa: s.and_then(|s| s.stiffness_mean_kpa),
            stiffness_variance_kpa2: s.and_then(|s| s.stiffness_variance_kpa2),
            window_samples: s.map_or(0, |s| s.window_samples),
            max_depth_mm: s.map_or(0.0, |s| s.max_depth_mm),
            samples: s.map_or(0, |s| s.force_samples),
            faults: Vec::new(),
            safety_violation: outcome
                .and_then(|o| o.safety_violation.as_ref())
                .map(ToString::to_string),
            latency_p50_us: None,
            latency_p99_us: None,
            jitter_p99_ms: None,
            files: Vec::new(),
        }
    }
}

impl TrialSummary {
    /// Finishes `recorder` and lists its files (the MCAP and the CSV file); when it cannot finish,
    /// prints why and returns [`super::exit::ERROR`].
    pub(crate) fn finish_recording(&mut self, recorder: Recorder) -> Result<(), i32> {
        match recorder.finish() {
            Ok(files) => {
                self.files.push(files.mcap);
                self.files.push(files.csv);
                Ok(())
            }
            Err(e) => {
                eprintln!("palpate: {e}");
                Err(super::exit::ERROR)
            }
        }
    }
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "-".to_owned(), |v| format!("{v:.digits$}"))
}

/// The human-readable summary table.
pub fn table(trials: &[TrialSummary]) -> String {
    let mut out = String::new();
    out.push_str(&format!(
        "{:<11} {:>10} {:>11} {:>12} {:>14} {:>10} {:>11} {:>8} {:>6}  {}\n",
        "trial",
        "threshold",
        "stiff.mean",
        "stiff.var",
        "duration",
        "max depth",
        "samples",
        "window",
        "faults",
        "outcome"
    ));
    out.push_str(&format!(
        "{:<11} {:>10} {:>11} {:>12} {:>14} {:>10} {:>11} {:>8} {:>6}\n",
        "", "kPa", "kPa", "kPa²", "s", "mm", "", "n", ""
    ));
    for t in trials {
        out.push_str(&format!(
            "{:<11} {:>10} {:>11} {:>12} {:>14} {:>10.2} {:>11} {:>8} {:>6}  {}\n",
            t.mode,
            opt(t.threshold_kpa, 2),
            opt(t.stiffness_mean_kpa, 2),
            opt(t.stiffness_variance_kpa2, 3),
            format!("{:.1} ({})", t.duration_s, t.clock),
            t.max_depth_mm,
            t.samples,
            t.window_samples,
            t.faults.len(),
            t.outcome
        ));
    }
    for t in trials {
        for f in &t.faults {
            out.push_str(&format!("  {} fault: {f}\n", t.mode));
        }
        if let (Some(p50), Some(p99)) = (t.latency_p50_us, t.latency_p99_us) {
            out.push_str(&format!(
                "  {} loop: sample→command latency p50 {:.0} µs, p99 {:.0} µs; iteration jitter p99 {} ms\n",
                t.mode,
                p50,
                p99,
                opt(t.jitter_p99_ms, 2)
            ));
        }
    }
    out
}
