//! End to end: `palpate robot` (status, ping, jog) through the binary against `palpate mock` on free
//! ports. The mock's robot starts at the default cell's start pose, (400, 0, 50) mm in UFRAME 8,
//! and checks every move against the default geometry's envelope (step <= 25 mm, speed <= 25 mm/s,
//! floor z 32.1 mm) with ±0.08 mm repeatability.

mod cli_common;

use cli_common::{Mock, interrupt_when, palpate, spawn_mock, temp_dir};

fn json(text: &str) -> serde_json::Value {
    serde_json::from_str(text).unwrap_or_else(|e| panic!("{e}: {text}"))
}

/// The robot's pose as `robot status --json` reports it.
fn pose(config: &str) -> [f64; 6] {
    let (code, stdout, stderr) = palpate(&[
        "--json",
        "robot",
        "status",
        "--duration",
        "0.05",
        "--rate",
        "20",
        "--config",
        config,
    ]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let first = stdout.lines().next().expect("a status line");
    let v = json(first);
    let p: Vec<f64> = v["pose"]
        .as_array()
        .expect("pose")
        .iter()
        .filter_map(serde_json::Value::as_f64)
        .collect();
    p.try_into().expect("six numbers")
}

fn setup(name: &str, extra: &str) -> (Mock, std::path::PathBuf, String) {
    let mock = spawn_mock();
    let dir = temp_dir(name);
    let config = mock
        .write_config(&dir, extra)
        .to_str()
        .expect("utf-8")
        .to_owned();
    (mock, dir, config)
}

#[test]
fn status_shows_the_pose_and_the_robot_state() {
    let (_mock, dir, config) = setup("robot-status", "");
    let (code, stdout, stderr) = palpate(&[
        "--json",
        "robot",
        "status",
        "--duration",
        "0.3",
        "--rate",
        "10",
        "--config",
        &config,
    ]);
    assert_eq!(code, 0, "{stderr}");
    let lines: Vec<serde_json::Value> = stdout.lines().map(json).collect();
    assert!((2..=5).contains(&lines.len()), "{stdout}");
    let v = &lines[0];
    assert_eq!(v["drives_powered"], true, "{v}");
    assert_eq!(v["e_stopped"], false, "{v}");
    assert_eq!(v["mode"], "auto", "{v}");
    assert_eq!(v["allows_motion"], true, "{v}");
    assert_eq!(v["uframe"], 8);
    let p = pose(&config);
    assert!(
        (p[0] - 400.0).abs() < 0.2 && p[1].abs() < 0.2 && (p[2] - 50.0).abs() < 0.2,
        "{p:?}"
    );
    assert!((p[3] - 180.0).abs() < 0.01, "{p:?}");
    let (code, stdout, _) = palpate(&["robot", "status", "--duration", "0.2", "--config", &config]);
    assert_eq!(code, 0);
    assert!(
        stdout.contains("x mm") && stdout.contains("400.000"),
        "{stdout}"
    );
    assert!(
        stdout.contains("50.000") && stdout.contains("auto"),
        "{stdout}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn status_ends_cleanly_on_ctrl_c() {
    let (_mock, dir, config) = setup("robot-sigint", "");
    let (code, stdout) = interrupt_when(&["robot", "status", "--config", &config], "auto");
    assert_eq!(code, 0, "{stdout}");
    assert!(
        stdout
            .lines()
            .last()
            .unwrap_or_default()
            .contains("(ended by Ctrl-C)"),
        "{stdout}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn ping_measures_round_trips_and_the_heartbeat() {
    let (_mock, dir, config) = setup("robot-ping", "");
    let (code, stdout, stderr) = palpate(&[
        "--json",
        "robot",
        "ping",
        "--count",
        "8",
        "--interval-ms",
        "40",
        "--config",
        &config,
    ]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let v = json(&stdout);
    assert_eq!(v["sent"], 8, "{v}");
    assert_eq!(v["answered"], 8, "{v}");
    let p50 = v["rtt_p50_ms"].as_f64().expect("p50");
    let p99 = v["rtt_p99_ms"].as_f64().expect("p99");
    assert!(p50 > 0.0 && p50 <= p99 && p99 < 300.0, "{v}");
    assert!(
        v["heartbeats"]["received"].as_u64().unwrap_or(0) >= 1,
        "{v}"
    );
    assert_eq!(v["heartbeats"]["seq_gaps"], 0, "{v}");
    assert_eq!(v["reconnects"], 0, "{v}");
    assert!(v["latched"].is_null(), "{v}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn jog_moves_only_with_arm_and_then_1_mm_up() {
    let (_mock, dir, config) = setup("robot-jog", "");
    let start = pose(&config);
    // Without --arm: the plan and every PC-side check, and nothing moves.
    let (code, stdout, stderr) = palpate(&["robot", "jog", "--dz", "1", "--config", &config]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(stdout.contains("not armed: nothing was moved"), "{stdout}");
    assert!(
        stdout.contains("safety monitor") && stdout.contains("adapter envelope"),
        "{stdout}"
    );
    let (code, stdout, _) = palpate(&["--json", "robot", "jog", "--dz", "1", "--config", &config]);
    assert_eq!(code, 0);
    let v = json(&stdout);
    assert_eq!(v["armed"], false, "{v}");
    assert_eq!(v["moved"], false, "{v}");
    let after = pose(&config);
    assert!(
        (after[2] - start[2]).abs() < 1e-3,
        "unarmed: {start:?} -> {after:?}"
    );
    // A config cannot arm: there is no such key.
    let (code, _, stderr) = {
        let armed = setup_config(&dir, &config, "arm = true\n");
        palpate(&["robot", "jog", "--dz", "1", "--config", &armed])
    };
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("`arm`"), "{stderr}");
    // With --arm: 1 mm up.
    let (code, stdout, stderr) = palpate(&[
        "--json", "robot", "jog", "--dz", "1", "--arm", "--config", &config,
    ]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let v = json(&stdout);
    assert_eq!(v["moved"], true, "{v}");
    let dz = v["displacement_mm"][2].as_f64().expect("dz");
    assert!((dz - 1.0).abs() < 0.2, "{v}");
    let after = pose(&config);
    assert!(
        (after[2] - start[2] - 1.0).abs() < 0.2,
        "{start:?} -> {after:?}"
    );
    assert!((after[0] - start[0]).abs() < 0.2 && (after[1] - start[1]).abs() < 0.2);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The config at `config` with `text` prepended (top-level keys), written beside it.
fn setup_config(dir: &std::path::Path, config: &str, text: &str) -> String {
    let body = std::fs::read_to_string(config).expect("config");
    let path = dir.join("extra.toml");
    std::fs::write(&path, format!("{text}{body}")).expect("write");
    path.to_str().expect("utf-8").to_owned()
}

#[test]
fn jogs_beyond_the_envelope_are_refused_at_exit_3_naming_the_limit() {
    let (_mock, dir, config) = setup("robot-refuse", "");
    let start = pose(&config);
    for (args, names) in [
        (&["--dz", "30"][..], &["geometry.step_max_mm", "25 mm"][..]),
        (
            &["--dz", "-20"][..],
            &["below the floor", "geometry.floor_below_surface_mm"][..],
        ),
        (
            &["--dx", "-3", "--speed", "100"][..],
            &["geometry.speed_max_mm_s"][..],
        ),
    ] {
        let mut all = vec!["robot", "jog", "--arm", "--config", config.as_str()];
        all.extend_from_slice(args);
        let (code, stdout, stderr) = palpate(&all);
        assert_eq!(code, 3, "{args:?}: {stdout}\n{stderr}");
        for name in names {
            assert!(stderr.contains(name), "{args:?}: no {name:?} in {stderr}");
        }
        assert!(stdout.contains("REFUSED"), "{stdout}");
    }
    let after = pose(&config);
    assert!(
        (0..3).all(|i| (after[i] - start[i]).abs() < 1e-3),
        "nothing moved: {start:?} -> {after:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_robot_programs_envelope_refuses_what_a_looser_pc_config_lets_through() {
    // The PC's step limit is 40 mm here; the robot (the mock, on the default geometry) allows 25.
    let (_mock, dir, config) = setup("robot-karel", "");
    let text = std::fs::read_to_string(&config).expect("config");
    assert!(text.contains("[geometry]\n"), "{text}");
    let text = text.replacen("[geometry]\n", "[geometry]\nstep_max_mm = 40.0\n", 1);
    std::fs::write(&config, text).expect("write");
    let start = pose(&config);
    let (code, stdout, stderr) =
        palpate(&["robot", "jog", "--dz", "30", "--arm", "--config", &config]);
    assert_eq!(code, 3, "{stdout}\n{stderr}");
    assert!(stderr.contains("the robot rejected the move"), "{stderr}");
    assert!(stderr.contains("step too long (reason 4)"), "{stderr}");
    let after = pose(&config);
    assert!((after[2] - start[2]).abs() < 1e-3, "{start:?} -> {after:?}");
    let _ = std::fs::remove_dir_all(&dir);
}
