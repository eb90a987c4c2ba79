//! SIGINT mid-run: the runner retracts, closes the recording properly and exits 130; the last
//! command in the file is a retract.

mod cli_common;

use std::process::{Command, Stdio};
use std::time::Duration;

use cli_common::{BIN, Watch, interrupt_command, mcap_messages, spawn_mock, temp_dir};

#[test]
fn sigint_mid_palpation_retracts_and_leaves_a_complete_file() {
    let mock = spawn_mock();
    let dir = temp_dir("sigint");
    let config = mock.write_config(&dir, "");
    let mut command = Command::new(BIN);
    command
        .args([
            "run",
            "--mode",
            "autonomous",
            "--threshold-kpa",
            "100000",
            "--arm",
            "--config",
        ])
        .arg(&config)
        .env("RUST_LOG", "palpate=info")
        .stdout(Stdio::null());
    // Interrupted once the autonomous loop runs (readiness from the log, never a sleep).
    let (code, _) = interrupt_command(
        command,
        Watch::Stderr,
        "Palpating",
        Duration::from_secs(60),
        Duration::from_secs(60),
    );
    assert_eq!(code, 130);
    let messages = mcap_messages(&dir.join("out").join("autonomous.mcap"));
    let commands: Vec<&Vec<u8>> = messages
        .iter()
        .filter(|(t, _)| t == "/controller/command")
        .map(|(_, d)| d)
        .collect();
    let last = commands.last().expect("commands were recorded");
    assert!(
        last.windows(7).any(|w| w == b"retract"),
        "the last command is a retract: {last:?}"
    );
    let events: Vec<&Vec<u8>> = messages
        .iter()
        .filter(|(t, _)| t == "/controller/event")
        .map(|(_, d)| d)
        .collect();
    assert!(
        events
            .iter()
            .any(|d| d.windows(9).any(|w| w == b"interrupt")),
        "the cause is recorded"
    );
    // The interrupted trial replays exactly: the interrupt is one of its recorded inputs.
    let replay = Command::new(BIN)
        .arg("replay")
        .arg(dir.join("out").join("autonomous.mcap"))
        .output()
        .expect("replay");
    let stdout = String::from_utf8_lossy(&replay.stdout);
    assert_eq!(replay.status.code(), Some(0), "{stdout}");
    assert!(stdout.contains("match the recording"), "{stdout}");
    let _ = std::fs::remove_dir_all(&dir);
}
