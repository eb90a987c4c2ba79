//! The world against its real-time twin: `palpate demo`'s pair of trials for N seeds in the
//! virtual-time world and on the in-process emulators over loopback in real time, compared figure
//! by figure with the exact rank-sum test.
//!
//! ```sh
//! cargo run --release --example world_vs_loopback -- [trials] [preset] [first-seed] [json-out]
//! ```
//!
//! Defaults: 10 trials, `nodule-12`, seeds from 1. The real-time side takes about 70 s per seed;
//! `WORLD_ONLY=1` skips it.
//! Prints one line per trial and then the Markdown table of `docs/world.md`; with `json-out` it
//! also writes every trial's figures and the comparison as JSON.
use mock_hw::phantom::Preset;
use palpate::analysis::timing::{TrialTiming, compare, markdown_table};
use palpate::analysis::twin::{demo_cell, demo_world, loopback_pair, world_pair};

fn line(side: &str, t: &TrialTiming) {
    let opt = |v: Option<f64>| v.map_or_else(|| "–".into(), |v| format!("{v:.1}"));
    println!(
        "{side:<8} seed {:>3}: threshold {} kPa, window {} kPa (n {}), steps/it {:.2}, max depth {:.2} mm, contact z {} mm, move interval {} ms",
        t.seed,
        opt(t.threshold_kpa),
        opt(t.window_mean_kpa),
        t.window_n,
        t.steps_per_iteration,
        t.max_depth_mm,
        t.contact_z_mm
            .map_or_else(|| "–".into(), |z| format!("{z:.2}")),
        opt(t.move_interval_p50_ms),
    );
}

fn main() {
    let mut args = std::env::args().skip(1);
    let trials: u64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(10);
    let preset: Preset = args
        .next()
        .and_then(|a| a.parse().ok())
        .unwrap_or(Preset::Nodule12);
    let first: u64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(1);
    let json_out = args.next();
    let seeds: Vec<u64> = (first..first + trials).collect();

    let mut world = Vec::new();
    for &seed in &seeds {
        match world_pair(&demo_world(preset, seed)) {
            Ok(t) => {
                line("world", &t);
                world.push(t);
            }
            Err(e) => eprintln!("world_vs_loopback: {e}"),
        }
    }
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
    {
        Ok(r) => r,
        Err(e) => {
            eprintln!("world_vs_loopback: tokio runtime: {e}");
            std::process::exit(1);
        }
    };
    let mut loopback = Vec::new();
    let world_only = std::env::var_os("WORLD_ONLY").is_some();
    for &seed in seeds.iter().filter(|_| !world_only) {
        match runtime.block_on(loopback_pair(&demo_cell(seed), preset, seed)) {
            Ok(t) => {
                line("loopback", &t);
                loopback.push(t);
            }
            Err(e) => eprintln!("world_vs_loopback: {e}"),
        }
    }
    let rows = compare(&world, &loopback);
    println!(
        "\n{preset}, seeds {first}..={}:\n\n{}",
        first + trials - 1,
        markdown_table(&rows, "world", "loopback")
    );
    if let Some(path) = json_out {
        let doc = serde_json::json!({
            "preset": preset.to_string(),
            "seeds": seeds,
            "world": world,
            "loopback": loopback,
            "comparison": rows,
        });
        let text = serde_json::to_string_pretty(&doc).unwrap_or_default();
        if let Err(e) = std::fs::write(&path, text) {
            eprintln!("world_vs_loopback: {path}: {e}");
            std::process::exit(1);
        }
    }
}
