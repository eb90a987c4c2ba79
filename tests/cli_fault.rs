//! A fault abort: the Net F/T emulator stalls mid-trial (`palpate mock --faults FILE`); the run exits
//! with the device-fault code and leaves a complete recording with the cause recorded.

mod cli_common;

use std::process::Command;

use cli_common::{BIN, mcap_messages, spawn_mock_with, temp_dir};

#[test]
fn a_sensor_stall_aborts_with_exit_4_and_a_complete_file() {
    let dir = temp_dir("fault");
    let faults = dir.join("faults.toml");
    // All FaultOptions fields are required when the table is given; the stall starts 3 s after the
    // mock starts and lasts 1.5 s, well past the 250 ms stale bound.
    std::fs::write(
        &faults,
        r#"
[netft]
seed = 1
drop_probability = 0.0
truncate_probability = 0.0
odd_length_probability = 0.0
duplicate_probability = 0.0
reorder_probability = 0.0
reorder_window = 4
delay = { secs = 0, nanos = 0 }
jitter = { secs = 0, nanos = 0 }
stall = { start = { secs = 3, nanos = 0 }, duration = { secs = 1, nanos = 500000000 } }
forced_status = 0
"#,
    )
    .expect("write faults");
    let faults_arg = faults.display().to_string();
    let mock = spawn_mock_with(&["--faults", &faults_arg]);
    let config = mock.write_config(&dir, "");
    let out = Command::new(BIN)
        .args(["--json", "run", "--mode", "static", "--arm", "--config"])
        .arg(&config)
        .output()
        .expect("run");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(4),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_str(&stdout).expect("json");
    let outcome = v["outcome"].as_str().unwrap_or_default();
    assert!(
        outcome == "sensor_stale" || outcome == "sensor_fault",
        "{v}"
    );
    let messages = mcap_messages(&dir.join("out").join("static.mcap"));
    let finished = messages
        .iter()
        .filter(|(t, _)| t == "/controller/event")
        .map(|(_, d)| String::from_utf8_lossy(d).into_owned())
        .find(|d| d.contains("safety_violation") && d.contains("monitor_max_depth_mm"))
        .expect("the outcome is recorded");
    assert!(finished.to_lowercase().contains("sensor"), "{finished}");
    let commands: Vec<&Vec<u8>> = messages
        .iter()
        .filter(|(t, _)| t == "/controller/command")
        .map(|(_, d)| d)
        .collect();
    assert!(
        commands
            .last()
            .is_some_and(|d| d.windows(7).any(|w| w == b"retract")),
        "the abort retracted"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
