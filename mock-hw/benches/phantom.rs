//! Phantom and transducer throughput. Prints force evaluations per second and the phantom time
//! of a full 60 s trial at 1 kHz, in the relaxing `tissue` material (the dearer path: the default
//! `silicone` skips the relaxation update). Run: `cargo bench -p palpate-mock-hw --bench phantom`.

use std::hint::black_box;
use std::time::Instant;

use palpate_mock_hw::phantom::{
    Load, Material, Phantom, Preset, ProbePosition, Transducer, TransducerConfig,
};

const RATE_HZ: f64 = 1000.0;
const TRIAL_S: f64 = 60.0;

/// A palpation-like trajectory: slow depth modulation between 1 and 6 mm plus ±1 mm at 1.8 Hz.
fn probe(t: f64) -> ProbePosition {
    let tau = std::f64::consts::TAU;
    ProbePosition {
        x_mm: (tau * 1.8 * t).sin(),
        y_mm: 0.0,
        depth_mm: 3.5 + 2.5 * (tau * 0.1 * t).sin(),
    }
}

fn trial(phantom: &mut Phantom, samples: &[(f64, ProbePosition)]) -> f64 {
    phantom.reset();
    let mut acc = 0.0;
    for &(t, p) in samples {
        let w = phantom.step(black_box(t), black_box(p));
        acc += w.fz_n + w.fx_n;
    }
    acc
}

fn main() {
    let n = (TRIAL_S * RATE_HZ) as usize;
    let samples: Vec<(f64, ProbePosition)> = (0..n)
        .map(|i| {
            let t = i as f64 / RATE_HZ;
            (t, probe(t))
        })
        .collect();
    let repeats = 100;
    println!("phantom step, 60 s trial at 1 kHz ({n} steps), {repeats} trials per preset:");
    for preset in Preset::ALL {
        let mut phantom =
            Phantom::new(preset.phantom(Material::Tissue)).expect("presets are valid");
        black_box(trial(&mut phantom, &samples)); // warm-up
        let start = Instant::now();
        let mut sink = 0.0;
        for _ in 0..repeats {
            sink += trial(&mut phantom, &samples);
        }
        let elapsed = start.elapsed().as_secs_f64();
        black_box(sink);
        let evals = (n * repeats) as f64;
        println!(
            "  {preset:>9}: {:7.1} M evals/s, {:6.1} ns/eval, {:6.3} ms phantom time per trial",
            evals / elapsed / 1e6,
            elapsed / evals * 1e9,
            elapsed / repeats as f64 * 1e3,
        );
    }

    let phantom = Phantom::new(Preset::Nodule9.phantom(Material::Tissue)).expect("valid");
    let start = Instant::now();
    let mut sink = 0.0;
    for _ in 0..repeats {
        for &(_, p) in &samples {
            sink += phantom.elastic_force_n(black_box(p));
        }
    }
    let elapsed = start.elapsed().as_secs_f64();
    black_box(sink);
    let evals = (n * repeats) as f64;
    println!(
        "pure elastic_force_n (nodule-9): {:7.1} M evals/s",
        evals / elapsed / 1e6
    );

    let mut sensor = Transducer::new(TransducerConfig::NANO17_SI_12_0_12, 1);
    let load = Load {
        force_n: [0.1, 0.2, 3.0],
        torque_nmm: [1.0, 2.0, 0.5],
    };
    let start = Instant::now();
    let mut sink = 0.0;
    for &(t, _) in &samples {
        for _ in 0..10 {
            sink += sensor.sample(black_box(t), black_box(&load)).force_n[2];
        }
    }
    let elapsed = start.elapsed().as_secs_f64();
    black_box(sink);
    println!(
        "transducer sample (6 axes, noise): {:7.1} M samples/s",
        (n * 10) as f64 / elapsed / 1e6
    );
}
