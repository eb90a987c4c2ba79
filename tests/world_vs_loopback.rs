//! The world predicts the loopback run: `palpate demo`'s pair of trials for a few seeds in the
//! virtual-time world and on the in-process emulators in real time, compared figure by figure with
//! the exact rank-sum test (`docs/world.md`). Ignored by default: the real-time side takes about
//! 90 s per seed. Run it with
//!
//! ```sh
//! cargo test --release --test world_vs_loopback -- --ignored --nocapture
//! ```
//!
//! `cargo run --release --example world_vs_loopback` prints the full ten-seed table.

use mock_hw::phantom::Preset;
use palpate::analysis::timing::{compare, markdown_table};
use palpate::analysis::twin::{demo_cell, demo_world, loopback_pair, world_pair};

/// The figures the world must predict. The sample-gap percentile is left out on purpose: it
/// measures how the host schedules the emulator and the runner (a loaded machine shows
/// millisecond gaps), which the world's default clean sensor link does not model.
const PREDICTED: &[&str] = &[
    "threshold_kpa",
    "window_mean_kpa",
    "contact_z_mm",
    "static_contact_z_mm",
    "steps_per_iteration",
    "max_depth_mm",
    "move_interval_p50_ms",
    "state_interval_p50_ms",
];

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "real time: about 90 s per seed"]
async fn the_world_predicts_the_loopback_run() {
    let seeds: Vec<u64> = (1..=5).collect();
    let world: Vec<_> = seeds
        .iter()
        .map(|&s| world_pair(&demo_world(Preset::Nodule12, s)).expect("world pair"))
        .collect();
    let mut loopback = Vec::new();
    for &seed in &seeds {
        loopback.push(
            loopback_pair(&demo_cell(seed), Preset::Nodule12, seed)
                .await
                .expect("loopback pair"),
        );
    }
    let rows = compare(&world, &loopback);
    println!("{}", markdown_table(&rows, "world", "loopback"));
    for row in rows.iter().filter(|r| PREDICTED.contains(&r.metric)) {
        // With 5 against 5, p < 0.01 needs the two sets fully apart.
        let p = row.p_two_sided.unwrap_or(1.0);
        assert!(
            p >= 0.01,
            "{}: the world and loopback differ: {row:?}",
            row.metric
        );
    }
}
