//! One recorded trial on a connection, and a plan of trials (static, autonomous or both): what
//! `palpate run --arm` and `palpate demo` run.

use std::net::SocketAddr;
use std::path::Path;

use controller::Mode;

use super::RunMode;
use super::common::{Spinner, exit_code_for};
use super::exit;
use super::report::{Collector, Tee, TrialSummary};
use crate::analysis::stats::{jitter_ms, latency_us};
use crate::rt::cellconfig::CellConfig;
use crate::rt::recording::{Recorder, RecorderOptions};
use crate::rt::runner::{CellConnection, TrialResult};

/// Runs one trial on a connection with a recording and figures.
#[allow(
    clippy::too_many_arguments,
    reason = "one call site per command; a struct adds nothing"
)]
async fn recorded_trial(
    conn: &mut CellConnection,
    cell: &CellConfig,
    mode: Mode,
    name: &str,
    out: &Path,
    live: Option<SocketAddr>,
    spinner: &mut Spinner,
) -> Result<(TrialResult, TrialSummary), i32> {
    let options =
        RecorderOptions::real_time(conn.now(), live, cell.recording.raw_bytes).with_mode(mode);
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
    summary.latency_p50_us = latency_us(&result.stats, 50.0);
    summary.latency_p99_us = latency_us(&result.stats, 99.0);
    summary.jitter_p99_ms = jitter_ms(
        &result.stats,
        99.0,
        cell.session.controller.autonomous.iteration_ms,
    );
    summary.finish_recording(recorder)?;
    let threshold = match mode {
        Mode::Autonomous { threshold_kpa, .. } => Some(threshold_kpa),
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
pub(super) async fn run_plan(
    conn: &mut CellConnection,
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
    let mut surface_z_mm = None;
    let mut code = exit::OK;
    if matches!(plan, RunMode::Static | RunMode::Both) {
        spinner.message("static: starting".into());
        match recorded_trial(conn, cell, Mode::Static, "static", out, live, &mut spinner).await {
            Ok((result, summary)) => {
                code = exit_code_for(result.outcome.as_ref(), result.interrupted);
                let outcome = result.outcome.as_ref().map(|o| &o.outcome.summary);
                threshold = outcome.and_then(|s| s.threshold_kpa);
                surface_z_mm = outcome.and_then(|s| s.surface.as_deref()).map(|s| s.z_mm);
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
            let mode = Mode::Autonomous {
                threshold_kpa,
                surface_z_mm,
            };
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
