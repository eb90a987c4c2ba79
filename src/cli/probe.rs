//! The probe of a cell that `palpate check` and an unarmed `palpate run` print: both devices watched
//! for a few seconds, nothing moved.

use std::path::Path;
use std::time::Duration;

use serde::Serialize;

use adapters::netft::wire::Status;

use super::exit;
use crate::host::fixed_precision;
use crate::rt::runner::{CellConnection, ProbeReport};

pub(super) fn print_probe(p: &ProbeReport) {
    let d = &p.netft_config;
    println!("net f/t:");
    println!(
        "  configuration from {}: {}, {} counts per {}, {} counts per {}, RDT rate {} Hz, SO_RCVBUF granted {} bytes",
        d.source,
        d.config_name
            .as_deref()
            .map_or_else(|| "unnamed".to_owned(), |n| format!("\"{n}\"")),
        d.scaling.counts_per_force,
        d.scaling.force_unit.name(),
        d.scaling.counts_per_torque,
        d.scaling.torque_unit.name(),
        d.rdt_rate_hz,
        p.rcvbuf_granted_bytes
    );
    println!(
        "  {} samples in {:.2} s ({:.0} Hz)",
        p.samples, p.elapsed_s, p.sample_rate_hz
    );
    match (p.latest_wrench, p.latest_status) {
        (Some(w), Some(status)) => println!(
            "  latest wrench {}; status {}",
            fixed_precision::wrench(&w),
            Status(status)
        ),
        _ => println!("  no force sample received"),
    }
    for n in &p.netft_notes {
        println!("  note: {n}");
    }
    println!("robot:");
    match &p.robot_status {
        Some(s) => println!(
            "  status: {}; allows motion: {}",
            s,
            if s.allows_motion() { "yes" } else { "no" }
        ),
        None => println!("  no STATUS received"),
    }
    match p.robot_pose {
        Some([x, y, z, w, pp, r]) => {
            println!("  tool pose x {x:.3} y {y:.3} z {z:.3} mm, w {w:.3} p {pp:.3} r {r:.3} deg")
        }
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

pub(super) fn print_probe_json(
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

/// Watches both devices for 3 s without moving anything, closes the connection, and gives the
/// report with its exit code (device fault unless both answered and the robot allows motion).
pub(super) async fn probe_and_close(mut conn: CellConnection) -> (ProbeReport, i32) {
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
