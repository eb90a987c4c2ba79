//! `palpate mock`: both emulators on the given addresses until Ctrl-C.

use std::io::Write;
use std::path::PathBuf;

use mock_hw::phantom::Preset;

use super::exit;
use crate::rt::cellconfig::CellConfig;
use crate::rt::embedded::{EmulatorAddrs, EmulatorFaults, EmulatorOptions, Emulators};

pub(super) async fn mock(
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
