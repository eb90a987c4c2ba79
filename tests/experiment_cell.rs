//! `palpate experiment --config`: the paper's protocol in real time against `palpate mock` (a
//! subprocess on loopback), one trial at a time, with a site per location.

mod cli_common;

use std::process::Command;

use cli_common::{BIN, mcap_messages, spawn_mock, temp_dir};

const SITES: &str = r#"
[experiment.sites_mm]
"nodule-12" = [400.0, 0.0, 40.0]
none = [410.0, 0.0, 40.0]
"#;

#[test]
fn the_protocol_runs_against_palpate_mock_and_every_trial_replays() {
    let mock = spawn_mock();
    let dir = temp_dir("experiment-cell");
    let config = mock.write_config(&dir, SITES);
    let out = dir.join("report");
    let run = Command::new(BIN)
        .args([
            "--json",
            "experiment",
            "--trials",
            "1",
            "--locations",
            "12,none",
            "--window-s",
            "2",
            "--config",
        ])
        .arg(&config)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("run experiment");
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(0), "{stdout}\n{stderr}");
    let summary: serde_json::Value = serde_json::from_str(&stdout).expect("--json is JSON");
    assert_eq!(summary["runner"], "cell", "{summary}");
    assert_eq!(
        summary["threads"], 1,
        "one trial at a time on a cell: {summary}"
    );

    let text = std::fs::read_to_string(out.join("report.json")).expect("report.json");
    let report: serde_json::Value = serde_json::from_str(&text).expect("report.json is JSON");
    let locations = report["locations"].as_array().expect("locations");
    assert_eq!(locations.len(), 2, "{report}");
    for location in locations {
        let name = location["location"].as_str().expect("a name");
        let statics = location["static_stiffness_kpa"].as_array().expect("static");
        assert_eq!(statics.len(), 1, "{name}: {location}");
        let k = statics[0].as_f64().expect("a stiffness");
        assert!(k > 1.0 && k < 1000.0, "{name}: {k} kPa");
    }
    // Every trial says what its links delivered, how it ended on the robot side and where its
    // recording is; the recording holds exactly the force samples the session was delivered.
    for location in locations {
        for trial in location["static_trials"]
            .as_array()
            .into_iter()
            .chain(location["autonomous_trials"].as_array())
            .flatten()
        {
            let cell = &trial["cell"];
            let samples = cell["samples"].as_u64().expect("cell.samples");
            let datagrams = cell["datagrams"].as_u64().expect("cell.datagrams");
            assert!(samples > 1000, "a trial of seconds at 1 kHz: {cell}");
            assert!(
                datagrams >= samples,
                "one record per datagram, none delivered twice: {cell}"
            );
            assert_eq!(cell["last_move"], "retract", "{cell}");
            assert_eq!(cell["retract_confirmed"], true, "{cell}");
            assert!(cell["moves"].as_u64().expect("cell.moves") > 2, "{cell}");
            let recording = out.join(cell["recording"].as_str().expect("cell.recording"));
            let forces = mcap_messages(&recording)
                .iter()
                .filter(|(topic, _)| topic == "/netft/force")
                .count() as u64;
            assert_eq!(forces, samples, "{}", recording.display());
        }
    }
    for name in [
        "nodule-12-static-0",
        "nodule-12-autonomous-0",
        "none-static-0",
        "none-autonomous-0",
    ] {
        let mcap = out.join("trials").join(format!("{name}.mcap"));
        assert!(mcap.exists(), "{}", mcap.display());
        let replay = Command::new(BIN)
            .arg("replay")
            .arg(&mcap)
            .output()
            .expect("replay");
        assert_eq!(
            replay.status.code(),
            Some(0),
            "{name}: {}",
            String::from_utf8_lossy(&replay.stdout)
        );
    }
    assert!(out.join("fig6.svg").exists());
    let md = std::fs::read_to_string(out.join("report.md")).expect("report.md");
    assert!(md.contains("real time"), "{md}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn two_locations_without_sites_are_refused_naming_the_table() {
    let mock = spawn_mock();
    let dir = temp_dir("experiment-cell-nosites");
    let config = mock.write_config(&dir, "");
    let run = Command::new(BIN)
        .args([
            "experiment",
            "--trials",
            "1",
            "--locations",
            "12,none",
            "--config",
        ])
        .arg(&config)
        .arg("--out")
        .arg(dir.join("report"))
        .output()
        .expect("run experiment");
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("experiment.sites_mm"), "{stderr}");
    assert!(stderr.contains("nodule-12"), "{stderr}");
    assert!(!dir.join("report").join("trials").exists(), "nothing ran");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_site_with_a_bad_location_name_is_a_config_error() {
    let mock = spawn_mock();
    let dir = temp_dir("experiment-cell-badsite");
    let config = mock.write_config(
        &dir,
        "[experiment.sites_mm]\nnodule-7 = [400.0, 0.0, 40.0]\n",
    );
    let run = Command::new(BIN)
        .args([
            "experiment",
            "--trials",
            "1",
            "--locations",
            "12",
            "--config",
        ])
        .arg(&config)
        .arg("--out")
        .arg(dir.join("report"))
        .output()
        .expect("run experiment");
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("experiment.sites_mm.nodule-7"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}
