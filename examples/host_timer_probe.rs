//! How late a thread wakes from a 1 ms sleep on this machine, at normal priority and at
//! `SCHED_FIFO` 50: the floor under any real-time loop's jitter here. A host that stalls even a
//! FIFO thread for tens of milliseconds (a shared virtual machine) cannot show a 2 ms jitter bound,
//! whatever the loop does.
//!
//! `cargo run --release --example host_timer_probe [SECONDS]` (default 10 per priority).

use std::time::{Duration, Instant};

fn probe(seconds: f64) -> String {
    let mut late_ms: Vec<f64> = Vec::new();
    let end = Instant::now() + Duration::from_secs_f64(seconds);
    while Instant::now() < end {
        let t = Instant::now();
        std::thread::sleep(Duration::from_millis(1));
        late_ms.push((t.elapsed().as_secs_f64() - 0.001) * 1000.0);
    }
    late_ms.sort_by(f64::total_cmp);
    let at = |q: f64| {
        let i = ((q * late_ms.len() as f64) as usize).min(late_ms.len().saturating_sub(1));
        late_ms.get(i).copied().unwrap_or(f64::NAN)
    };
    format!(
        "n = {}, oversleep p50 = {:.3} ms, p99 = {:.3} ms, p99.9 = {:.3} ms, max = {:.3} ms, over 10 ms: {}",
        late_ms.len(),
        at(0.5),
        at(0.99),
        at(0.999),
        late_ms.last().copied().unwrap_or(f64::NAN),
        late_ms.iter().filter(|v| **v > 10.0).count()
    )
}

fn main() {
    let seconds: f64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(10.0);
    println!("normal priority: {}", probe(seconds));
    match palpate::rt::realtime::set_current_thread_fifo(50) {
        Ok(()) => println!("SCHED_FIFO 50:   {}", probe(seconds)),
        Err(e) => println!("SCHED_FIFO 50:   not measured: {e}"),
    }
    println!(
        "load average (1 5 15 min): {}",
        std::fs::read_to_string("/proc/loadavg")
            .unwrap_or_default()
            .trim()
    );
}
