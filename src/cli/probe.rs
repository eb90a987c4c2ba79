//! The probe of a cell that `palpate check` and an unarmed `palpate run` print: both devices watched
//! for a few seconds, nothing moved.

use std::path::Path;
use std::time::Duration;

use serde::Serialize;

use super::exit;
use crate::rt::runner::{Connection, ProbeReport};

pub(super) fn print_probe(p: &ProbeReport) {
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
pub(super) async fn probe_and_close(mut conn: Connection) -> (ProbeReport, i32) {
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
