//! `palpate phantom curve` and `palpate phantom fit` through the binary: the curve against the
//! phantom computed here, the material and hold options, the argument checks, the SVG; the fit's
//! recovery of a world phantom with known parameters from its recordings, and its errors.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use controller::Mode;
use mock_hw::phantom::{
    Material, Phantom, PhantomConfig, Preset, ProbePosition, PronyTerm, Viscoelastic,
};
use palpate::rt::recording::{ForceRecord, Recorder, RecorderOptions};
use palpate::sim::world::{World, WorldConfig};
use serde_json::Value;

const BIN: &str = env!("CARGO_BIN_EXE_palpate");

fn palpate(args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .env_remove("PALPATE_SEED")
        .output()
        .expect("run palpate")
}

fn json_of(out: &Output) -> Value {
    assert!(
        out.status.success(),
        "exit {:?}: {}",
        out.status.code(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

fn numbers(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("an array")
        .iter()
        .map(|x| x.as_f64().expect("a number"))
        .collect()
}

fn temp_dir(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("palpate-cli-phantom-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// E = 3F(1 + ν)/(8·d·√(r·d)) with ν = 0.5, r = 4 mm, in kPa (the paper's Eq. 2, written out).
fn eq2_kpa(force_n: f64, depth_mm: f64) -> f64 {
    3.0 * force_n * 1.5 / (8.0 * depth_mm * (4.0 * depth_mm).sqrt()) * 1000.0
}

fn elastic_forces(config: PhantomConfig, offset_mm: f64, depths: &[f64]) -> Vec<f64> {
    let phantom = Phantom::new(config).unwrap();
    depths
        .iter()
        .map(|&d| {
            phantom.elastic_force_n(ProbePosition {
                x_mm: offset_mm,
                y_mm: 0.0,
                depth_mm: d,
            })
        })
        .collect()
}

#[test]
fn the_curve_is_the_phantoms_elastic_force_and_its_eq2_stiffness() {
    let depths = [0.5, 1.0, 2.0, 4.0, 5.5];
    let out = palpate(&[
        "phantom",
        "curve",
        "--location",
        "nodule-12",
        "--offset-mm",
        "1.5",
        "--depths",
        "0.5,1,2,4,5.5",
        "--json",
    ]);
    let v = json_of(&out);
    assert_eq!(v["location"], "nodule-12");
    assert_eq!(v["offset_mm"].as_f64(), Some(1.5));
    assert_eq!(numbers(&v["depth_mm"]), depths);
    let expected = elastic_forces(Preset::Nodule12.phantom(Material::Silicone), 1.5, &depths);
    let got = numbers(&v["force_n"]);
    let stiffness = numbers(&v["stiffness_kpa"]);
    for i in 0..depths.len() {
        assert!(
            (got[i] - expected[i]).abs() <= 1e-12 * expected[i],
            "depth {}: {} vs {}",
            depths[i],
            got[i],
            expected[i]
        );
        let e = eq2_kpa(expected[i], depths[i]);
        assert!(
            (stiffness[i] - e).abs() <= 1e-9 * e,
            "{} vs {e}",
            stiffness[i]
        );
    }
    // Past the nodule's top (5 mm) the nodule stiffens the phantom against plain silicone.
    let plain = elastic_forces(Preset::None.phantom(Material::Silicone), 1.5, &[5.5])[0];
    assert!(got[4] > plain, "{} vs plain {plain}", got[4]);
    // The default depths: 0.25 to 6 mm.
    let v = json_of(&palpate(&["phantom", "curve", "--json"]));
    let d = numbers(&v["depth_mm"]);
    assert_eq!(d.len(), 24);
    assert!((d[0] - 0.25).abs() < 1e-12 && (d[23] - 6.0).abs() < 1e-12);
    assert_eq!(
        v["location"], "none",
        "the default configuration's first location"
    );
}

#[test]
fn the_material_changes_the_curve_and_a_hold_relaxes_it_by_psi() {
    let depths = [1.0, 3.0, 5.0];
    let run = |extra: &[&str]| {
        let mut args = vec![
            "phantom",
            "curve",
            "--location",
            "nodule-9",
            "--depths",
            "1,3,5",
            "--json",
        ];
        args.extend_from_slice(extra);
        numbers(&json_of(&palpate(&args))["force_n"])
    };
    let silicone = run(&[]);
    let silicone_held = run(&["--hold-s", "10"]);
    let elastic_held = run(&["--set", "phantom.material=elastic", "--hold-s", "10"]);
    let tissue = run(&["--set", "phantom.material=tissue"]);
    // ψ(10 s) of the silicone's three arms, from its published constants (g = 0.33, 0.48, 0.13
    // at 0.1, 1, 10 s relative to the long-term modulus, renormalised to the instantaneous force).
    let g = [0.33_f64, 0.48, 0.13];
    let tau = [0.1_f64, 1.0, 10.0];
    let sum: f64 = g.iter().sum();
    let psi: f64 = 1.0
        - g.iter()
            .zip(tau)
            .map(|(g, t)| g / (1.0 + sum) * (1.0 - (-10.0 / t).exp()))
            .sum::<f64>();
    assert!((psi - 0.540).abs() < 0.002, "ψ(10 s) = {psi}");
    let tissue_expected = elastic_forces(Preset::Nodule9.phantom(Material::Tissue), 0.0, &depths);
    for i in 0..depths.len() {
        assert!(
            (silicone_held[i] - psi * silicone[i]).abs() < 1e-9,
            "{} vs ψ·{}",
            silicone_held[i],
            silicone[i]
        );
        // The elastic material does not relax: held or not, the same force as the silicone's
        // instantaneous one (the same moduli).
        assert!((elastic_held[i] - silicone[i]).abs() < 1e-12 * silicone[i]);
        assert!((tissue[i] - tissue_expected[i]).abs() < 1e-12 * tissue_expected[i]);
    }
    // The tissue's nodules are stiffer (K = 3 against 2.80).
    assert!(tissue[2] > silicone[2]);
}

#[test]
fn bad_depths_and_keys_exit_2_naming_what_is_wrong() {
    for (depths, words) in [
        ("1,2,abc", "entry 3"),
        ("1,nan", "entry 2"),
        ("0.5,-1", "negative"),
        ("1,3,2", "must increase"),
    ] {
        let out = palpate(&["phantom", "curve", "--depths", depths]);
        assert_eq!(out.status.code(), Some(2), "--depths {depths}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("--depths") && err.contains(words),
            "{depths}: {err}"
        );
    }
    let out = palpate(&["phantom", "curve", "--set", "phantom.modulus=3"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("phantom.modulus"));
    let out = palpate(&["phantom", "curve", "--location", "nodule-7"]);
    assert_eq!(out.status.code(), Some(2));
}

/// Every element opened is closed, in order (comments, declarations and self-closing tags aside).
fn well_formed(svg: &str) -> Result<usize, String> {
    let mut stack: Vec<String> = Vec::new();
    let mut elements = 0;
    let mut rest = svg;
    while let Some(start) = rest.find('<') {
        rest = &rest[start..];
        if rest.starts_with("<!--") {
            let end = rest.find("-->").ok_or("an unclosed comment")?;
            rest = &rest[end + 3..];
            continue;
        }
        let end = rest.find('>').ok_or("an unclosed tag")?;
        let tag = &rest[1..end];
        rest = &rest[end + 1..];
        if tag.starts_with('?') || tag.starts_with('!') {
            continue;
        }
        if let Some(name) = tag.strip_prefix('/') {
            let open = stack.pop().ok_or(format!("</{name}> closes nothing"))?;
            if open != name.trim() {
                return Err(format!("<{open}> closed by </{name}>"));
            }
        } else {
            elements += 1;
            let name: String = tag
                .chars()
                .take_while(|c| !c.is_whitespace() && *c != '/')
                .collect();
            if !tag.ends_with('/') {
                stack.push(name);
            }
        }
    }
    if stack.is_empty() {
        Ok(elements)
    } else {
        Err(format!("unclosed: {stack:?}"))
    }
}

#[test]
fn the_svg_is_written_and_well_formed() {
    let dir = temp_dir("svg");
    let path = dir.join("curve.svg");
    let out = palpate(&[
        "phantom",
        "curve",
        "--location",
        "nodule-6",
        "--svg",
        path.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("depth_mm") && text.contains("stiffness_kpa"),
        "{text}"
    );
    assert_eq!(
        text.lines().count(),
        2 + 24 + 1,
        "header, 24 rows, the plot line: {text}"
    );
    let svg = std::fs::read_to_string(&path).unwrap();
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    let elements = well_formed(&svg).unwrap();
    assert!(elements > 20, "{elements} elements");
    assert!(svg.contains("Force against depth") && svg.contains("Stiffness index against depth"));
    assert!(
        svg.contains("<polyline") || svg.contains("<path"),
        "a line is drawn"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The phantom the recovery recordings are made in: 25 kPa, arms unlike the default's.
fn known_phantom() -> PhantomConfig {
    let mut c = Preset::None.phantom(Material::Silicone);
    c.block.modulus_kpa = 25.0;
    c.viscoelastic = Viscoelastic {
        terms: [
            PronyTerm {
                fraction: 0.25,
                time_s: 0.1,
            },
            PronyTerm {
                fraction: 0.12,
                time_s: 1.0,
            },
            PronyTerm {
                fraction: 0.10,
                time_s: 10.0,
            },
        ],
    };
    c
}

/// A static trial of the world in `phantom`, to `depth_mm`, held `settle_ms`, recorded to
/// `DIR/NAME.mcap`.
fn record_static(dir: &Path, name: &str, seed: u64, depth_mm: f64, settle_ms: f64) -> PathBuf {
    let mut config = WorldConfig {
        seed,
        preset: Preset::None,
        phantom: Some(known_phantom()),
        ..WorldConfig::default()
    };
    let c = &mut config.session.controller;
    c.static_indentation.depth_mm = depth_mm;
    c.static_indentation.settle_ms = settle_ms;
    c.ar.seed = seed;
    let mut world = World::new(config, Mode::Static).unwrap();
    let mut recorder = Recorder::create(
        dir,
        name,
        RecorderOptions {
            raw_bytes: false,
            ..RecorderOptions::default()
        },
    )
    .unwrap();
    let report = world.run(&mut recorder);
    assert!(report.outcome.is_some(), "{name}: the trial ended");
    recorder.finish().unwrap().mcap
}

#[test]
fn a_fit_recovers_the_world_phantom_from_its_recordings() {
    let dir = temp_dir("recovery");
    let files: Vec<PathBuf> = [(1, 3.0), (2, 4.0), (3, 5.0)]
        .iter()
        .map(|&(seed, depth)| {
            record_static(&dir, &format!("static-{depth}"), seed, depth, 30_000.0)
        })
        .collect();
    let toml_path = dir.join("fitted.toml");
    let mut args = vec![
        "phantom",
        "fit",
        "--json",
        "--out",
        toml_path.to_str().unwrap(),
    ];
    args.extend(files.iter().map(|p| p.to_str().unwrap()));
    let v = json_of(&palpate(&args));
    eprintln!("{}", serde_json::to_string_pretty(&v).unwrap());
    assert_eq!(v["recordings"].as_u64(), Some(3));
    let modulus = v["modulus_kpa"]["value"].as_f64().unwrap();
    assert!(
        (modulus - 25.0).abs() <= 0.05 * 25.0,
        "modulus {modulus} kPa, true 25"
    );
    assert!(v["modulus_kpa"]["sd"].as_f64().unwrap() > 0.0);
    let arms = v["relaxation"].as_array().unwrap();
    assert_eq!(arms.len(), 3, "a 30 s hold identifies every arm");
    for (arm, (tau, fraction)) in arms.iter().zip([(0.1, 0.25), (1.0, 0.12), (10.0, 0.10)]) {
        assert_eq!(arm["tau_s"].as_f64(), Some(tau));
        let f = arm["fraction"].as_f64().unwrap();
        assert!(
            (f - fraction).abs() <= 0.05,
            "τ = {tau} s: fraction {f}, true {fraction}"
        );
    }
    assert!(
        v["residual_n"].as_f64().unwrap() < 0.02,
        "{}",
        v["residual_n"]
    );
    let delay_ms = v["state_delay_ms"]["value"].as_f64().unwrap();
    assert!(delay_ms.abs() < 30.0, "robot-state delay {delay_ms} ms");
    let thickness = v["thickness_mm"]["value"]
        .as_f64()
        .expect("three depths: the thickness is fitted");
    // The layer term is a small correction at these depths (χ ≤ 0.11): a loose check.
    assert!(
        (thickness - 40.0).abs() <= 0.25 * 40.0,
        "thickness {thickness} mm, true 40"
    );
    // The section reads back as the world's configuration.
    let out = palpate(&[
        "experiment",
        "--config-file",
        toml_path.to_str().unwrap(),
        "--print-config",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let printed: toml::Table = toml::from_str(&String::from_utf8_lossy(&out.stdout)).unwrap();
    let read_back = printed["phantom"]["modulus_kpa"].as_float().unwrap();
    assert!(
        (read_back - modulus).abs() < 1e-3,
        "{read_back} vs {modulus}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_short_hold_drops_the_slow_arm_and_one_depth_leaves_the_thickness_unfitted() {
    let dir = temp_dir("short-hold");
    let file = record_static(&dir, "static", 7, 5.0, 1000.0);
    let v = json_of(&palpate(&[
        "phantom",
        "fit",
        "--json",
        file.to_str().unwrap(),
    ]));
    let arms = v["relaxation"].as_array().unwrap();
    assert_eq!(arms.len(), 2, "{v}");
    let dropped = v["dropped_arms"].as_array().unwrap();
    assert_eq!(dropped.len(), 1);
    assert_eq!(dropped[0]["tau_s"].as_f64(), Some(10.0));
    assert!(v["thickness_mm"].is_null());
    assert_eq!(v["model_thickness_mm"].as_f64(), Some(40.0));
    let held = json_of(&palpate(&[
        "phantom",
        "fit",
        "--json",
        "--thickness-mm",
        "30",
        file.to_str().unwrap(),
    ]));
    assert!(held["thickness_mm"].is_null());
    assert_eq!(held["model_thickness_mm"].as_f64(), Some(30.0));
    assert!(held["thickness_note"].as_str().unwrap().contains("30"));
    let out = palpate(&["phantom", "fit", file.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("dropped") && text.contains("[phantom]"),
        "{text}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_file_that_is_not_mcap_or_holds_no_static_indentation_is_a_clear_error() {
    let dir = temp_dir("errors");
    let text = dir.join("notes.mcap");
    std::fs::write(&text, "iteration,t_s\n0,0.0\n").unwrap();
    let out = palpate(&["phantom", "fit", text.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("notes.mcap") && err.contains("not an MCAP file"),
        "{err}"
    );
    // A truncated recording.
    let good = record_static(&dir, "whole", 3, 5.0, 1000.0);
    let bytes = std::fs::read(&good).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let out = palpate(&["phantom", "fit", cut.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("cut.mcap") && err.contains("MCAP"), "{err}");
    // A sensor-only recording: force samples, no trial.
    let mut recorder = Recorder::create(&dir, "sensor", RecorderOptions::default()).unwrap();
    for i in 0..100_u32 {
        recorder.force(
            std::time::Duration::from_millis(u64::from(i)),
            &ForceRecord {
                fx_n: 0.0,
                fy_n: 0.0,
                fz_n: 0.1,
                tx_nm: 0.0,
                ty_nm: 0.0,
                tz_nm: 0.0,
                normal_force_n: 0.1,
                rdt_sequence: i + 1,
                ft_sequence: i,
                status: 0,
            },
        );
    }
    let sensor = recorder.finish().unwrap().mcap;
    let out = palpate(&["phantom", "fit", sensor.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("sensor.mcap")
            && err.contains("no static indentation")
            && err.contains("static_result"),
        "{err}"
    );
    let out = palpate(&["phantom", "fit", "--tau-s", "0.1,x", good.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("entry 2"));
    let _ = std::fs::remove_dir_all(&dir);
}
