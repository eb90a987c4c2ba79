//! Trial runners: what executes one trial of the protocol.

use std::time::Duration;

use controller::{EndReason, Event, Mode};

use super::{
    ExperimentError, Series, SeriesStats, TrialMode, TrialResult, TrialSpec, TrialStatus, Window,
    mean, sample_variance,
};
use crate::host::session::{SessionEvent, SessionOutcome};
use crate::host::trace::{TraceItem, TraceSink};
use crate::sim::world::{World, WorldConfig, WorldReport};

/// Runs one trial of the protocol. Implementations must be deterministic in the spec (same spec,
/// same result) for the report to be reproducible; a real-time runner cannot be, and says so by
/// returning `false` from [`TrialRunner::concurrent`] and `None` as the trace hash.
pub trait TrialRunner: Sync {
    /// Runs the trial.
    fn run_trial(&self, spec: &TrialSpec) -> Result<TrialResult, ExperimentError>;
    /// Whether trials may run at the same time (the world: yes; one robot cell: no).
    fn concurrent(&self) -> bool {
        true
    }
    /// A short name for the report (`world`).
    fn name(&self) -> &str;
    /// The full base configuration, for the report.
    fn config_json(&self) -> serde_json::Value;
}

/// The seeded virtual-time world ([`crate::sim::world`]): each trial is the base configuration with
/// the trial's seed and location.
#[derive(Debug, Clone)]
pub struct WorldTrialRunner {
    base: WorldConfig,
}

impl WorldTrialRunner {
    /// A runner on this base world. Refuses a base that sets its own `phantom` (it would replace
    /// every location).
    pub fn new(base: WorldConfig) -> Result<Self, ExperimentError> {
        if base.phantom.is_some() {
            return Err(ExperimentError::PhantomOverride);
        }
        Ok(Self { base })
    }

    /// The world configuration of one trial.
    pub fn trial_config(&self, spec: &TrialSpec) -> WorldConfig {
        WorldConfig {
            seed: spec.seed,
            preset: spec.location,
            ..self.base.clone()
        }
    }
}

/// Collects the controller's per-iteration records and the static result from the trace.
#[derive(Debug, Default)]
pub(super) struct Collect {
    series: Series,
    steps: Vec<u32>,
    threshold_iteration: Option<u32>,
}

impl TraceSink for Collect {
    fn record(&mut self, _t: Duration, item: TraceItem<'_>) {
        if let TraceItem::Event(SessionEvent::Controller(Event::Iteration(r))) = item {
            self.series.t_s.push(r.t.as_secs_f64());
            self.series.stiffness_kpa.push(r.stiffness_kpa);
            self.series.depth_mm.push(r.depth_mm);
            self.series.force_n.push(r.force_n);
            self.steps.push(r.steps_in_iteration);
        } else if let TraceItem::Event(SessionEvent::Controller(Event::ThresholdReached {
            iteration,
            ..
        })) = item
        {
            self.threshold_iteration.get_or_insert(*iteration);
        }
    }
}

/// Builds the trial's result from how the session ended, the trial's duration (simulated or real
/// seconds), its trace hash (the world only) and the collected series.
pub(super) fn result_of(
    spec: &TrialSpec,
    outcome: Option<&SessionOutcome>,
    duration_s: f64,
    trace_hash: Option<String>,
    collected: Collect,
) -> TrialResult {
    let outcome = outcome.map(|o| &o.outcome);
    let summary = outcome.map(|o| &o.summary);
    let status = match (spec.mode, outcome.map(|o| &o.reason)) {
        (_, None) => TrialStatus::CutOff,
        (TrialMode::Static, Some(EndReason::StaticComplete)) => TrialStatus::StaticComplete,
        (TrialMode::Autonomous, Some(EndReason::Completed)) => TrialStatus::Completed,
        (TrialMode::Autonomous, Some(EndReason::MaxDuration)) => TrialStatus::ThresholdNotReached,
        _ => TrialStatus::Failed,
    };
    let static_stiffness_kpa = match (spec.mode, status) {
        (TrialMode::Static, TrialStatus::StaticComplete) => summary.and_then(|s| s.threshold_kpa),
        _ => None,
    };
    // The window exists only for a trial that reached the threshold and completed its window.
    let window = match (spec.mode, status, summary) {
        (TrialMode::Autonomous, TrialStatus::Completed, Some(s)) => {
            s.stiffness_mean_kpa.map(|mean_kpa| Window {
                mean_kpa,
                variance_kpa2: s.stiffness_variance_kpa2,
                samples: s.window_samples,
            })
        }
        _ => None,
    };
    let values: Vec<f64> = collected
        .series
        .stiffness_kpa
        .iter()
        .flatten()
        .copied()
        .collect();
    let all_iterations =
        (spec.mode == TrialMode::Autonomous && !values.is_empty()).then(|| SeriesStats {
            n: values.len(),
            mean: mean(&values),
            variance: sample_variance(&values),
        });
    let steps: Vec<f64> = collected.steps.iter().map(|&s| f64::from(s)).collect();
    let surface = summary.and_then(|s| s.surface.as_deref());
    TrialResult {
        trial: spec.trial,
        mode: spec.mode,
        seed: spec.seed,
        status,
        end_reason: outcome.map(|o| o.reason.name().to_owned()),
        static_stiffness_kpa,
        threshold_kpa: spec.threshold_kpa,
        threshold_reached_at_s: summary
            .and_then(|s| s.threshold_reached_at)
            .map(controller::Timestamp::as_secs_f64),
        threshold_iteration: collected.threshold_iteration,
        window,
        difference_to_static_kpa: None,
        relative_to_static: None,
        all_iterations,
        iterations: summary.map_or(0, |s| s.iterations),
        mean_steps_per_iteration: if steps.is_empty() { 0.0 } else { mean(&steps) },
        max_depth_mm: summary.map_or(0.0, |s| s.max_depth_mm),
        surface_z_mm: surface.map(|s| s.z_mm),
        surface_source: surface.map(|s| s.source),
        surface_residual_n: surface.and_then(|s| s.residual_n),
        detected_contact_z_mm: summary.and_then(|s| s.contact_z_mm),
        surface_error_mm: None,
        site_offset_mm: None,
        duration_s,
        trace_hash,
        series: collected.series,
        cell: None,
    }
}

/// The controller mode of a trial.
pub(super) fn mode_of(spec: &TrialSpec) -> Result<Mode, ExperimentError> {
    match (spec.mode, spec.threshold_kpa) {
        (TrialMode::Static, _) => Ok(Mode::Static),
        (TrialMode::Autonomous, Some(threshold_kpa)) => Ok(Mode::Autonomous {
            threshold_kpa,
            surface_z_mm: spec.surface_z_mm,
        }),
        (TrialMode::Autonomous, None) => Err(ExperimentError::Runner {
            location: spec.location,
            mode: spec.mode.name(),
            trial: spec.trial,
            message: "an autonomous trial needs a threshold".into(),
        }),
    }
}

impl TrialRunner for WorldTrialRunner {
    fn run_trial(&self, spec: &TrialSpec) -> Result<TrialResult, ExperimentError> {
        let mode = mode_of(spec)?;
        let mut world =
            World::new(self.trial_config(spec), mode).map_err(|error| ExperimentError::World {
                location: spec.location,
                mode: spec.mode.name(),
                trial: spec.trial,
                error,
            })?;
        let mut collected = Collect::default();
        let report: WorldReport = world.run(&mut collected);
        let mut result = result_of(
            spec,
            report.outcome.as_ref(),
            report.sim_s,
            Some(format!("{:016x}", report.trace_hash)),
            collected,
        );
        let config = self.trial_config(spec);
        let truth_mm = config.true_surface_z_mm();
        result.surface_error_mm = result.surface_z_mm.map(|z| z - truth_mm);
        result.site_offset_mm = Some(config.site_offset_xy_mm());
        Ok(result)
    }

    fn name(&self) -> &str {
        "world"
    }

    fn config_json(&self) -> serde_json::Value {
        serde_json::to_value(&self.base).unwrap_or(serde_json::Value::Null)
    }
}
