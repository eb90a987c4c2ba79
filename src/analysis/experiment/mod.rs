//! The paper's experiment: static then autonomous trials at each phantom location, the exact
//! rank-sum tests between locations, and Figs. 6–8.
//!
//! Protocol, for each location (`docs/experiment.md`):
//! 1. `trials` static indentation trials, each with its own derived seed; the mean of their
//!    stiffness is the location's **static stiffness** and the threshold of its autonomous trials;
//! 2. `trials` autonomous trials at that threshold. Each gives its stiffness series and, when the
//!    threshold was reached, the controller's window statistics (mean and sample variance over the
//!    30 s after the threshold, [`controller::Summary`]) and the difference of that mean to the
//!    static stiffness. A trial that never reached the threshold has **no window**: it is reported
//!    as such and left out of the tests, with the count of missing trials next to every p-value.
//!
//! Trials run through a [`TrialRunner`]: [`WorldTrialRunner`] (the seeded virtual-time world, run
//! in parallel with rayon) is the one built in; a real-time runner against a cell or `palpate mock`
//! plugs in behind the same trait and declares itself sequential
//! ([`TrialRunner::concurrent`] = `false`). Each trial's seed is derived from the experiment seed
//! and (location, trial, mode) only ([`trial_seed`]) and results are collected in a fixed order, so
//! the report is the same whatever the thread count.
//!
//! [`ExperimentConfig`] is the protocol's effective configuration (trials, locations, seed and the
//! base world) as one tree of sections with dotted keys, for `--print-config`, `--config-file` and
//! `--set`; [`run_in_current_pool`] runs a protocol on the caller's thread pool, as the sweep
//! ([`crate::analysis::sweep`]) runs many.

mod cell;
mod config;
mod keytree;
mod output;
mod runner;
mod stats;

use std::sync::atomic::{AtomicU32, Ordering};

use mock_hw::phantom::Preset;
use rayon::prelude::*;
use serde::Serialize;

use crate::sim::world::{WorldConfig, WorldError};

pub use cell::CellTrialRunner;
pub use config::{ConfigError, DERIVED, ExperimentConfig, WORLD_SECTIONS, split_assignment};
pub use keytree::value_from_text;
pub use output::{OutputFiles, write_outputs};
pub use runner::{TrialRunner, WorldTrialRunner};
pub use stats::{LocationSummary, MeanSd, PairTest, Quantiles, Tests, mean, sample_variance};

/// The version tag of `report.json`'s layout (bumped when a field is renamed or removed).
pub const REPORT_FORMAT: &str = "palpate-experiment/1";

/// Most trials per location and mode (a bound on the work one command line can ask for).
pub const TRIALS_MAX: u32 = 1000;

/// What to run.
#[derive(Debug, Clone, PartialEq)]
pub struct ExperimentOptions {
    /// Trials per location and mode (paper: 5).
    pub trials: u32,
    /// Locations, in report order (default: all six).
    pub locations: Vec<Preset>,
    /// The experiment seed; every trial's world seed is derived from it ([`trial_seed`]).
    pub seed: u64,
    /// The base world: every trial runs this configuration with its own seed and location
    /// (`seed` and `preset` are overwritten; `phantom` must be `None`).
    pub world: WorldConfig,
    /// Worker threads; `None` = one per core. Does not change the results.
    pub threads: Option<usize>,
}

impl Default for ExperimentOptions {
    fn default() -> Self {
        Self {
            trials: 5,
            locations: Preset::ALL.to_vec(),
            seed: 1,
            world: WorldConfig::default(),
            threads: None,
        }
    }
}

/// Static indentation or autonomous palpation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TrialMode {
    /// Static indentation (gives the threshold).
    Static,
    /// Autonomous AR-modulated palpation at the location's threshold.
    Autonomous,
}

impl TrialMode {
    /// `static` or `autonomous`.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Static => "static",
            Self::Autonomous => "autonomous",
        }
    }
}

/// One trial to run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrialSpec {
    /// Where.
    pub location: Preset,
    /// Trial number within the location and mode, from 0.
    pub trial: u32,
    /// Static or autonomous.
    pub mode: TrialMode,
    /// The trial's own seed ([`trial_seed`]).
    pub seed: u64,
    /// Autonomous only: the threshold (the location's static stiffness), kPa.
    pub threshold_kpa: Option<f64>,
    /// Autonomous only: the location's surface estimate (mean over its static trials), user frame z
    /// in millimetres, carried like the threshold; `None` lets the trial fit its own.
    pub surface_z_mm: Option<f64>,
}

/// How a trial ended, for the statistics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TrialStatus {
    /// Static: the measurement was taken.
    StaticComplete,
    /// Autonomous: the threshold was reached and the 30 s window elapsed.
    Completed,
    /// Autonomous: the threshold was never reached (`MaxDuration`); no window.
    ThresholdNotReached,
    /// Any other ending (a fault, a limit); see `end_reason`.
    Failed,
    /// The run was cut off at the world's `max_sim_s` without an outcome.
    CutOff,
}

/// The post-threshold window statistics of an autonomous trial (the controller's own).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Window {
    /// Mean stiffness over the window, kPa.
    pub mean_kpa: f64,
    /// Sample variance (n − 1) over the window, kPa²; `None` below two samples.
    pub variance_kpa2: Option<f64>,
    /// Stiffness values in the window.
    pub samples: u32,
}

/// Mean and sample variance of a set of values.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SeriesStats {
    /// Values.
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// Sample variance (n − 1); `None` below two values.
    pub variance: Option<f64>,
}

/// A trial's per-iteration series, column-wise (one entry per controller iteration).
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct Series {
    /// End of the iteration, seconds on the trial's clock.
    pub t_s: Vec<f64>,
    /// Stiffness, kPa; `null` where none was computed (too shallow, no positive force).
    pub stiffness_kpa: Vec<Option<f64>>,
    /// Depth below contact of the last completed move, millimetres.
    pub depth_mm: Vec<f64>,
    /// Measured force, newtons.
    pub force_n: Vec<f64>,
}

/// Everything one trial gave.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrialResult {
    /// Trial number within the location and mode, from 0.
    pub trial: u32,
    /// Static or autonomous.
    pub mode: TrialMode,
    /// The trial's seed (the world's seed).
    pub seed: u64,
    /// How it ended, for the statistics.
    pub status: TrialStatus,
    /// The controller's end reason (`static_complete`, `completed`, `max_duration`, …), if any.
    pub end_reason: Option<String>,
    /// Static: the measured stiffness, kPa.
    pub static_stiffness_kpa: Option<f64>,
    /// Autonomous: the threshold it ran with, kPa.
    pub threshold_kpa: Option<f64>,
    /// Autonomous: when the threshold was reached, seconds on the trial's clock.
    pub threshold_reached_at_s: Option<f64>,
    /// Autonomous: the iteration (from 0) whose stiffness first reached the threshold.
    pub threshold_iteration: Option<u32>,
    /// Autonomous: the post-threshold window; `None` when the threshold was never reached.
    pub window: Option<Window>,
    /// Autonomous: window mean minus the location's static stiffness, kPa.
    pub difference_to_static_kpa: Option<f64>,
    /// Autonomous: window mean divided by the location's static stiffness.
    pub relative_to_static: Option<f64>,
    /// Autonomous: stiffness over every iteration that has one (for trials without a window, the
    /// only figure there is; not used by the tests).
    pub all_iterations: Option<SeriesStats>,
    /// Autonomous iterations.
    pub iterations: u32,
    /// Mean normal steps per iteration (robot timing shapes it, `docs/controller.md` §7).
    pub mean_steps_per_iteration: f64,
    /// Deepest commanded depth below contact, millimetres.
    pub max_depth_mm: f64,
    /// The trial's surface estimate (fitted, or carried from the static trials), user frame z in
    /// millimetres.
    pub surface_z_mm: Option<f64>,
    /// Where the estimate came from (`fitted` or `carried`).
    pub surface_source: Option<controller::SurfaceSource>,
    /// RMS force residual of the trial's own contact-point fit, newtons.
    pub surface_residual_n: Option<f64>,
    /// The contact z the approach detected, user frame, millimetres.
    pub detected_contact_z_mm: Option<f64>,
    /// The world only, where the truth is known: the estimate minus the true surface z, millimetres.
    pub surface_error_mm: Option<f64>,
    /// The world only: the palpated point's offset from the nodule axis, phantom frame `[x, y]`
    /// in millimetres (x along the default sinusoid), as the site rule placed it
    /// (`phantom.site`).
    pub site_offset_mm: Option<[f64; 2]>,
    /// Simulated (or real) duration of the run, seconds.
    pub duration_s: f64,
    /// The world's trace hash, hexadecimal (equal for equal runs); `None` for a real-time run.
    pub trace_hash: Option<String>,
    /// The per-iteration series (empty for static trials).
    pub series: Series,
    /// What a trial on a cell saw on its links (absent for the world's trials).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cell: Option<CellTrialFacts>,
}

/// What one real-time trial on a cell saw: its link counters, how it ended on the robot side, and
/// its recording. `report.json` carries it for the trials of `palpate experiment --config`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CellTrialFacts {
    /// Force samples delivered to the session (each one is recorded on `/netft/force`).
    pub samples: u64,
    /// RDT datagrams read from the socket during the trial (duplicates and late ones included).
    pub datagrams: u64,
    /// Longest gap between two datagram arrivals, milliseconds.
    pub max_datagram_gap_ms: f64,
    /// Datagram gaps longer than 10 ms.
    pub datagram_gaps_over_10ms: u64,
    /// Moves the session commanded (the controller's and the safety monitor's).
    pub moves: u32,
    /// The kind of the last move (`retract`, `step`, …, snake_case); `None` without any move.
    pub last_move: Option<String>,
    /// Whether the robot confirmed the controller's retract.
    pub retract_confirmed: bool,
    /// The safety monitor's latched violation, if it fired.
    pub safety_violation: Option<String>,
    /// Faults and warnings seen (link latches, sensor warnings).
    pub faults: Vec<String>,
    /// The trial's recording, relative to the output directory (`trials/NAME.mcap`).
    pub recording: String,
}

/// One location's trials and figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LocationReport {
    /// Preset name: `none`, `nodule-3`, … `nodule-15`.
    pub location: Preset,
    /// Nodule diameter, millimetres; `null` for plain silicone.
    pub nodule_diameter_mm: Option<f64>,
    /// Static stiffness per static trial, kPa (`null` where a trial gave none).
    pub static_stiffness_kpa: Vec<Option<f64>>,
    /// The location's static stiffness: the mean of the static trials, kPa. The threshold of its
    /// autonomous trials.
    pub threshold_kpa: f64,
    /// Standard deviation of the static trials, kPa (`null` below two).
    pub static_sd_kpa: Option<f64>,
    /// The static trials.
    pub static_trials: Vec<TrialResult>,
    /// The autonomous trials.
    pub autonomous_trials: Vec<TrialResult>,
    /// Summary statistics over the autonomous trials.
    pub summary: LocationSummary,
}

/// Wall-clock facts of a run: not part of `report.json` (they differ between equal runs).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Timing {
    /// Wall time of the whole protocol, seconds.
    pub wall_s: f64,
    /// Worker threads used.
    pub threads: usize,
    /// Seconds over all trials: simulated in the world, real on a cell (the field keeps its name).
    pub simulated_s: f64,
}

/// The whole experiment, as `report.json` holds it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExperimentReport {
    /// [`REPORT_FORMAT`].
    pub format: &'static str,
    /// The experiment seed.
    pub seed: u64,
    /// Trials per location and mode.
    pub trials: u32,
    /// What ran the trials: `world` (virtual time) or a real-time runner's name.
    pub runner: String,
    /// Per location, in the order asked for.
    pub locations: Vec<LocationReport>,
    /// The pairwise exact rank-sum tests.
    pub tests: Tests,
    /// The full base configuration of every trial (the runner's; for the world, `WorldConfig`
    /// with `seed` and `preset` set per trial).
    pub config: serde_json::Value,
    /// Wall-clock facts (not serialised).
    #[serde(skip)]
    pub timing: Timing,
}

/// Progress across trials, for a progress bar.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Trials finished so far.
    pub done: u32,
    /// Trials in the whole protocol.
    pub total: u32,
    /// The trial that just finished.
    pub location: Preset,
    /// Its mode.
    pub mode: TrialMode,
    /// Its number.
    pub trial: u32,
}

/// Why the experiment could not run or be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ExperimentError {
    /// `trials` is 0 or above [`TRIALS_MAX`].
    #[error("experiment: `trials` = {trials} is outside 1..={max}")]
    Trials {
        /// The value.
        trials: u32,
        /// [`TRIALS_MAX`].
        max: u32,
    },
    /// No locations.
    #[error("experiment: `locations` is empty")]
    NoLocations,
    /// A location is listed twice.
    #[error("experiment: location `{location}` is listed twice")]
    DuplicateLocation {
        /// The location.
        location: Preset,
    },
    /// A location name could not be parsed.
    #[error(
        "experiment: location {value:?} is not one of none, 3, 6, 9, 12, 15 (or nodule-3 … nodule-15)"
    )]
    LocationName {
        /// The rejected text.
        value: String,
    },
    /// The base world describes its own phantom, which would override every location.
    #[error(
        "experiment: the base world sets `phantom`; the experiment sets the phantom per location (leave it unset)"
    )]
    PhantomOverride,
    /// A trial's world could not be built.
    #[error("experiment: {location} {mode} trial {trial}: {error}")]
    World {
        /// Where.
        location: Preset,
        /// Which mode.
        mode: &'static str,
        /// Which trial.
        trial: u32,
        /// The world's error.
        error: WorldError,
    },
    /// A runner-specific failure (a real-time runner's connection, say).
    #[error("experiment: {location} {mode} trial {trial}: {message}")]
    Runner {
        /// Where.
        location: Preset,
        /// Which mode.
        mode: &'static str,
        /// Which trial.
        trial: u32,
        /// What went wrong.
        message: String,
    },
    /// The cell could not be set up for the protocol (a location without a site, a bad site).
    #[error("experiment: {message}")]
    Cell {
        /// What is wrong (names the config field).
        message: String,
    },
    /// Ctrl-C during a trial on a cell: the probe was retracted; the protocol stopped there.
    #[error(
        "experiment: interrupted during {location} {mode} trial {trial}: the probe was retracted; the recordings of the trials run so far are in {recordings}; no report was written"
    )]
    Interrupted {
        /// Where.
        location: Preset,
        /// Which mode.
        mode: &'static str,
        /// Which trial.
        trial: u32,
        /// Where the trial recordings are.
        recordings: std::path::PathBuf,
    },
    /// The caller asked to stop ([`run_in_current_pool`]'s `stop`) before every trial ran.
    #[error("experiment: stopped before every trial ran")]
    Stopped,
    /// No static trial of a location gave a stiffness, so it has no threshold.
    #[error(
        "experiment: no static trial at `{location}` gave a stiffness (endings: {endings}); it has no threshold"
    )]
    NoStaticStiffness {
        /// The location.
        location: Preset,
        /// The static trials' end reasons.
        endings: String,
    },
    /// The thread pool could not be built.
    #[error("experiment: thread pool: {message}")]
    ThreadPool {
        /// rayon's message.
        message: String,
    },
    /// A file could not be written.
    #[error("experiment: {path}: {source}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The report could not be serialised.
    #[error("experiment: report.json: {message}")]
    Json {
        /// serde_json's message.
        message: String,
    },
    /// A figure could not be drawn.
    #[error("experiment: {0}")]
    Figure(#[from] crate::analysis::figures::FigureError),
}

/// Parses a location list such as `none,3,6,9,12,15` (a bare number `n` means `nodule-n`; full
/// preset names are accepted too). Rejects empty lists and duplicates.
pub fn parse_locations(text: &str) -> Result<Vec<Preset>, ExperimentError> {
    let mut out: Vec<Preset> = Vec::new();
    for token in text.split(',').map(str::trim).filter(|t| !t.is_empty()) {
        let name = if token.bytes().all(|b| b.is_ascii_digit()) {
            format!("nodule-{token}")
        } else {
            token.to_owned()
        };
        let preset: Preset = name.parse().map_err(|_| ExperimentError::LocationName {
            value: token.to_owned(),
        })?;
        if out.contains(&preset) {
            return Err(ExperimentError::DuplicateLocation { location: preset });
        }
        out.push(preset);
    }
    if out.is_empty() {
        return Err(ExperimentError::NoLocations);
    }
    Ok(out)
}

/// One SplitMix64 output for state `x`.
fn splitmix64(x: u64) -> u64 {
    mock_hw::seed::SplitMix64::new(x).next_u64()
}

/// The seed of one trial: SplitMix64 over the experiment seed, the location (its place in
/// [`Preset::ALL`], so that a subset of locations keeps its seeds), the trial number and the mode.
pub fn trial_seed(experiment_seed: u64, location: Preset, trial: u32, mode: TrialMode) -> u64 {
    let location_id = Preset::ALL
        .iter()
        .position(|p| *p == location)
        .map_or(u64::MAX, |i| i as u64);
    let mode_id = match mode {
        TrialMode::Static => 1,
        TrialMode::Autonomous => 2,
    };
    let a = splitmix64(experiment_seed ^ 0x7061_6c70_6174_6531); // "palpate1"
    let b = splitmix64(a ^ location_id);
    splitmix64(b ^ ((u64::from(trial) << 2) | mode_id))
}

fn validate(options: &ExperimentOptions) -> Result<(), ExperimentError> {
    if options.trials == 0 || options.trials > TRIALS_MAX {
        return Err(ExperimentError::Trials {
            trials: options.trials,
            max: TRIALS_MAX,
        });
    }
    if options.locations.is_empty() {
        return Err(ExperimentError::NoLocations);
    }
    for (i, l) in options.locations.iter().enumerate() {
        if options.locations.iter().take(i).any(|p| p == l) {
            return Err(ExperimentError::DuplicateLocation { location: *l });
        }
    }
    Ok(())
}

/// Runs the protocol in the virtual-time world ([`WorldTrialRunner`] on `options.world`),
/// calling `progress` after every trial (from worker threads, in completion order).
pub fn run(
    options: &ExperimentOptions,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<ExperimentReport, ExperimentError> {
    let runner = WorldTrialRunner::new(options.world.clone())?;
    run_with(options, &runner, progress)
}

/// Runs the protocol with any trial runner. `options.world` is ignored here (the runner has its
/// own configuration).
pub fn run_with(
    options: &ExperimentOptions,
    runner: &dyn TrialRunner,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<ExperimentReport, ExperimentError> {
    validate(options)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(if runner.concurrent() {
            options.threads.unwrap_or(0)
        } else {
            1
        })
        .build()
        .map_err(|e| ExperimentError::ThreadPool {
            message: e.to_string(),
        })?;
    pool.install(|| protocol(options, runner, progress, &|| false))
}

/// Runs the protocol on the caller's rayon pool (`options.threads` is ignored), so that many
/// protocols share one pool ([`crate::analysis::sweep`]). Before each trial it asks `stop`; once
/// that is true no further trial starts and the protocol ends with [`ExperimentError::Stopped`].
/// A concurrent runner only ([`TrialRunner::concurrent`]): the trials run in parallel.
pub fn run_in_current_pool(
    options: &ExperimentOptions,
    runner: &dyn TrialRunner,
    progress: &(dyn Fn(Progress) + Sync),
    stop: &(dyn Fn() -> bool + Sync),
) -> Result<ExperimentReport, ExperimentError> {
    validate(options)?;
    protocol(options, runner, progress, stop)
}

/// The protocol, on the current rayon pool.
fn protocol(
    options: &ExperimentOptions,
    runner: &dyn TrialRunner,
    progress: &(dyn Fn(Progress) + Sync),
    stop: &(dyn Fn() -> bool + Sync),
) -> Result<ExperimentReport, ExperimentError> {
    let started = std::time::Instant::now();
    let threads = rayon::current_num_threads();
    let per_mode = options
        .trials
        .saturating_mul(options.locations.len() as u32);
    let total = per_mode.saturating_mul(2);
    let done = AtomicU32::new(0);
    let execute = |specs: &[TrialSpec]| -> Result<Vec<TrialResult>, ExperimentError> {
        let one = |spec: &TrialSpec| {
            if stop() {
                return Err(ExperimentError::Stopped);
            }
            let result = runner.run_trial(spec);
            progress(Progress {
                done: done.fetch_add(1, Ordering::Relaxed) + 1,
                total,
                location: spec.location,
                mode: spec.mode,
                trial: spec.trial,
            });
            result
        };
        // An indexed parallel iterator collects in input order: the order never depends on which
        // thread finished first.
        let results: Vec<Result<TrialResult, ExperimentError>> =
            specs.par_iter().map(one).collect();
        results.into_iter().collect()
    };

    let static_specs: Vec<TrialSpec> = options
        .locations
        .iter()
        .flat_map(|&location| {
            (0..options.trials).map(move |trial| TrialSpec {
                location,
                trial,
                mode: TrialMode::Static,
                seed: trial_seed(options.seed, location, trial, TrialMode::Static),
                threshold_kpa: None,
                surface_z_mm: None,
            })
        })
        .collect();
    let static_results = execute(&static_specs)?;
    let per_location = options.trials as usize;
    let mut thresholds = Vec::with_capacity(options.locations.len());
    let mut surfaces = Vec::with_capacity(options.locations.len());
    for (location, chunk) in options
        .locations
        .iter()
        .zip(static_results.chunks(per_location))
    {
        let values: Vec<f64> = chunk
            .iter()
            .filter_map(|r| r.static_stiffness_kpa)
            .collect();
        if values.is_empty() {
            let endings: Vec<String> = chunk
                .iter()
                .map(|r| r.end_reason.clone().unwrap_or_else(|| "cut off".into()))
                .collect();
            return Err(ExperimentError::NoStaticStiffness {
                location: *location,
                endings: endings.join(", "),
            });
        }
        thresholds.push(mean(&values));
        // The static trials' surface estimates, carried like the threshold (only static trials that
        // completed give a threshold, so only theirs are averaged).
        let estimates: Vec<f64> = chunk
            .iter()
            .filter(|r| r.static_stiffness_kpa.is_some())
            .filter_map(|r| r.surface_z_mm)
            .collect();
        surfaces.push((!estimates.is_empty()).then(|| mean(&estimates)));
    }

    let autonomous_specs: Vec<TrialSpec> = options
        .locations
        .iter()
        .zip(thresholds.iter().zip(&surfaces))
        .flat_map(|(&location, (&threshold, &surface_z_mm))| {
            (0..options.trials).map(move |trial| TrialSpec {
                location,
                trial,
                mode: TrialMode::Autonomous,
                seed: trial_seed(options.seed, location, trial, TrialMode::Autonomous),
                threshold_kpa: Some(threshold),
                surface_z_mm,
            })
        })
        .collect();
    let mut autonomous_results = execute(&autonomous_specs)?;
    for (chunk, &threshold) in autonomous_results.chunks_mut(per_location).zip(&thresholds) {
        for r in chunk {
            if let Some(w) = r.window {
                r.difference_to_static_kpa = Some(w.mean_kpa - threshold);
                r.relative_to_static = (threshold != 0.0).then(|| w.mean_kpa / threshold);
            }
        }
    }

    let simulated_s = static_results
        .iter()
        .chain(&autonomous_results)
        .map(|r| r.duration_s)
        .sum();
    let locations: Vec<LocationReport> = options
        .locations
        .iter()
        .zip(&thresholds)
        .zip(
            static_results
                .chunks(per_location)
                .zip(autonomous_results.chunks(per_location)),
        )
        .map(|((&location, &threshold_kpa), (st, au))| {
            let static_values: Vec<f64> =
                st.iter().filter_map(|r| r.static_stiffness_kpa).collect();
            LocationReport {
                location,
                nodule_diameter_mm: location.nodule_diameter_mm(),
                static_stiffness_kpa: st.iter().map(|r| r.static_stiffness_kpa).collect(),
                threshold_kpa,
                static_sd_kpa: sample_variance(&static_values).map(f64::sqrt),
                summary: LocationSummary::of(au),
                static_trials: st.to_vec(),
                autonomous_trials: au.to_vec(),
            }
        })
        .collect();
    let tests = Tests::between(&locations);
    Ok(ExperimentReport {
        format: REPORT_FORMAT,
        seed: options.seed,
        trials: options.trials,
        runner: runner.name().to_owned(),
        locations,
        tests,
        config: runner.config_json(),
        timing: Timing {
            wall_s: started.elapsed().as_secs_f64(),
            threads,
            simulated_s,
        },
    })
}

impl ExperimentReport {
    /// `report.json`'s text (pretty-printed; stable field names, see `docs/experiment.md`).
    pub fn to_json(&self) -> Result<String, ExperimentError> {
        serde_json::to_string_pretty(self).map_err(|e| ExperimentError::Json {
            message: e.to_string(),
        })
    }
}
