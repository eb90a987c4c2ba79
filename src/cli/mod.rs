//! The `palpate` command-line tool: `demo`, `mock`, `run`, `check`, `experiment`, `fit-ar`,
//! `faults`. Usage and exit codes: `docs/cli.md`.

mod experiment;
mod faults;
pub mod report;

use std::io::{IsTerminal, Write};
use std::net::{IpAddr, SocketAddr};
use std::path::{Path, PathBuf};
use std::time::Duration;

use clap::{Parser, Subcommand, ValueEnum};
use controller::{EndReason, Mode, Phase};
use mock_hw::phantom::Preset;
use serde::Serialize;

use crate::host::session::SessionOutcome;
use crate::rt::cellconfig::CellConfig;
use crate::rt::embedded::{EmulatorAddrs, EmulatorFaults, EmulatorOptions, Emulators};
use crate::rt::recording::{Recorder, RecorderOptions};
use crate::rt::runner::{Connection, ProbeReport, Progress, TrialResult};
use report::{Collector, Tee, TrialSummary};

/// Exit codes (documented in `docs/cli.md`).
pub mod exit {
    /// Success.
    pub const OK: i32 = 0;
    /// A runtime error: a file could not be written, a port could not be bound.
    pub const ERROR: i32 = 1;
    /// Bad usage or an invalid configuration (clap's own usage errors also exit 2).
    pub const USAGE: i32 = 2;
    /// A safety abort: the safety monitor latched on a limit (depth, floor, envelope, step, force,
    /// iteration overrun), or the controller ended on one (force limit, depth limit, floor).
    pub const SAFETY: i32 = 3;
    /// A device fault: a device unreachable, a robot fault, rejection or timeout, a sensor fault or
    /// a stale sensor or robot (also when the safety monitor's watchdog caught it).
    pub const DEVICE: i32 = 4;
    /// The trial ended without a result: contact not found, no static stiffness to use as the
    /// threshold.
    pub const NO_RESULT: i32 = 5;
    /// `palpate faults`: a safety property did not hold in a scenario (a command below the floor
    /// or too deep, the robot below the floor, a trial that did not end, no final retract).
    pub const VIOLATION: i32 = 6;
    /// `palpate replay`: the replayed commands differ from the recorded ones.
    pub const REPLAY_MISMATCH: i32 = 7;
    /// Interrupted by Ctrl-C (SIGINT); the probe was retracted.
    pub const INTERRUPTED: i32 = 130;
}

/// Hardware-in-the-loop harness for autonomous robotic palpation of soft tissue.
#[derive(Debug, Parser)]
#[command(name = "palpate", version, about, long_about = None)]
pub struct Cli {
    /// Print a machine-readable JSON summary on stdout (and no progress display).
    #[arg(long, global = true)]
    pub json: bool,
    /// Run the async runtime's threads at Linux SCHED_FIFO priority N (1-99; also
    /// PALPATE_RT_PRIORITY): the real-time runner then wakes on time on a loaded machine. Needs
    /// CAP_SYS_NICE or an rtprio limit; without it, a warning and normal priority.
    #[arg(long, global = true, value_name = "N", value_parser = clap::value_parser!(u8).range(1..=99))]
    pub rt_priority: Option<u8>,
    /// The command.
    #[command(subcommand)]
    pub command: Command,
}

/// Which trials to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RunMode {
    /// A static indentation to 5 mm.
    Static,
    /// An autonomous palpation (needs `--threshold-kpa` unless run after a static one).
    Autonomous,
    /// A static indentation, then an autonomous palpation with the static stiffness as threshold.
    Both,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Static indentation then autonomous palpation on both emulators, in-process, on loopback.
    Demo {
        /// The phantom location (none, nodule-3, nodule-6, nodule-9, nodule-12, nodule-15).
        #[arg(long, default_value = "nodule-12")]
        phantom: Preset,
        /// Output directory for recordings and figures.
        #[arg(long, default_value = "palpate-out")]
        out: PathBuf,
        /// Seed of the emulators' noise (and of the virtual world).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Run in the seeded virtual-time world instead of real time (finishes in seconds).
        #[arg(long = "virtual")]
        virtual_time: bool,
        /// Serve a live Foxglove view on this loopback address while running.
        #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
        live: Option<SocketAddr>,
        /// Cap the autonomous trial's duration, seconds (default: the cell's 75 s).
        #[arg(long, value_name = "S")]
        max_trial_s: Option<f64>,
        /// Post-threshold window, seconds (default: the paper's 30 s).
        #[arg(long, value_name = "S")]
        window_s: Option<f64>,
    },
    /// Serve both emulators until Ctrl-C.
    Mock {
        /// The phantom location.
        #[arg(long, default_value = "nodule-12")]
        phantom: Preset,
        /// Fanuc motion server address.
        #[arg(long, value_name = "ADDR", default_value = "127.0.0.1:11000")]
        fanuc: SocketAddr,
        /// Fanuc state server address.
        #[arg(long, value_name = "ADDR", default_value = "127.0.0.1:11002")]
        fanuc_state: SocketAddr,
        /// Net F/T RDT address (UDP).
        #[arg(long, value_name = "ADDR", default_value = "127.0.0.1:49152")]
        netft: SocketAddr,
        /// Net F/T command port address (TCP).
        #[arg(long, value_name = "ADDR", default_value = "127.0.0.1:49151")]
        netft_tcp: SocketAddr,
        /// Net F/T web server address (HTTP).
        #[arg(long, value_name = "ADDR", default_value = "127.0.0.1:80")]
        netft_http: SocketAddr,
        /// Serve the robot on a pseudo-terminal (serial line) as well.
        #[arg(long)]
        serial: bool,
        /// TOML file of fault knobs: `[robot]` (mock_hw::robot::FaultKnobs), `[netft]`
        /// (mock_hw::netft::FaultOptions).
        #[arg(long, value_name = "FILE")]
        faults: Option<PathBuf>,
        /// Allow binding addresses other than loopback.
        #[arg(long)]
        allow_remote: bool,
        /// Seed of the emulators' noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Run trials against the cell in a config file (a real cell or `palpate mock`).
    Run {
        /// The cell configuration (TOML; see docs/cell.example.toml).
        #[arg(long, value_name = "FILE")]
        config: PathBuf,
        /// Which trials.
        #[arg(long, value_enum, default_value = "both")]
        mode: RunMode,
        /// Actually move the robot. Without it: connect, check status, read the calibration, print
        /// the plan and the envelope, and move nothing.
        #[arg(long)]
        arm: bool,
        /// Threshold for `--mode autonomous`, kPa.
        #[arg(long, value_name = "KPA")]
        threshold_kpa: Option<f64>,
        /// Output directory (default: the config's `recording.out_dir`).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Serve a live Foxglove view on this loopback address while running.
        #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
        live: Option<SocketAddr>,
    },
    /// Validate a config, check connectivity, print diagnostics.
    Check {
        /// The cell configuration.
        #[arg(long, value_name = "FILE")]
        config: PathBuf,
    },
    /// The paper's experiment: static then autonomous trials at each location, rank-sum tests,
    /// Figs. 6-8 (docs/experiment.md).
    Experiment {
        /// Run in the seeded virtual-time world (the default).
        #[arg(long, conflicts_with = "config")]
        world: bool,
        /// Run against the cell in this config (a real cell or `palpate mock`), in real time.
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// Static and autonomous trials per location.
        #[arg(long, default_value_t = 5)]
        trials: u32,
        /// Locations: `none` and nodule diameters (`3` = nodule-3), comma-separated.
        #[arg(long, value_name = "LIST", default_value = "none,3,6,9,12,15")]
        locations: String,
        /// The experiment seed (every trial's seed is derived from it; also `PALPATE_SEED`).
        #[arg(long)]
        seed: Option<u64>,
        /// Output directory: report.md, report.json, fig6/7a/7b/8.svg.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Worker threads (default: one per core; the report does not depend on it).
        #[arg(long, value_name = "N")]
        threads: Option<usize>,
        /// Post-threshold window, seconds (default: the paper's 30 s).
        #[arg(long, value_name = "S")]
        window_s: Option<f64>,
        /// Cap on each trial's duration, seconds (default: the controller's).
        #[arg(long, value_name = "S")]
        max_trial_s: Option<f64>,
        /// Static indentation settle time, milliseconds (default: the paper's 1000 ms).
        #[arg(long, value_name = "MS")]
        settle_ms: Option<f64>,
    },
    /// Fit AR(n) coefficients to a force recording (CSV or MCAP) and print them as config TOML.
    FitAr {
        /// The recording: a CSV with a header row, or one of palpate's MCAP files.
        file: PathBuf,
        /// The AR order n.
        #[arg(long, default_value_t = 2)]
        order: usize,
        /// The column: `fz` (the normal force), a CSV header, a field name or `TOPIC:FIELD`.
        #[arg(long, default_value = "fz")]
        column: String,
        /// `ls` (least squares, default) or `yw` (Yule-Walker).
        #[arg(long, default_value = "ls")]
        method: crate::analysis::fitar::FitMethod,
    },
    /// Runs a recorded real-time trial again offline (the recorded sensor and robot traffic into
    /// the same session, glue and links) and checks its commands match the recording, byte for
    /// byte; exit 7 if they differ.
    Replay {
        /// A trial's MCAP file from `palpate run`, `demo` or `experiment --config`.
        file: PathBuf,
    },
    /// The fault campaign in the virtual-time world: every fault class x N seeds, static and
    /// autonomous; exit 6 on any safety violation.
    Faults {
        /// Seeds per fault class (each gives a static and an autonomous scenario).
        #[arg(long, default_value_t = 20)]
        seeds: u32,
        /// Run only the scenarios with index % N == K - 1 (array jobs; see docs/faults.md).
        #[arg(long, value_name = "K/N", default_value = "1/1")]
        shard: crate::sim::campaign::Shard,
        /// The campaign seed (every scenario's seed is derived from it).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Only these classes (comma-separated names, e.g. `estop,loss-50`; default: all).
        #[arg(long, value_name = "LIST", value_delimiter = ',')]
        class: Vec<String>,
        /// Worker threads (default: one per core; the results do not depend on it).
        #[arg(long, value_name = "N")]
        threads: Option<usize>,
        /// Output directory for the JSON report.
        #[arg(long, value_name = "DIR", default_value = "palpate-faults")]
        out: PathBuf,
        /// Run nothing: merge these shard reports (`faults-K-of-N.json`, every K of one campaign)
        /// into DIR/faults.json, print the table, exit 6 on any violation.
        #[arg(long, value_name = "FILE", num_args = 1.., conflicts_with_all = ["seeds", "shard", "seed", "class", "threads"])]
        merge: Vec<PathBuf>,
    },
}

/// Parses the arguments, runs, and returns the process exit code.
pub fn main() -> i32 {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() {
                exit::USAGE
            } else {
                exit::OK
            };
        }
    };
    init_tracing();
    let priority = match cli.rt_priority {
        Some(p) => Some(p),
        None => match std::env::var("PALPATE_RT_PRIORITY") {
            Err(_) => None,
            Ok(text) => match text.trim().parse::<u8>() {
                Ok(p) if (1..=99).contains(&p) => Some(p),
                _ => {
                    eprintln!("palpate: PALPATE_RT_PRIORITY={text:?}: expected 1 to 99");
                    return exit::USAGE;
                }
            },
        },
    };
    let runtime = match crate::rt::realtime::runtime(2, priority) {
        Ok((r, refused)) => {
            if let Some(e) = refused {
                eprintln!("palpate: warning: {e}");
            }
            r
        }
        Err(e) => {
            eprintln!("palpate: cannot start the async runtime: {e}");
            return exit::ERROR;
        }
    };
    runtime.block_on(dispatch(cli))
}

fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
        tracing_subscriber::EnvFilter::new("warn,adapters=error,mock_hw=error")
    });
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .try_init();
}

async fn dispatch(cli: Cli) -> i32 {
    let json = cli.json;
    match cli.command {
        Command::Demo {
            phantom,
            out,
            seed,
            virtual_time,
            live,
            max_trial_s,
            window_s,
        } => {
            let opts = DemoOptions {
                phantom,
                out,
                seed,
                live,
                max_trial_s,
                window_s,
                json,
            };
            if virtual_time {
                demo_virtual(opts)
            } else {
                demo_real(opts).await
            }
        }
        Command::Mock {
            phantom,
            fanuc,
            fanuc_state,
            netft,
            netft_tcp,
            netft_http,
            serial,
            faults,
            allow_remote,
            seed,
        } => {
            let addrs = EmulatorAddrs {
                fanuc_motion: fanuc,
                fanuc_state,
                netft_rdt: netft,
                netft_tcp,
                netft_http,
            };
            mock(phantom, addrs, serial, faults, allow_remote, seed).await
        }
        Command::Run {
            config,
            mode,
            arm,
            threshold_kpa,
            out,
            live,
        } => run(&config, mode, arm, threshold_kpa, out, live, json).await,
        Command::Check { config } => check(&config, json).await,
        Command::Experiment {
            world: _,
            config,
            trials,
            locations,
            seed,
            out,
            threads,
            window_s,
            max_trial_s,
            settle_ms,
        } => {
            let seed = match seed {
                Some(s) => s,
                None => match crate::sim::world::seed_from_env(1) {
                    Ok(s) => s,
                    Err(e) => {
                        eprintln!("palpate: {e}");
                        return exit::USAGE;
                    }
                },
            };
            experiment::experiment(
                &experiment::ExperimentArgs {
                    config,
                    trials,
                    locations,
                    seed,
                    out,
                    threads,
                    window_s,
                    max_trial_s,
                    settle_ms,
                },
                json,
            )
        }
        Command::FitAr {
            file,
            order,
            column,
            method,
        } => experiment::fit_ar(&file, order, &column, method, json),
        Command::Replay { file } => replay(&file, json),
        Command::Faults {
            seeds,
            shard,
            seed,
            class,
            threads,
            out,
            merge,
        } => {
            if merge.is_empty() {
                faults::faults(
                    &faults::FaultsArgs {
                        seeds,
                        shard,
                        seed,
                        classes: class,
                        threads,
                        out,
                    },
                    json,
                )
            } else {
                faults::merge(&merge, &out, json)
            }
        }
    }
}

struct DemoOptions {
    phantom: Preset,
    out: PathBuf,
    seed: u64,
    live: Option<SocketAddr>,
    max_trial_s: Option<f64>,
    window_s: Option<f64>,
    json: bool,
}

fn load_config(path: &Path) -> Result<CellConfig, i32> {
    CellConfig::load(path).map_err(|e| {
        eprintln!("palpate: config: {e}");
        exit::USAGE
    })
}

fn check_live(live: Option<SocketAddr>) -> Result<(), i32> {
    if let Some(addr) = live
        && !addr.ip().is_loopback()
    {
        eprintln!("palpate: --live {addr}: the live view serves loopback addresses only");
        return Err(exit::USAGE);
    }
    Ok(())
}

/// A spinner with phase and elapsed time, on a TTY only and never with `--json`.
struct Spinner {
    bar: Option<indicatif::ProgressBar>,
}

impl Spinner {
    fn new(json: bool) -> Self {
        let bar = (!json && std::io::stderr().is_terminal()).then(|| {
            let bar = indicatif::ProgressBar::new_spinner();
            if let Ok(style) =
                indicatif::ProgressStyle::with_template("{spinner} [{elapsed_precise}] {msg}")
            {
                bar.set_style(style);
            }
            bar.enable_steady_tick(Duration::from_millis(120));
            bar
        });
        Self { bar }
    }

    fn message(&self, msg: String) {
        if let Some(b) = &self.bar {
            b.set_message(msg);
        }
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

impl Progress for Spinner {
    fn phase(&mut self, mode: Mode, phase: Phase, elapsed: Duration) {
        let mode = match mode {
            Mode::Static => "static",
            _ => "autonomous",
        };
        self.message(format!(
            "{mode}: {phase:?} (trial {:.1} s)",
            elapsed.as_secs_f64()
        ));
    }
}

/// The JSON summary printed with `--json`.
#[derive(Debug, Serialize)]
struct JsonSummary<'a> {
    command: &'static str,
    seed: Option<u64>,
    phantom: Option<&'static str>,
    clock: &'static str,
    /// Total duration over all trials, seconds (simulated or real, see `clock`).
    duration_s: f64,
    /// The last trial's outcome name.
    outcome: String,
    /// The last trial's outcome in words.
    reason: String,
    trials: &'a [TrialSummary],
    out_dir: Option<&'a Path>,
    exit_code: i32,
}

fn exit_code_for(outcome: Option<&SessionOutcome>, interrupted: bool) -> i32 {
    if interrupted {
        return exit::INTERRUPTED;
    }
    let Some(o) = outcome else {
        return exit::DEVICE;
    };
    match &o.safety_violation {
        // A stale or faulty device seen by the monitor's watchdogs is a device fault.
        Some(
            crate::host::safety::Violation::SensorStale { .. }
            | crate::host::safety::Violation::RobotStale { .. }
            | crate::host::safety::Violation::SensorFault,
        ) => return exit::DEVICE,
        Some(_) => return exit::SAFETY,
        None => {}
    }
    match &o.outcome.reason {
        EndReason::Completed | EndReason::StaticComplete | EndReason::MaxDuration => exit::OK,
        EndReason::ForceLimit { .. }
        | EndReason::DepthLimit { .. }
        | EndReason::FloorReached { .. } => exit::SAFETY,
        EndReason::ContactNotFound { .. } => exit::NO_RESULT,
        _ => exit::DEVICE,
    }
}

#[allow(
    clippy::too_many_arguments,
    reason = "the summary's fields, one call per command"
)]
fn finish(
    command: &'static str,
    json: bool,
    seed: Option<u64>,
    phantom: Option<Preset>,
    clock: &'static str,
    trials: &[TrialSummary],
    out_dir: Option<&Path>,
    code: i32,
) -> i32 {
    let last = trials.last();
    if json {
        let summary = JsonSummary {
            command,
            seed,
            phantom: phantom.map(Preset::name),
            clock,
            duration_s: trials.iter().map(|t| t.duration_s).sum(),
            outcome: last.map_or_else(|| "none".into(), |t| t.outcome.clone()),
            reason: last.map_or_else(String::new, |t| t.reason.clone()),
            trials,
            out_dir,
            exit_code: code,
        };
        match serde_json::to_string_pretty(&summary) {
            Ok(text) => println!("{text}"),
            Err(e) => eprintln!("palpate: json: {e}"),
        }
    } else {
        print!("{}", report::table(trials));
        if let Some(dir) = out_dir {
            println!("recordings and figures: {}", dir.display());
        }
        match code {
            exit::OK => {}
            exit::INTERRUPTED => eprintln!(
                "palpate: interrupted: the probe was retracted and the files closed (exit {code})"
            ),
            exit::SAFETY => eprintln!("palpate: safety abort (exit {code}): see the faults above"),
            exit::DEVICE => eprintln!("palpate: device fault (exit {code}): see the faults above"),
            exit::NO_RESULT => eprintln!("palpate: no result (exit {code})"),
            _ => {}
        }
    }
    let _ = std::io::stdout().flush();
    code
}

fn replay(file: &Path, json: bool) -> i32 {
    match crate::rt::replay::replay_file(file) {
        Ok(report) => {
            if json {
                match serde_json::to_string_pretty(&report) {
                    Ok(text) => println!("{text}"),
                    Err(e) => {
                        eprintln!("palpate replay: {e}");
                        return exit::ERROR;
                    }
                }
            } else {
                println!("{report}");
            }
            if report.matches {
                exit::OK
            } else {
                exit::REPLAY_MISMATCH
            }
        }
        Err(e) => {
            eprintln!("palpate: {e}");
            match e {
                crate::rt::replay::ReplayError::Io { .. } => exit::ERROR,
                _ => exit::USAGE,
            }
        }
    }
}

/// Runs one trial on a connection with a recording and figures.
#[allow(
    clippy::too_many_arguments,
    reason = "one call site per command; a struct adds nothing"
)]
async fn recorded_trial(
    conn: &mut Connection,
    cell: &CellConfig,
    mode: Mode,
    name: &str,
    out: &Path,
    live: Option<SocketAddr>,
    spinner: &mut Spinner,
) -> Result<(TrialResult, TrialSummary), i32> {
    let options = RecorderOptions::real_time(conn.now(), live, cell.recording.raw_bytes);
    let mut recorder = Recorder::create(out, name, options).map_err(|e| {
        eprintln!("palpate: {e}");
        exit::ERROR
    })?;
    let mut collector = Collector::default();
    let result = {
        let mut tee = Tee {
            a: &mut recorder,
            b: &mut collector,
        };
        conn.run_trial(&cell.session, mode, &mut tee, spinner).await
    };
    let result = match result {
        Ok(r) => r,
        Err(e) => {
            let _ = recorder.finish();
            eprintln!("palpate: {e}");
            return Err(if e.is_device_fault() {
                exit::DEVICE
            } else {
                exit::USAGE
            });
        }
    };
    let mut summary = TrialSummary::new(
        mode,
        result.outcome.as_ref(),
        result.duration_s,
        "real",
        result.interrupted,
    );
    summary.faults = result.faults.clone();
    summary.latency_p50_us = result.stats.latency_us(50.0);
    summary.latency_p99_us = result.stats.latency_us(99.0);
    summary.jitter_p99_ms = result
        .stats
        .jitter_ms(99.0, cell.session.controller.autonomous.iteration_ms);
    match recorder.finish() {
        Ok(files) => {
            summary.files.push(files.mcap);
            summary.files.push(files.csv);
        }
        Err(e) => {
            eprintln!("palpate: {e}");
            return Err(exit::ERROR);
        }
    }
    let threshold = match mode {
        Mode::Autonomous { threshold_kpa } => Some(threshold_kpa),
        _ => None,
    };
    match collector.write_figures(out, name, threshold) {
        Ok(paths) => summary.files.extend(paths),
        Err(e) => eprintln!("palpate: figures: {e}"),
    }
    Ok((result, summary))
}

/// Runs the plan (static, autonomous or both) on a connection; returns the summaries and the code.
#[allow(
    clippy::too_many_arguments,
    reason = "one call per command; a struct adds nothing"
)]
async fn run_plan(
    conn: &mut Connection,
    cell: &CellConfig,
    autonomous_cell: &CellConfig,
    plan: RunMode,
    threshold_kpa: Option<f64>,
    out: &Path,
    live: Option<SocketAddr>,
    json: bool,
) -> (Vec<TrialSummary>, i32) {
    let mut spinner = Spinner::new(json);
    let mut trials = Vec::new();
    let mut threshold = threshold_kpa;
    let mut code = exit::OK;
    if matches!(plan, RunMode::Static | RunMode::Both) {
        spinner.message("static: starting".into());
        match recorded_trial(conn, cell, Mode::Static, "static", out, live, &mut spinner).await {
            Ok((result, summary)) => {
                code = exit_code_for(result.outcome.as_ref(), result.interrupted);
                threshold = result
                    .outcome
                    .as_ref()
                    .and_then(|o| o.outcome.summary.threshold_kpa);
                trials.push(summary);
            }
            Err(c) => code = c,
        }
        if code == exit::OK && plan == RunMode::Both && threshold.is_none() {
            eprintln!(
                "palpate: the static trial gave no stiffness: no threshold for the autonomous trial"
            );
            code = exit::NO_RESULT;
        }
    }
    if code == exit::OK && matches!(plan, RunMode::Autonomous | RunMode::Both) {
        if let Some(threshold_kpa) = threshold {
            spinner.message("autonomous: starting".into());
            let mode = Mode::Autonomous { threshold_kpa };
            match recorded_trial(
                conn,
                autonomous_cell,
                mode,
                "autonomous",
                out,
                live,
                &mut spinner,
            )
            .await
            {
                Ok((result, summary)) => {
                    code = exit_code_for(result.outcome.as_ref(), result.interrupted);
                    trials.push(summary);
                }
                Err(c) => code = c,
            }
        } else {
            eprintln!("palpate: --mode autonomous needs --threshold-kpa");
            code = exit::USAGE;
        }
    }
    spinner.finish();
    (trials, code)
}

async fn demo_real(opts: DemoOptions) -> i32 {
    if let Err(c) = check_live(opts.live) {
        return c;
    }
    let mut cell = CellConfig::default();
    cell.session.controller.ar.seed = opts.seed;
    let mut autonomous_cell = cell.clone();
    if let Some(s) = opts.max_trial_s {
        autonomous_cell.session.controller.limits.max_trial_s = s;
    }
    if let Some(s) = opts.window_s {
        autonomous_cell
            .session
            .controller
            .autonomous
            .post_threshold_window_s = s;
    }
    if let Err(e) = autonomous_cell.validate() {
        eprintln!("palpate: {e}");
        return exit::USAGE;
    }
    let emulators = match Emulators::spawn(EmulatorOptions::for_cell(
        &cell,
        opts.phantom,
        opts.seed,
        EmulatorAddrs::ephemeral(),
    ))
    .await
    {
        Ok(e) => e,
        Err(e) => {
            eprintln!("palpate: emulators: {e}");
            return exit::ERROR;
        }
    };
    emulators.addrs().apply_to(&mut cell);
    emulators.addrs().apply_to(&mut autonomous_cell);
    if !opts.json {
        println!(
            "palpate demo: phantom {}, seed {}, real time; emulators on {} (robot) and {} (Net F/T)",
            opts.phantom,
            opts.seed,
            cell.fanuc.motion,
            emulators.addrs().netft_rdt
        );
    }
    let mut conn = match Connection::connect(&cell).await {
        Ok(c) => c,
        Err(e) => {
            eprintln!("palpate: {e}");
            emulators.shutdown().await;
            return exit::DEVICE;
        }
    };
    let (trials, code) = run_plan(
        &mut conn,
        &cell,
        &autonomous_cell,
        RunMode::Both,
        None,
        &opts.out,
        opts.live,
        opts.json,
    )
    .await;
    conn.close(&mut crate::host::trace::NullSink).await;
    emulators.shutdown().await;
    finish(
        "demo",
        opts.json,
        Some(opts.seed),
        Some(opts.phantom),
        "real",
        &trials,
        Some(&opts.out),
        code,
    )
}

fn demo_virtual(opts: DemoOptions) -> i32 {
    use crate::sim::world::{World, WorldConfig};
    let spinner = Spinner::new(opts.json);
    let mut base = WorldConfig {
        seed: opts.seed,
        preset: opts.phantom,
        ..WorldConfig::default()
    };
    base.session.controller.ar.seed = opts.seed;
    let mut autonomous = base.clone();
    if let Some(s) = opts.max_trial_s {
        autonomous.session.controller.limits.max_trial_s = s;
    }
    if let Some(s) = opts.window_s {
        autonomous
            .session
            .controller
            .autonomous
            .post_threshold_window_s = s;
    }
    let mut trials = Vec::new();
    let mut code = exit::OK;
    let mut threshold = None;
    for (name, which) in [
        ("static", RunMode::Static),
        ("autonomous", RunMode::Autonomous),
    ] {
        let mode = match (which, threshold) {
            (RunMode::Static, _) => Mode::Static,
            (_, Some(threshold_kpa)) => Mode::Autonomous { threshold_kpa },
            (_, None) => {
                eprintln!("palpate: the static trial gave no stiffness: no threshold");
                code = exit::NO_RESULT;
                break;
            }
        };
        spinner.message(format!("{name}: simulating"));
        let config = if which == RunMode::Static {
            base.clone()
        } else {
            autonomous.clone()
        };
        let mut world = match World::new(config, mode) {
            Ok(w) => w,
            Err(e) => {
                eprintln!("palpate: {e}");
                code = exit::USAGE;
                break;
            }
        };
        let mut recorder = match Recorder::create(
            &opts.out,
            name,
            RecorderOptions {
                live: opts.live,
                raw_bytes: false,
                ..RecorderOptions::default()
            },
        ) {
            Ok(r) => r,
            Err(e) => {
                eprintln!("palpate: {e}");
                code = exit::ERROR;
                break;
            }
        };
        let mut collector = Collector::default();
        let report = {
            let mut tee = Tee {
                a: &mut recorder,
                b: &mut collector,
            };
            world.run(&mut tee)
        };
        let mut summary = TrialSummary::new(
            mode,
            report.outcome.as_ref(),
            report.sim_s,
            "simulated",
            false,
        );
        if let Some(v) = report
            .outcome
            .as_ref()
            .and_then(|o| o.safety_violation.as_ref())
        {
            summary.faults.push(format!("safety monitor: {v}"));
        }
        match recorder.finish() {
            Ok(files) => {
                summary.files.push(files.mcap);
                summary.files.push(files.csv);
            }
            Err(e) => {
                eprintln!("palpate: {e}");
                code = exit::ERROR;
            }
        }
        let figure_threshold = match mode {
            Mode::Autonomous { threshold_kpa } => Some(threshold_kpa),
            _ => None,
        };
        match collector.write_figures(&opts.out, name, figure_threshold) {
            Ok(paths) => summary.files.extend(paths),
            Err(e) => eprintln!("palpate: figures: {e}"),
        }
        let c = exit_code_for(report.outcome.as_ref(), false);
        threshold = report
            .outcome
            .as_ref()
            .and_then(|o| o.outcome.summary.threshold_kpa);
        trials.push(summary);
        if code == exit::OK {
            code = c;
        }
        if code != exit::OK {
            break;
        }
    }
    spinner.finish();
    if !opts.json {
        println!(
            "palpate demo --virtual: phantom {}, seed {} (simulated time)",
            opts.phantom, opts.seed
        );
    }
    finish(
        "demo",
        opts.json,
        Some(opts.seed),
        Some(opts.phantom),
        "simulated",
        &trials,
        Some(&opts.out),
        code,
    )
}

async fn mock(
    phantom: Preset,
    addrs: EmulatorAddrs,
    serial: bool,
    faults: Option<PathBuf>,
    allow_remote: bool,
    seed: u64,
) -> i32 {
    for (name, protocol, addr, flag) in addrs.endpoints() {
        if !addr.ip().is_loopback() && !allow_remote {
            eprintln!(
                "palpate mock: {name} {protocol} {addr} is not a loopback address; pass --allow-remote to serve it, or {flag} 127.0.0.1:PORT"
            );
            return exit::USAGE;
        }
    }
    let faults = match faults {
        None => EmulatorFaults::default(),
        Some(path) => match std::fs::read_to_string(&path) {
            Ok(text) => match toml::from_str::<EmulatorFaults>(&text) {
                Ok(f) => {
                    if let Err(e) = f.validate() {
                        eprintln!("palpate mock: {}: {e}", path.display());
                        return exit::USAGE;
                    }
                    f
                }
                Err(e) => {
                    eprintln!(
                        "palpate mock: {}: {}",
                        path.display(),
                        e.to_string().trim_end()
                    );
                    return exit::USAGE;
                }
            },
            Err(e) => {
                eprintln!("palpate mock: {}: {e}", path.display());
                return exit::USAGE;
            }
        },
    };
    let cell = CellConfig::default();
    let mut options = EmulatorOptions::for_cell(&cell, phantom, seed, addrs);
    options.faults = faults.clone();
    let emulators = match Emulators::spawn(options).await {
        Ok(e) => e,
        Err(e) => {
            eprintln!("palpate mock: {e}");
            return exit::ERROR;
        }
    };
    let mut out = std::io::stdout();
    for (name, protocol, addr, _) in emulators.addrs().endpoints() {
        let _ = writeln!(out, "{name} {protocol} {addr}");
    }
    // The serial robot is a second, independent robot emulator on a pseudo-terminal.
    let mut serial_robot = None;
    if serial {
        use tokio_serial::SerialPort;
        let robot = crate::rt::embedded::robot_config(&cell.geometry, seed);
        match mock_hw::robot::spawn_pty(robot, faults.robot.unwrap_or_default()) {
            Ok((server, mut client)) => {
                let _ = client.set_exclusive(false);
                match client.name() {
                    Some(path) => {
                        let _ = writeln!(out, "fanuc-serial pty {path}");
                    }
                    None => eprintln!("palpate mock: the pseudo-terminal has no path"),
                }
                serial_robot = Some((server, client));
            }
            Err(e) => eprintln!("palpate mock: --serial: {e}"),
        }
    }
    let _ = writeln!(out, "ready (Ctrl-C to stop)");
    let _ = out.flush();
    let _ = tokio::signal::ctrl_c().await;
    if let Some((server, _client)) = serial_robot {
        server.shutdown().await;
    }
    emulators.shutdown().await;
    eprintln!("palpate mock: stopped");
    exit::OK
}

fn print_plan(cell: &CellConfig, plan: RunMode, threshold_kpa: Option<f64>) {
    let g = &cell.geometry;
    let e = g.envelope();
    let c = &cell.session.controller;
    println!("plan:");
    match plan {
        RunMode::Static => println!(
            "  static indentation to {} mm in {} mm steps, settle {} ms, measure {} ms",
            c.static_indentation.depth_mm,
            c.static_indentation.step_mm,
            c.static_indentation.settle_ms,
            c.static_indentation.measure_ms
        ),
        RunMode::Autonomous => println!(
            "  autonomous palpation, threshold {} kPa, {} ms iterations, {} mm steps, lateral {} mm at {} Hz, window {} s, max {} s",
            threshold_kpa.map_or_else(
                || "(missing: --threshold-kpa)".to_owned(),
                |k| k.to_string()
            ),
            c.autonomous.iteration_ms,
            c.autonomous.step_mm,
            c.autonomous.lateral_range_mm,
            c.autonomous.lateral_frequency_hz,
            c.autonomous.post_threshold_window_s,
            c.limits.max_trial_s
        ),
        RunMode::Both => println!(
            "  static indentation to {} mm, then autonomous palpation with the static stiffness as threshold ({} ms iterations, window {} s, max {} s)",
            c.static_indentation.depth_mm,
            c.autonomous.iteration_ms,
            c.autonomous.post_threshold_window_s,
            c.limits.max_trial_s
        ),
    }
    println!(
        "  start {:?} mm, floor z {} mm, depth limit {} mm below contact, force limit {} N",
        c.geometry.start_mm, c.geometry.z_floor_mm, c.limits.depth_limit_mm, c.limits.force_limit_n
    );
    println!(
        "envelope (UFRAME {} / UTOOL {}):",
        cell.fanuc.uframe, cell.fanuc.utool
    );
    println!(
        "  x {} .. {} mm, y {} .. {} mm, z {} .. {} mm, floor z {} mm, step <= {} mm, speed <= {} mm/s",
        e.x_min_mm,
        e.x_max_mm,
        e.y_min_mm,
        e.y_max_mm,
        e.z_min_box_mm,
        e.z_max_mm,
        e.z_floor_mm,
        e.step_max_mm,
        e.speed_max_mm_s
    );
    let s = &cell.session.safety;
    println!(
        "safety monitor: depth <= {} mm below its own surface estimate, force <= {} N, sensor gap <= {} ms, robot gap <= {} ms, iteration gap <= {} ms, retract to z {} mm",
        s.depth_limit_mm,
        s.force_limit_n,
        s.sensor_stale_ms,
        s.robot_stale_ms,
        s.iteration_gap_ms_max,
        s.retract_z_mm
    );
}

fn print_probe(p: &ProbeReport) {
    let d = &p.netft_config;
    println!("net f/t:");
    println!(
        "  configuration from {:?}: {} ({}), counts/force {}, counts/torque {}, RDT rate {} Hz, rcvbuf {} bytes",
        d.source,
        d.config_name.as_deref().unwrap_or("-"),
        d.scaling.force_unit.name(),
        d.scaling.counts_per_force,
        d.scaling.counts_per_torque,
        d.rdt_rate_hz,
        p.rcvbuf_granted_bytes
    );
    println!(
        "  {} samples in {:.2} s ({:.0} Hz); latest wrench {:?}, status {:?}",
        p.samples, p.elapsed_s, p.sample_rate_hz, p.latest_wrench, p.latest_status
    );
    for n in &p.netft_notes {
        println!("  note: {n}");
    }
    println!("robot:");
    match &p.robot_status {
        Some(s) => println!("  status {s:?}; allows motion: {}", s.allows_motion()),
        None => println!("  no STATUS received"),
    }
    match p.robot_pose {
        Some(pose) => println!("  tool pose {pose:?} (mm, deg)"),
        None => println!("  no CART_STATE received"),
    }
    if let Some(l) = &p.fanuc_latched {
        println!("  link latched: {l}");
    }
}

#[derive(Debug, Serialize)]
struct ProbeJson<'a> {
    command: &'static str,
    config: &'a Path,
    armed: bool,
    healthy: bool,
    probe: Option<&'a ProbeReport>,
    error: Option<String>,
    exit_code: i32,
}

fn print_probe_json(
    command: &'static str,
    config: &Path,
    probe: Option<&ProbeReport>,
    error: Option<String>,
    code: i32,
) {
    let j = ProbeJson {
        command,
        config,
        armed: false,
        healthy: probe.is_some_and(ProbeReport::healthy),
        probe,
        error,
        exit_code: code,
    };
    if let Ok(text) = serde_json::to_string_pretty(&j) {
        println!("{text}");
    }
}

async fn run(
    config: &Path,
    plan: RunMode,
    arm: bool,
    threshold_kpa: Option<f64>,
    out: Option<PathBuf>,
    live: Option<SocketAddr>,
    json: bool,
) -> i32 {
    let cell = match load_config(config) {
        Ok(c) => c,
        Err(c) => return c,
    };
    if let Err(c) = check_live(live) {
        return c;
    }
    if plan == RunMode::Autonomous && threshold_kpa.is_none() {
        eprintln!("palpate: --mode autonomous needs --threshold-kpa");
        return exit::USAGE;
    }
    let out = out.unwrap_or_else(|| cell.recording.out_dir.clone());
    let mut conn = match Connection::connect(&cell).await {
        Ok(c) => c,
        Err(e) => {
            eprintln!("palpate: {e}");
            if json {
                print_probe_json("run", config, None, Some(e.to_string()), exit::DEVICE);
            }
            return exit::DEVICE;
        }
    };
    if !arm {
        let (probe, code) = probe_and_close(conn).await;
        if json {
            print_probe_json("run", config, Some(&probe), None, code);
        } else {
            print_probe(&probe);
            print_plan(&cell, plan, threshold_kpa);
            println!("not armed: nothing was moved (pass --arm to run the plan)");
        }
        return code;
    }
    let (trials, code) = run_plan(
        &mut conn,
        &cell,
        &cell,
        plan,
        threshold_kpa,
        &out,
        live,
        json,
    )
    .await;
    conn.close(&mut crate::host::trace::NullSink).await;
    finish("run", json, None, None, "real", &trials, Some(&out), code)
}

/// Watches both devices for 3 s without moving anything, closes the connection, and gives the
/// report with its exit code (device fault unless both answered and the robot allows motion).
async fn probe_and_close(mut conn: Connection) -> (ProbeReport, i32) {
    let probe = conn
        .probe(&mut crate::host::trace::NullSink, Duration::from_secs(3))
        .await;
    conn.close(&mut crate::host::trace::NullSink).await;
    let code = if probe.healthy() {
        exit::OK
    } else {
        exit::DEVICE
    };
    (probe, code)
}

async fn check(config: &Path, json: bool) -> i32 {
    let cell = match load_config(config) {
        Ok(c) => c,
        Err(c) => return c,
    };
    if !json {
        println!("config {}: valid", config.display());
    }
    let conn = match Connection::connect(&cell).await {
        Ok(c) => c,
        Err(e) => {
            if json {
                print_probe_json("check", config, None, Some(e.to_string()), exit::DEVICE);
            } else {
                println!("connectivity: FAILED: {e}");
                print_check_hints(&cell, &e.to_string());
            }
            return exit::DEVICE;
        }
    };
    let (probe, code) = probe_and_close(conn).await;
    if json {
        print_probe_json("check", config, Some(&probe), None, code);
    } else {
        print_probe(&probe);
        println!(
            "connectivity: {}",
            if code == exit::OK {
                "ok"
            } else {
                "FAILED (see above)"
            }
        );
    }
    code
}

fn print_check_hints(cell: &CellConfig, error: &str) {
    let robot: IpAddr = cell.fanuc.motion.ip();
    println!("hints:");
    println!(
        "  robot motion {} / state {}: is PALP_SRV / PALP_STA running, tags S4/S3 STARTED? (docs/real-cell.md §3)",
        cell.fanuc.motion, cell.fanuc.state
    );
    println!(
        "  net f/t at {}: HTTP {} and TCP {} reachable? (`palpate mock` serves both on loopback)",
        cell.netft.box_ip, cell.netft.http_port, cell.netft.tcp_port
    );
    if error.contains("refused") && robot.is_loopback() {
        println!("  nothing listens on loopback: start `palpate mock` first");
    }
}
