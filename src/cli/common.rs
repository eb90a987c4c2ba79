//! Helpers the trial commands share: loading a config, the live-view check, the spinner, the exit
//! code of an outcome and the summary a trial command ends with.

use std::io::{IsTerminal, Write};
use std::net::SocketAddr;
use std::path::Path;
use std::time::Duration;

use controller::{EndReason, Mode, Phase};
use mock_hw::phantom::Preset;
use serde::Serialize;

use super::exit;
use super::report::{self, TrialSummary};
use crate::host::session::SessionOutcome;
use crate::rt::cellconfig::CellConfig;
use crate::rt::runner::Progress;

/// Prints `value` as one line of JSON on stdout; a value that cannot be written says so on stderr,
/// after `command` (`palpate netft`).
pub(super) fn print_json<T: Serialize>(command: &str, value: &T) {
    match serde_json::to_string(value) {
        Ok(text) => println!("{text}"),
        Err(e) => eprintln!("{command}: json: {e}"),
    }
}

/// Prints `value` as indented JSON on stdout (the `--json` summaries); a value that cannot be
/// written says so on stderr, after `command` (`palpate faults`), and gives `false`.
pub(super) fn print_json_pretty<T: Serialize>(command: &str, value: &T) -> bool {
    match serde_json::to_string_pretty(value) {
        Ok(text) => {
            println!("{text}");
            true
        }
        Err(e) => {
            eprintln!("{command}: json: {e}");
            false
        }
    }
}

pub(super) fn load_config(path: &Path) -> Result<CellConfig, i32> {
    CellConfig::load(path).map_err(|e| {
        eprintln!("palpate: config: {e}");
        exit::USAGE
    })
}

pub(super) fn check_live(live: Option<SocketAddr>) -> Result<(), i32> {
    if let Some(addr) = live
        && !addr.ip().is_loopback()
    {
        eprintln!("palpate: --live {addr}: the live view serves loopback addresses only");
        return Err(exit::USAGE);
    }
    Ok(())
}

/// A spinner with phase and elapsed time, on a TTY only and never with `--json`.
pub(super) struct Spinner {
    bar: Option<indicatif::ProgressBar>,
}

impl Spinner {
    pub(super) fn new(json: bool) -> Self {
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

    pub(super) fn message(&self, msg: String) {
        if let Some(b) = &self.bar {
            b.set_message(msg);
        }
    }

    pub(super) fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

impl Progress for Spinner {
    fn phase(&mut self, mode: Mode, phase: Phase, elapsed: Duration) {
        let mode = mode.name();
        self.message(format!(
            "{mode}: {} (trial {:.1} s)",
            phase,
            elapsed.as_secs_f64()
        ));
    }

    fn resting(&mut self, left: Duration) {
        self.message(format!(
            "resting {:.0} s before the next trial (the phantom recovers; [protocol] rest_s)",
            left.as_secs_f64().ceil()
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

pub(super) fn exit_code_for(outcome: Option<&SessionOutcome>, interrupted: bool) -> i32 {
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
pub(super) fn finish(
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
        print_json_pretty("palpate", &summary);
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

/// A Ctrl-C handler on the async runtime: the first Ctrl-C sets `stop` and prints `message` (the
/// command then ends with what it has), a second one exits at once. Installed now, before the
/// work starts; awaited on the runtime's workers.
pub(crate) fn on_interrupt(
    stop: &std::sync::Arc<std::sync::atomic::AtomicBool>,
    message: &'static str,
) {
    let Ok(handle) = tokio::runtime::Handle::try_current() else {
        return;
    };
    let stop = std::sync::Arc::clone(stop);
    let mut sig = {
        let _entered = handle.enter();
        crate::rt::sigint::Sigint::new()
    };
    handle.spawn(async move {
        sig.recv().await;
        stop.store(true, std::sync::atomic::Ordering::SeqCst);
        eprintln!("{message}");
        sig.recv().await;
        std::process::exit(exit::INTERRUPTED);
    });
}
