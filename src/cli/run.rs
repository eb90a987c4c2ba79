//! `palpate run`: trials against the cell in a config file; without `--arm`, the probe and the plan.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use super::RunMode;
use super::common::{check_live, finish, load_config};
use super::exit;
use super::probe::{print_probe, print_probe_json, probe_and_close};
use super::trials::run_plan;
use crate::host::fixed_precision::{self, num as n};
use crate::rt::cellconfig::CellConfig;
use crate::rt::runner::CellConnection;

fn print_plan(cell: &CellConfig, plan: RunMode, threshold_kpa: Option<f64>) {
    let g = &cell.geometry;
    let e = g.envelope();
    let c = &cell.session.controller;
    println!("plan:");
    match plan {
        RunMode::Static => println!(
            "  static indentation to {} mm in {} mm steps, settle {} ms, measure {} ms",
            n(c.static_indentation.depth_mm),
            n(c.static_indentation.step_mm),
            n(c.static_indentation.settle_ms),
            n(c.static_indentation.measure_ms)
        ),
        RunMode::Autonomous => println!(
            "  autonomous palpation, threshold {} kPa, {} ms iterations, {} mm steps, lateral {} mm at {} Hz, window {} s, max {} s",
            threshold_kpa.map_or_else(|| "(missing: --threshold-kpa)".to_owned(), n),
            n(c.autonomous.iteration_ms),
            n(c.autonomous.step_mm),
            n(c.autonomous.lateral_range_mm),
            n(c.autonomous.lateral_frequency_hz),
            n(c.autonomous.post_threshold_window_s),
            n(c.limits.max_trial_s)
        ),
        RunMode::Both => println!(
            "  static indentation to {} mm, then autonomous palpation with the static stiffness as threshold ({} ms iterations, window {} s, max {} s)",
            n(c.static_indentation.depth_mm),
            n(c.autonomous.iteration_ms),
            n(c.autonomous.post_threshold_window_s),
            n(c.limits.max_trial_s)
        ),
    }
    println!(
        "  start {}, floor z {} mm, depth limit {} mm below contact, force limit {} N",
        fixed_precision::position_mm(c.geometry.start_mm),
        n(c.geometry.z_floor_mm),
        n(c.limits.depth_limit_mm),
        n(c.limits.force_limit_n)
    );
    println!(
        "envelope (UFRAME {} / UTOOL {}):",
        cell.fanuc.uframe, cell.fanuc.utool
    );
    println!(
        "  x {} .. {} mm, y {} .. {} mm, z {} .. {} mm, floor z {} mm, step <= {} mm, speed <= {} mm/s",
        n(e.x_min_mm),
        n(e.x_max_mm),
        n(e.y_min_mm),
        n(e.y_max_mm),
        n(e.z_min_box_mm),
        n(e.z_max_mm),
        n(e.z_floor_mm),
        n(e.step_max_mm),
        n(e.speed_max_mm_s)
    );
    let s = &cell.session.safety;
    println!(
        "safety monitor: depth <= {} mm below its own surface estimate, force <= {} N, sensor gap <= {} ms, robot gap <= {} ms, iteration gap <= {} ms, retract to z {} mm",
        n(s.depth_limit_mm),
        n(s.force_limit_n),
        n(s.sensor_stale_ms),
        n(s.robot_stale_ms),
        n(s.iteration_gap_ms_max),
        n(s.retract_z_mm)
    );
}

pub(super) async fn run(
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
    let mut conn = match CellConnection::connect(&cell).await {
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
