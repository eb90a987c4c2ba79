//! End to end: the `palpate` binary against `palpate mock` in a subprocess on loopback, with
//! shortened timings from a config.

mod cli_common;

use std::process::Command;

use cli_common::{BIN, mcap_messages, spawn_mock, temp_dir};

#[test]
fn check_then_run_unarmed_then_armed_against_palpate_mock() {
    let mock = spawn_mock();
    let dir = temp_dir("run");
    let config = mock.write_config(&dir, "");

    // check: valid config, both devices answer.
    let out = Command::new(BIN)
        .args(["--json", "check", "--config"])
        .arg(&config)
        .output()
        .expect("run check");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(0),
        "check failed: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_str(&stdout).expect("check --json is JSON");
    assert_eq!(v["healthy"], true, "{v}");
    assert!(v["probe"]["samples"].as_u64().unwrap_or(0) > 0, "{v}");
    assert_eq!(v["probe"]["netft_config"]["source"], "Http", "{v}");

    // run without --arm: plan and envelope printed, nothing moved, no recording.
    let out = Command::new(BIN)
        .args(["run", "--mode", "both", "--config"])
        .arg(&config)
        .output()
        .expect("run unarmed");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("plan:") && stdout.contains("envelope"),
        "{stdout}"
    );
    assert!(stdout.contains("nothing was moved"), "{stdout}");
    assert!(
        !dir.join("out").join("static.mcap").exists(),
        "an unarmed run records nothing"
    );

    // run --arm: a static trial, then an autonomous one with the static stiffness as threshold.
    let out = Command::new(BIN)
        .args(["--json", "run", "--mode", "both", "--arm", "--config"])
        .arg(&config)
        .output()
        .expect("run armed");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stdout}\n{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).expect("run --json is JSON");
    let trials = v["trials"].as_array().expect("trials");
    assert_eq!(trials.len(), 2, "{v}");
    assert_eq!(trials[0]["mode"], "static");
    assert_eq!(trials[0]["outcome"], "static_complete", "{v}");
    let threshold = trials[0]["threshold_kpa"]
        .as_f64()
        .expect("a static stiffness");
    assert!(threshold > 1.0 && threshold < 1000.0, "{threshold}");
    assert_eq!(trials[1]["mode"], "autonomous");
    assert_eq!(trials[1]["threshold_kpa"].as_f64(), Some(threshold));
    assert!(v["duration_s"].as_f64().unwrap_or(0.0) > 1.0, "{v}");
    assert_eq!(v["exit_code"], 0);
    for name in ["static", "autonomous"] {
        let messages = mcap_messages(&dir.join("out").join(format!("{name}.mcap")));
        let forces = messages.iter().filter(|(t, _)| t == "/netft/force").count();
        assert!(forces > 100, "{name}: {forces} force samples");
        assert!(
            messages.iter().any(|(t, _)| t == "/tf"),
            "{name}: probe pose"
        );
        let csv =
            std::fs::read_to_string(dir.join("out").join(format!("{name}.csv"))).expect("csv");
        if name == "autonomous" {
            assert!(csv.starts_with("iteration,t_s,depth_mm"), "{csv}");
        }
        assert!(
            dir.join("out")
                .join(format!("{name}-depth-force.svg"))
                .exists()
        );
        // The recording replays: the same session, glue and links, fed the recorded traffic,
        // send the robot exactly the recorded bytes.
        let replay = Command::new(BIN)
            .args(["--json", "replay"])
            .arg(dir.join("out").join(format!("{name}.mcap")))
            .output()
            .expect("replay");
        let stdout = String::from_utf8_lossy(&replay.stdout);
        assert_eq!(
            replay.status.code(),
            Some(0),
            "{name}: {stdout}\n{}",
            String::from_utf8_lossy(&replay.stderr)
        );
        let r: serde_json::Value = serde_json::from_str(&stdout).expect("replay --json is JSON");
        assert_eq!(r["matches"], true, "{r}");
        assert_eq!(r["mode"], name, "{r}");
        assert!(r["moves"].as_u64().unwrap_or(0) > 3, "{r}");
        assert_eq!(r["fanuc"]["recorded"], r["fanuc"]["replayed"], "{r}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_bad_config_exits_2_naming_the_field() {
    let dir = temp_dir("badcfg");
    let path = dir.join("bad.toml");
    std::fs::write(&path, "[geometry]\nstep_max_mm = 500.0\n").expect("write");
    let out = Command::new(BIN)
        .args(["check", "--config"])
        .arg(&path)
        .output()
        .expect("run check");
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("geometry.step_max_mm") && stderr.contains("0.01 to 100"),
        "{stderr}"
    );
    std::fs::write(&path, "[fanuc]\nmotoin = \"127.0.0.1:1\"\n").expect("write");
    let out = Command::new(BIN)
        .args(["check", "--config"])
        .arg(&path)
        .output()
        .expect("run check");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("motoin"));
    let out = Command::new(BIN)
        .args(["run", "--bogus"])
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(2), "bad usage");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_unreachable_device_exits_4() {
    let dir = temp_dir("unreachable");
    // Bind and drop a listener to get a port nothing listens on.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("port");
    let path = dir.join("cell.toml");
    std::fs::write(
        &path,
        format!("[fanuc]\nmotion = \"127.0.0.1:{port}\"\nstate = \"127.0.0.1:{port}\"\n"),
    )
    .expect("write");
    let out = Command::new(BIN)
        .args(["check", "--config"])
        .arg(&path)
        .output()
        .expect("run check");
    assert_eq!(
        out.status.code(),
        Some(4),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("fanuc-motion"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn mock_refuses_a_non_loopback_address_and_names_a_taken_port() {
    let out = Command::new(BIN)
        .args(["mock", "--fanuc", "0.0.0.0:0"])
        .output()
        .expect("run mock");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--allow-remote"));
    let taken = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = taken.local_addr().expect("addr");
    let out = Command::new(BIN)
        .args([
            "mock",
            "--fanuc-state",
            "127.0.0.1:0",
            "--netft",
            "127.0.0.1:0",
            "--netft-tcp",
            "127.0.0.1:0",
            "--netft-http",
            "127.0.0.1:0",
            "--fanuc",
        ])
        .arg(addr.to_string())
        .output()
        .expect("run mock");
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("fanuc-motion") && stderr.contains(&addr.to_string()),
        "{stderr}"
    );
    assert!(
        stderr.contains("--fanuc"),
        "says how to choose another: {stderr}"
    );
}
