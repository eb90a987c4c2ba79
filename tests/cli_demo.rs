//! `palpate demo`: real time on the in-process emulators (shortened) and in the virtual world; the
//! files exist and parse.

mod cli_common;

use std::process::Command;

use cli_common::{BIN, mcap_messages, temp_dir};

fn check_outputs(dir: &std::path::Path) {
    for name in ["static", "autonomous"] {
        let messages = mcap_messages(&dir.join(format!("{name}.mcap")));
        for topic in [
            "/netft/force",
            "/robot/state",
            "/controller/command",
            "/controller/event",
            "/tf",
        ] {
            assert!(
                messages.iter().any(|(t, _)| t == topic),
                "{name}: no {topic}"
            );
        }
        // The static trial has no iterations: its CSV may be empty.
        assert!(dir.join(format!("{name}.csv")).exists());
        let svg =
            std::fs::read_to_string(dir.join(format!("{name}-depth-force.svg"))).expect("svg");
        assert!(svg.contains("<svg"));
    }
    let csv = std::fs::read_to_string(dir.join("autonomous.csv")).expect("csv");
    assert!(csv.starts_with("iteration,t_s,depth_mm"), "{csv}");
    assert!(
        csv.lines().count() > 2,
        "autonomous iterations recorded: {csv}"
    );
    let svg =
        std::fs::read_to_string(dir.join("autonomous-stiffness.svg")).expect("stiffness figure");
    assert!(svg.contains("static threshold"));
}

#[test]
fn demo_in_real_time_writes_recordings_and_figures() {
    let dir = temp_dir("demo");
    let out = Command::new(BIN)
        .args([
            "--json",
            "demo",
            "--max-trial-s",
            "25",
            "--window-s",
            "2",
            "--out",
        ])
        .arg(&dir)
        .output()
        .expect("run demo");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_str(&stdout).expect("json");
    assert_eq!(v["seed"], 1);
    assert_eq!(v["clock"], "real");
    assert_eq!(v["trials"][0]["outcome"], "static_complete", "{v}");
    check_outputs(&dir);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn demo_virtual_is_fast_and_reproducible() {
    let mut hashes = Vec::new();
    for run in 0..2 {
        let dir = temp_dir(&format!("demo-virtual-{run}"));
        let out = Command::new(BIN)
            .args(["--json", "demo", "--virtual", "--seed", "7", "--out"])
            .arg(&dir)
            .output()
            .expect("run demo --virtual");
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert_eq!(
            out.status.code(),
            Some(0),
            "{stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_str(&stdout).expect("json");
        assert_eq!(v["clock"], "simulated");
        assert_eq!(v["seed"], 7);
        assert!(
            v["duration_s"].as_f64().unwrap_or(0.0) > 10.0,
            "simulated seconds: {v}"
        );
        check_outputs(&dir);
        hashes.push(std::fs::read(dir.join("autonomous.csv")).expect("csv"));
        let _ = std::fs::remove_dir_all(&dir);
    }
    assert_eq!(hashes[0], hashes[1], "same seed, same per-iteration table");
}
