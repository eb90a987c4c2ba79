//! `palpate experiment`: the command-line face of [`crate::analysis::experiment`].

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;
use serde_json::Value;

use super::exit;
use crate::analysis::experiment::{
    self, ConfigError, ExperimentConfig, ExperimentError, ExperimentOptions, ExperimentReport,
};

/// The settings `palpate experiment` and `palpate sweep` share: they build the effective
/// configuration ([`ExperimentConfig`]) in the order defaults < `--config-file` < `PALPATE_SEED` <
/// the shorthand flags < `--set`.
#[derive(Debug, Clone, clap::Args)]
pub struct SettingsArgs {
    /// A TOML file of settings in the layout `--print-config` prints (every key optional).
    #[arg(long, value_name = "FILE")]
    pub config_file: Option<PathBuf>,
    /// Set one setting, KEY=VALUE: KEY a dotted path as `--print-config` shows it (e.g.
    /// controller.ar.c=0.02), VALUE read as TOML, else as a string. Repeatable; applied last.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Static and autonomous trials per location [default: 5] (= --set experiment.trials=N).
    #[arg(long)]
    pub trials: Option<u32>,
    /// Locations: `none` and nodule diameters (`3` = nodule-3), comma-separated [default:
    /// none,3,6,9,12,15] (= --set experiment.locations=LIST).
    #[arg(long, value_name = "LIST")]
    pub locations: Option<String>,
    /// The experiment seed; every trial's seed is derived from it [default: PALPATE_SEED, else
    /// 1] (= --set experiment.seed=N).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Post-threshold window, seconds [default: the paper's 30 s] (= --set
    /// controller.autonomous.post_threshold_window_s=S).
    #[arg(long, value_name = "S")]
    pub window_s: Option<f64>,
    /// Cap on each trial's duration, seconds [default: the controller's 120 s] (= --set
    /// controller.limits.max_trial_s=S).
    #[arg(long, value_name = "S")]
    pub max_trial_s: Option<f64>,
    /// Static indentation settle time, milliseconds [default: 1000 ms, a harness choice: the paper
    /// gives none] (= --set controller.static_indentation.settle_ms=MS).
    #[arg(long, value_name = "MS")]
    pub settle_ms: Option<f64>,
}

/// The shorthand flags and the keys they set.
const SHORTHANDS: [(&str, &str); 3] = [
    (
        "--window-s",
        "controller.autonomous.post_threshold_window_s",
    ),
    ("--max-trial-s", "controller.limits.max_trial_s"),
    ("--settle-ms", "controller.static_indentation.settle_ms"),
];

impl SettingsArgs {
    /// The effective configuration: defaults, then the file, `PALPATE_SEED`, the flags and every
    /// `--set` in order. Not yet validated as a whole.
    pub(super) fn config(&self) -> Result<ExperimentConfig, ConfigError> {
        let mut c = ExperimentConfig::new(&ExperimentOptions::default())?;
        if let Some(path) = &self.config_file {
            c.apply_file(path)?;
        }
        if let Ok(text) = std::env::var(crate::sim::world::SEED_ENV) {
            let seed: u64 = text.trim().parse().map_err(|_| ConfigError::BadValue {
                key: "experiment.seed".into(),
                origin: crate::sim::world::SEED_ENV.into(),
                message: format!("{text:?} is not an unsigned 64-bit integer"),
            })?;
            c.set_value(
                "experiment.seed",
                Value::from(seed),
                crate::sim::world::SEED_ENV,
            )?;
        }
        if let Some(t) = self.trials {
            c.set_value("experiment.trials", Value::from(t), "--trials")?;
        }
        if let Some(l) = &self.locations {
            c.set_value(
                "experiment.locations",
                Value::String(l.clone()),
                "--locations",
            )?;
        }
        if let Some(seed) = self.seed {
            c.set_value("experiment.seed", Value::from(seed), "--seed")?;
        }
        for ((flag, key), value) in
            SHORTHANDS
                .iter()
                .zip([self.window_s, self.max_trial_s, self.settle_ms])
        {
            if let Some(v) = value {
                c.set_value(key, Value::from(v), flag)?;
            }
        }
        for text in &self.set {
            let (key, value) = experiment::split_assignment("--set", text)?;
            c.set_text(key, value, &format!("--set {text}"))?;
        }
        Ok(c)
    }
}

/// `palpate experiment`'s arguments.
pub(super) struct ExperimentArgs {
    pub(super) cell: Option<PathBuf>,
    pub(super) settings: SettingsArgs,
    pub(super) out: Option<PathBuf>,
    pub(super) threads: Option<usize>,
    pub(super) print_config: bool,
}

#[derive(Debug, Serialize)]
struct ExperimentJson<'a> {
    command: &'static str,
    seed: u64,
    trials: u32,
    locations: Vec<&'static str>,
    runner: &'a str,
    files: Vec<&'a Path>,
    wall_s: f64,
    threads: usize,
    simulated_s: f64,
    exit_code: i32,
}

fn usage_error(e: &ExperimentError) -> bool {
    matches!(
        e,
        ExperimentError::Trials { .. }
            | ExperimentError::NoLocations
            | ExperimentError::DuplicateLocation { .. }
            | ExperimentError::LocationName { .. }
            | ExperimentError::PhantomOverride
            | ExperimentError::Cell { .. }
    )
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "-".to_owned(), |v| format!("{v:.digits$}"))
}

/// The console summary: one row per location.
fn table(report: &ExperimentReport) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<10} {:>12} {:>14} {:>16} {:>14} {:>8}",
        "location", "static kPa", "window mean", "window var kPa2", "diff kPa", "windows"
    );
    for l in &report.locations {
        let s = &l.summary;
        let _ = writeln!(
            out,
            "{:<10} {:>12.2} {:>14} {:>16} {:>14} {:>5}/{}",
            l.location.name(),
            l.threshold_kpa,
            fmt_opt(s.mean_kpa.mean, 2),
            fmt_opt(s.variance_kpa2.mean, 3),
            fmt_opt(s.difference_to_static_kpa.mean, 2),
            s.trials_with_window,
            s.trials
        );
    }
    let p = |t: &[experiment::PairTest]| {
        t.iter()
            .filter_map(|t| t.p_two_sided)
            .fold(None, |m: Option<f64>, p| Some(m.map_or(p, |m| m.min(p))))
    };
    let _ = writeln!(
        out,
        "rank-sum tests: {} pairs; smallest p: variance {}, magnitude {}",
        report.tests.variance.len(),
        fmt_opt(p(&report.tests.variance), 5),
        fmt_opt(p(&report.tests.magnitude), 5)
    );
    out
}

/// The options of a run on a cell (`--config cell.toml`): the flags apply to the cell's
/// controller; `--set` and `--config-file` are refused by clap (they describe the world).
fn cell_options(
    args: &ExperimentArgs,
    path: &Path,
) -> Result<(ExperimentOptions, crate::rt::cellconfig::CellConfig), i32> {
    let s = &args.settings;
    let seed = match s.seed {
        Some(seed) => seed,
        None => crate::sim::world::seed_from_env(1).map_err(|e| {
            eprintln!("palpate: {e}");
            exit::USAGE
        })?,
    };
    let locations = experiment::parse_locations(
        s.locations.as_deref().unwrap_or("none,3,6,9,12,15"),
    )
    .map_err(|e| {
        eprintln!("palpate {e}");
        exit::USAGE
    })?;
    let options = ExperimentOptions {
        trials: s.trials.unwrap_or(5),
        locations,
        seed,
        threads: args.threads,
        ..ExperimentOptions::default()
    };
    let mut cell = super::common::load_config(path)?;
    let c = &mut cell.session.controller;
    if let Some(v) = s.window_s {
        c.autonomous.post_threshold_window_s = v;
    }
    if let Some(v) = s.max_trial_s {
        c.limits.max_trial_s = v;
    }
    if let Some(v) = s.settle_ms {
        c.static_indentation.settle_ms = v;
    }
    if let Err(e) = c.validate() {
        eprintln!("palpate experiment: {e}");
        return Err(exit::USAGE);
    }
    Ok((options, cell))
}

/// The validated effective configuration of the world, or the exit code (2) after printing why.
pub(super) fn world_config(
    settings: &SettingsArgs,
    command: &str,
) -> Result<ExperimentConfig, i32> {
    let c = settings.config().and_then(|c| c.validate().map(|()| c));
    c.map_err(|e| {
        eprintln!("palpate {command}: {e}");
        exit::USAGE
    })
}

pub(super) fn experiment(args: &ExperimentArgs, json: bool) -> i32 {
    let (options, cell) = match &args.cell {
        Some(path) => match cell_options(args, path) {
            Ok((options, cell)) => (options, Some(cell)),
            Err(code) => return code,
        },
        None => {
            let config = match world_config(&args.settings, "experiment") {
                Ok(c) => c,
                Err(code) => return code,
            };
            if args.print_config {
                print!("{}", config.to_toml());
                let _ = std::io::stdout().flush();
                return exit::OK;
            }
            let options = ExperimentOptions {
                threads: args.threads,
                ..config.options().clone()
            };
            (options, None)
        }
    };
    let Some(out) = args.out.as_deref() else {
        eprintln!("palpate experiment: --out DIR is required");
        return exit::USAGE;
    };
    let cell_runner = match cell {
        Some(cell) => match experiment::CellTrialRunner::new(cell, &options.locations, out) {
            Ok(r) => Some(r),
            Err(e) => {
                eprintln!("palpate {e}");
                return exit::USAGE;
            }
        },
        None => None,
    };
    let total = u64::from(options.trials) * options.locations.len() as u64 * 2;
    let bar = (!json && std::io::stderr().is_terminal()).then(|| {
        let bar = indicatif::ProgressBar::new(total);
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} trials {msg} [{elapsed_precise}]",
        ) {
            bar.set_style(style);
        }
        bar
    });
    let progress = |p: experiment::Progress| {
        if let Some(b) = &bar {
            b.set_length(u64::from(p.total));
            b.set_position(u64::from(p.done));
            b.set_message(format!("{} {} #{}", p.location, p.mode.name(), p.trial));
        }
    };
    let started = Instant::now();
    let result = match &cell_runner {
        Some(runner) => {
            let r = experiment::run_with(&options, runner, &progress);
            runner.close();
            r
        }
        None => experiment::run(&options, &progress),
    };
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let report = match result {
        Ok(r) => r,
        Err(e) => {
            eprintln!("palpate {e}");
            return if usage_error(&e) {
                exit::USAGE
            } else if matches!(e, ExperimentError::NoStaticStiffness { .. }) {
                exit::NO_RESULT
            } else if matches!(e, ExperimentError::Interrupted { .. }) {
                exit::INTERRUPTED
            } else if matches!(e, ExperimentError::Runner { .. }) {
                exit::DEVICE
            } else {
                exit::ERROR
            };
        }
    };
    let wall_s = started.elapsed().as_secs_f64();
    let files = match experiment::write_outputs(&report, out) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("palpate {e}");
            return exit::ERROR;
        }
    };
    let paths: Vec<&Path> = vec![
        &files.report_md,
        &files.report_json,
        &files.fig6,
        &files.fig7a,
        &files.fig7b,
        &files.fig8,
    ];
    if json {
        let summary = ExperimentJson {
            command: "experiment",
            seed: report.seed,
            trials: report.trials,
            locations: report.locations.iter().map(|l| l.location.name()).collect(),
            runner: &report.runner,
            files: paths,
            wall_s,
            threads: report.timing.threads,
            simulated_s: report.timing.simulated_s,
            exit_code: exit::OK,
        };
        super::common::print_json_pretty("palpate experiment", &summary);
    } else {
        println!(
            "palpate experiment: seed {}, {} trials per location and mode, {} ({} threads, {:.1} s wall, {:.0} s {})",
            report.seed,
            report.trials,
            report.runner,
            report.timing.threads,
            wall_s,
            report.timing.simulated_s,
            if report.runner == "world" {
                "simulated"
            } else {
                "of trials in real time"
            }
        );
        print!("{}", table(&report));
        println!("report: {}", files.report_md.display());
        for p in &paths[1..] {
            println!("        {}", p.display());
        }
    }
    let _ = std::io::stdout().flush();
    exit::OK
}
