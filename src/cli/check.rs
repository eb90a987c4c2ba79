//! `palpate check`: validates a config, checks that both devices answer, prints diagnostics.

use std::net::IpAddr;
use std::path::Path;

use super::common::load_config;
use super::exit;
use super::probe::{print_probe, print_probe_json, probe_and_close};
use crate::rt::cellconfig::CellConfig;
use crate::rt::runner::CellConnection;

pub(super) async fn check(config: &Path, json: bool) -> i32 {
    let cell = match load_config(config) {
        Ok(c) => c,
        Err(c) => return c,
    };
    if !json {
        println!("config {}: valid", config.display());
    }
    let conn = match CellConnection::connect(&cell).await {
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
