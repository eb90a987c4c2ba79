//! End to end: `palpate netft` (info, stream, bias, stats, record) through the binary against
//! `palpate mock` on free ports. The mock's Net F/T box streams at 1 kHz with the Nano17 SI-12-0.12
//! transducer model: noise at the rated resolution (1/320 N, 1/64 N·mm) on a gauge offset of
//! (0.12, -0.08, 0.25) N and (1.5, -0.9, 0.3) N·mm, calibration FT24093.

mod cli_common;

use cli_common::{interrupt_when, mcap_messages, palpate, spawn_mock, temp_dir};

fn json(text: &str) -> serde_json::Value {
    serde_json::from_str(text).unwrap_or_else(|e| panic!("{e}: {text}"))
}

#[test]
fn info_shows_the_mocks_calibration_and_the_granted_buffer() {
    let mock = spawn_mock();
    let dir = temp_dir("netft-info");
    let config = mock.write_config(&dir, "");
    let config = config.to_str().expect("utf-8 path");
    let (code, stdout, stderr) = palpate(&["netft", "info", "--config", config]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    for want in [
        "FT24093",
        "SI-12-0.12",
        "1000000 per N (force)",
        "1000 Hz",
        "from HTTP (netftapi2.xml)",
        "agrees with the configuration",
        "bytes granted",
        "palpate mock",
    ] {
        assert!(stdout.contains(want), "no {want:?} in:\n{stdout}");
    }
    let (code, stdout, _) = palpate(&["--json", "netft", "info", "--config", config]);
    assert_eq!(code, 0);
    let v = json(&stdout);
    assert_eq!(v["info"]["calibration_serial"], "FT24093", "{v}");
    assert_eq!(v["info"]["calibration_part"], "SI-12-0.12", "{v}");
    assert_eq!(v["config"]["scaling"]["counts_per_force"], 1_000_000, "{v}");
    assert_eq!(v["config"]["rdt_rate_hz"], 1000, "{v}");
    assert_eq!(v["calinfo"]["counts_per_torque"], 1_000_000, "{v}");
    assert!(v["rcvbuf_granted_bytes"].as_u64().unwrap_or(0) > 0, "{v}");
    // The same box by address and ports, without a config.
    let (code, stdout, stderr) = palpate(&[
        "netft",
        "info",
        "--box",
        "127.0.0.1",
        "--rdt-port",
        &mock.port("netft-rdt").to_string(),
        "--tcp-port",
        &mock.port("netft-tcp").to_string(),
        "--http-port",
        &mock.port("netft-http").to_string(),
    ]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(stdout.contains("FT24093"), "{stdout}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn stream_json_for_one_second_gives_about_1000_consecutive_samples() {
    let mock = spawn_mock();
    let dir = temp_dir("netft-stream");
    let config = mock.write_config(&dir, "");
    let (code, stdout, stderr) = palpate(&[
        "--json",
        "netft",
        "stream",
        "--duration",
        "1",
        "--config",
        config.to_str().expect("utf-8"),
    ]);
    assert_eq!(code, 0, "{stderr}");
    let lines: Vec<serde_json::Value> = stdout.lines().map(json).collect();
    let (summary, samples) = lines.split_last().expect("lines");
    assert!(
        (900..=1100).contains(&samples.len()),
        "{} samples in 1 s at 1 kHz",
        samples.len()
    );
    let seq: Vec<u64> = samples
        .iter()
        .map(|s| s["rdt_sequence"].as_u64().expect("rdt_sequence"))
        .collect();
    assert!(
        seq.windows(2).all(|w| w[1] == w[0] + 1),
        "consecutive rdt_sequence"
    );
    for s in samples {
        assert_eq!(s["wrench"].as_array().map(Vec::len), Some(6), "{s}");
        assert!(s["ft_sequence"].is_u64() && s["status"] == 0, "{s}");
    }
    assert_eq!(summary["command"], "netft stream", "{summary}");
    assert_eq!(summary["samples"].as_u64(), Some(samples.len() as u64));
    assert_eq!(summary["lost"], 0, "{summary}");
    assert_eq!(summary["duplicates"], 0, "{summary}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn stream_and_its_footer_end_cleanly_on_ctrl_c() {
    let mock = spawn_mock();
    let dir = temp_dir("netft-sigint");
    let config = mock.write_config(&dir, "");
    let (code, stdout) = interrupt_when(
        &[
            "netft",
            "stream",
            "--config",
            config.to_str().expect("utf-8"),
        ],
        "0x00000000",
    );
    assert_eq!(code, 0, "{stdout}");
    let footer = stdout.lines().last().unwrap_or_default();
    assert!(footer.contains("(ended by Ctrl-C)"), "{stdout}");
    assert!(footer.contains("lost 0, duplicate 0, late 0"), "{stdout}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn stats_sees_the_mocks_noise_at_the_nano17_resolution() {
    let mock = spawn_mock();
    let dir = temp_dir("netft-stats");
    let config = mock.write_config(&dir, "");
    let (code, stdout, stderr) = palpate(&[
        "--json",
        "netft",
        "stats",
        "--duration",
        "1.5",
        "--config",
        config.to_str().expect("utf-8"),
    ]);
    assert_eq!(code, 0, "{stderr}");
    let v = json(&stdout);
    let rate = v["rate_hz"].as_f64().expect("rate");
    assert!((900.0..=1100.0).contains(&rate), "{v}");
    assert_eq!(v["resolution"]["calibration"], "SI-12-0.12", "{v}");
    assert_eq!(v["resolution"]["assumed"], false, "{v}");
    assert_eq!(v["lost"], 0, "{v}");
    let offset = [0.12, -0.08, 0.25, 0.0015, -0.0009, 0.0003];
    let sd = [
        1.0 / 320.0,
        1.0 / 320.0,
        1.0 / 320.0,
        1.0 / 64_000.0,
        1.0 / 64_000.0,
        1.0 / 64_000.0,
    ];
    let axes = v["axes"].as_array().expect("axes");
    assert_eq!(axes.len(), 6);
    for (i, a) in axes.iter().enumerate() {
        let mean = a["mean"].as_f64().expect("mean");
        let measured = a["sd"].as_f64().expect("sd");
        assert!(
            (measured / sd[i] - 1.0).abs() < 0.2,
            "axis {i}: SD {measured} vs the configured {}",
            sd[i]
        );
        assert!(
            (mean - offset[i]).abs() < 4.0 * sd[i],
            "axis {i}: mean {mean} vs the offset {}",
            offset[i]
        );
        let ratio = a["sd_over_resolution"].as_f64().expect("ratio");
        assert!((0.8..1.2).contains(&ratio), "{a}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_device_bias_and_the_host_tare_zero_the_reading() {
    let mock = spawn_mock();
    let dir = temp_dir("netft-bias");
    let config = mock.write_config(&dir, "");
    let config = config.to_str().expect("utf-8");
    for extra in [&[][..], &["--host-tare"][..]] {
        let mut args = vec!["--json", "netft", "bias", "--config", config];
        args.extend_from_slice(extra);
        let (code, stdout, stderr) = palpate(&args);
        assert_eq!(code, 0, "{extra:?}: {stdout}\n{stderr}");
        let v = json(&stdout);
        let after: Vec<f64> = v["after"]
            .as_array()
            .expect("after")
            .iter()
            .filter_map(serde_json::Value::as_f64)
            .collect();
        assert!(after[..3].iter().all(|f| f.abs() < 0.02), "{extra:?}: {v}");
        assert!(after[3..].iter().all(|t| t.abs() < 1e-4), "{extra:?}: {v}");
        assert!(v["samples_after"].as_u64().unwrap_or(0) > 100, "{v}");
        if extra.is_empty() {
            // The box was offset before its first bias.
            let before = v["before"][2].as_f64().expect("Fz before");
            assert!((before - 0.25).abs() < 0.02, "{v}");
            assert_eq!(v["method"], "device");
        } else {
            assert_eq!(v["method"], "host");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn record_writes_the_force_channel_and_a_csv_row_per_sample() {
    let mock = spawn_mock();
    let dir = temp_dir("netft-record");
    let config = mock.write_config(&dir, "");
    let out = dir.join("rec").join("bench.mcap");
    let (code, stdout, stderr) = palpate(&[
        "--json",
        "netft",
        "record",
        "--duration",
        "0.5",
        "--out",
        out.to_str().expect("utf-8"),
        "--config",
        config.to_str().expect("utf-8"),
    ]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let v = json(&stdout);
    let samples = v["samples"].as_u64().expect("samples");
    assert!((400..=600).contains(&samples), "{v}");
    let messages = mcap_messages(&out);
    let forces = messages.iter().filter(|(t, _)| t == "/netft/force").count();
    assert_eq!(
        forces as u64, samples,
        "one /netft/force message per sample"
    );
    assert!(
        messages.iter().any(|(t, _)| t == "/raw/netft/rx"),
        "the raw datagrams are recorded"
    );
    let csv = std::fs::read_to_string(dir.join("rec").join("bench.csv")).expect("csv");
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("t_s,rdt_sequence,ft_sequence,status,fx_n,fy_n,fz_n,tx_nm,ty_nm,tz_nm,normal_force_n")
    );
    assert_eq!(lines.count() as u64, samples);
    // fit-ar reads the recording like a trial's.
    let (code, stdout, stderr) = palpate(&["fit-ar", out.to_str().expect("utf-8")]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(stdout.contains("/netft/force"), "{stdout}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_arguments_exit_2_and_an_unreachable_box_exits_4() {
    for args in [
        &["netft", "info"][..],
        &["netft", "info", "--config", "x.toml", "--box", "127.0.0.1"][..],
        &["netft", "info", "--config", "x.toml", "--rdt-port", "1"][..],
        &["netft", "stream", "--box", "127.0.0.1", "--duration", "-1"][..],
        &["netft", "stats", "--box", "127.0.0.1", "--duration", "nan"][..],
        &[
            "netft",
            "record",
            "--box",
            "127.0.0.1",
            "--duration",
            "1",
            "--out",
            "x.txt",
        ][..],
    ] {
        let (code, stdout, stderr) = palpate(args);
        assert_eq!(code, 2, "{args:?}: {stdout}\n{stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
    // Nothing listens on these ports (bound and closed again).
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
        .to_string();
    let (code, _, stderr) = palpate(&[
        "netft",
        "info",
        "--box",
        "127.0.0.1",
        "--http-port",
        &port,
        "--tcp-port",
        &port,
    ]);
    assert_eq!(code, 4, "{stderr}");
    assert!(
        stderr.contains("HTTP") && stderr.contains("READCALINFO"),
        "{stderr}"
    );
}
