//! Runs autonomous world trials in a loop, for profiling (`cargo run --release --example world_profile [n] [threshold_kpa]`).
//!
//! Prints each trial's seed, simulated seconds, loop steps, trace items and trace hash, then the
//! total real-time factor.
use controller::Mode;
use palpate::trace::NullSink;
use palpate::world::{World, WorldConfig};

fn main() {
    let n: u32 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(5);
    let threshold_kpa: f64 = std::env::args()
        .nth(2)
        .and_then(|a| a.parse().ok())
        .unwrap_or(53.0);
    let quiet = std::env::var_os("QUIET").is_some();
    let t0 = std::time::Instant::now();
    let mut sim = 0.0;
    for seed in 0..n {
        let config = WorldConfig {
            seed: u64::from(seed),
            ..WorldConfig::default()
        };
        let mut w = World::new(config, Mode::Autonomous { threshold_kpa }).unwrap();
        let r = w.run(&mut NullSink);
        if !quiet {
            println!(
                "seed {seed}: {:.3} s, {} steps, {} items, hash {:016x}",
                r.sim_s, r.steps, r.trace_items, r.trace_hash
            );
        }
        sim += r.sim_s;
    }
    let wall = t0.elapsed().as_secs_f64();
    println!(
        "{n} trials, {sim:.1} s simulated in {wall:.3} s wall: {:.0}x real time",
        sim / wall
    );
}
