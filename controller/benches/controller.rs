//! `cargo bench -p palpate-controller`: prints controller throughput.
//!
//! "Controller iterations" = one `handle` call followed by draining `poll()` until `None`, i.e. one turn of the
//! run loop of the crate contract, on a trial in the autonomous loop (force samples at 1 kHz of virtual time, a
//! robot that completes every move 1 ms after it is commanded, F = k·d^1.5 tissue at 20 kPa). Also printed: AR
//! loop iterations (120 ms budgets) per wall-clock second, and the AR and Hertz kernels alone.
//!
//! A hand-written `harness = false` main (not criterion) so that it prints exactly the figures the project claims.

use std::hint::black_box;
use std::time::Instant;

use palpate_controller::{
    ArModel, ArSign, Command, Config, Controller, Event, Input, Mode, Output, Phase, Timestamp,
    hertz_modulus_kpa,
};

const K_20KPA: f64 = 4.0 / 3.0 * 0.02 / 0.75 * 2.0;

struct Bench {
    c: Controller,
    t_ms: u64,
    z_mm: f64,
    pending: Option<(u64, u32, f64)>,
    iterations: u64,
    outputs: u64,
}

impl Bench {
    fn new() -> Self {
        let mut cfg = Config::default();
        cfg.geometry.start_mm = [0.0, 0.0, 1.0];
        cfg.contact.approach_step_mm = 0.25;
        cfg.limits.max_trial_s = 86_400.0;
        cfg.ar.noise_sigma_n = 0.02;
        cfg.ar.seed = 3;
        let c = match Controller::new(
            cfg,
            Mode::Autonomous {
                threshold_kpa: 1e9,
                surface_z_mm: None,
            },
            Timestamp::ZERO,
        ) {
            Ok(c) => c,
            Err(e) => panic!("bench config: {e}"),
        };
        let mut b = Self {
            c,
            t_ms: 0,
            z_mm: 1.0,
            pending: None,
            iterations: 0,
            outputs: 0,
        };
        b.drain();
        b
    }

    fn drain(&mut self) {
        while let Some(out) = self.c.poll() {
            self.outputs += 1;
            match out {
                Output::Command(Command::MoveTo { seq, target_mm, .. }) => {
                    self.pending = Some((self.t_ms + 1, seq, target_mm[2]));
                }
                Output::Event(Event::Iteration(_)) => self.iterations += 1,
                Output::Finished(o) => panic!("bench trial ended: {:?}", o.reason),
                other => {
                    black_box(other);
                }
            }
        }
    }

    /// One run-loop turn: the next thing that happens (a move completing, else a force sample), then drain.
    fn turn(&mut self) {
        if let Some((at, seq, z)) = self.pending
            && at <= self.t_ms
        {
            self.pending = None;
            self.z_mm = z;
            self.c
                .handle(Timestamp::from_ms(self.t_ms), Input::MoveDone { seq });
        } else {
            self.t_ms += 1;
            let d = -self.z_mm;
            let f = if d > 0.0 { K_20KPA * d.powf(1.5) } else { 0.0 };
            let now = Timestamp::from_ms(self.t_ms);
            self.c.handle(
                now,
                Input::Force {
                    sample_time: now,
                    fz_n: f,
                },
            );
        }
        self.drain();
    }
}

fn controller_turns(turns: u64) -> (f64, f64, u64) {
    let mut b = Bench::new();
    // Warm up into the loop.
    while b.c.phase() != Phase::Palpating {
        b.turn();
    }
    let it0 = b.iterations;
    let start = Instant::now();
    for _ in 0..turns {
        b.turn();
    }
    let secs = start.elapsed().as_secs_f64();
    #[allow(clippy::cast_precision_loss, reason = "counts below 2^53")]
    let (per_s, it_per_s) = (turns as f64 / secs, (b.iterations - it0) as f64 / secs);
    (per_s, it_per_s, b.iterations - it0)
}

fn ar_kernel(n: u64) -> f64 {
    let mut m = match ArModel::new(&[1.0, -1.706, 0.721], 0.001, 0.01, 1, ArSign::Matlab, false) {
        Ok(m) => m,
        Err(e) => panic!("{e}"),
    };
    let start = Instant::now();
    for _ in 0..n {
        let x = m.predict();
        let _ = m.push(black_box(x));
    }
    #[allow(clippy::cast_precision_loss, reason = "counts below 2^53")]
    let r = n as f64 / start.elapsed().as_secs_f64();
    r
}

fn hertz_kernel(n: u64) -> f64 {
    let start = Instant::now();
    let mut acc = 0.0;
    for i in 0..n {
        #[allow(clippy::cast_precision_loss, reason = "counts below 2^53")]
        let d = 0.25 + (i % 20) as f64 * 0.25;
        acc += hertz_modulus_kpa(black_box(0.5), d, 4.0, 0.5).unwrap_or(0.0);
    }
    black_box(acc);
    #[allow(clippy::cast_precision_loss, reason = "counts below 2^53")]
    let r = n as f64 / start.elapsed().as_secs_f64();
    r
}

fn main() {
    // `cargo bench` passes `--bench`; a filter argument is accepted and ignored.
    let quick = std::env::args().any(|a| a == "--quick");
    let turns = if quick { 200_000 } else { 5_000_000 };
    let mut best = (0.0f64, 0.0f64, 0u64);
    for _ in 0..3 {
        let r = controller_turns(turns);
        if r.0 > best.0 {
            best = r;
        }
    }
    println!(
        "controller: {:.0} controller iterations/s (handle + drain poll; best of 3 x {turns} turns; target >= 1,000,000/s)",
        best.0
    );
    #[allow(clippy::cast_precision_loss, reason = "counts below 2^53")]
    let turns_per_iteration = turns as f64 / best.2.max(1) as f64;
    println!(
        "controller: {:.0} autonomous 120 ms iterations/s of wall time ({} iterations, ~{turns_per_iteration:.0} turns each)",
        best.1, best.2
    );
    println!(
        "ar: {:.0} predict+push/s (AR(2), noise on)",
        ar_kernel(if quick { 1_000_000 } else { 20_000_000 })
    );
    println!(
        "stiffness: {:.0} hertz_modulus_kpa/s",
        hertz_kernel(if quick { 1_000_000 } else { 20_000_000 })
    );
}
