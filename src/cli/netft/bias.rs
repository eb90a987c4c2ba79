//! `palpate netft bias`: the device bias or a host tare, with the wrench before and after.

use super::*;

/// Mean of the in-order samples' wrenches.
#[derive(Debug, Default)]
struct Mean {
    sum: [f64; 6],
    n: u64,
}

impl Mean {
    fn add(&mut self, w: &[f64; 6]) {
        for (s, v) in self.sum.iter_mut().zip(w) {
            *s += v;
        }
        self.n += 1;
    }
    fn get(&self) -> Option<[f64; 6]> {
        (self.n > 0).then(|| self.sum.map(|s| s / self.n as f64))
    }
}

#[derive(Debug, Serialize)]
struct BiasJson {
    command: &'static str,
    method: &'static str,
    window_ms: u64,
    before: Option<[f64; 6]>,
    after: Option<[f64; 6]>,
    samples_before: u64,
    samples_after: u64,
    notes: Vec<String>,
    exit_code: i32,
}

pub(super) async fn bias(args: &SensorArgs, host_tare: bool, window_ms: u64, json: bool) -> i32 {
    let cell = match cell_of(args) {
        Ok(c) => c,
        Err(code) => return code,
    };
    if !(10..=10_000).contains(&window_ms) {
        eprintln!("palpate netft bias: --window-ms {window_ms}: expected 10 to 10000");
        return exit::USAGE;
    }
    let window = Duration::from_millis(window_ms);
    let mut bench = match open(&cell, "bias").await {
        Ok(b) => b,
        Err(code) => return code,
    };
    bench.start();
    let mut notes = Vec::new();
    // Before: one window from the first sample on.
    let mut before = Mean::default();
    let (ended, _) =
        first_sample_window(&mut bench, window, &mut NullSink, &mut notes, |_, s, _| {
            if s.order == Order::InOrder {
                before.add(&s.wrench);
            }
        })
        .await;
    if ended == Ended::NoData || before.n == 0 {
        bench.close(&mut NullSink).await;
        return no_data("bias", &cell);
    }
    if ended == Ended::Interrupted {
        bench.close(&mut NullSink).await;
        eprintln!("palpate netft bias: interrupted before the bias was set (exit 130)");
        return exit::INTERRUPTED;
    }
    // Set it, then let the box (or the tare window) settle before measuring again.
    let settle = if host_tare {
        bench.tare(window);
        window + Duration::from_millis(20)
    } else {
        bench.link.device_bias();
        Duration::from_millis(50)
    };
    let settled = bench.now() + settle;
    let mut after = Mean::default();
    let mut tare_done = false;
    let mut ended = pump(&mut bench, settled, &mut notes, |_, _| {}).await;
    if host_tare {
        tare_done = notes.iter().any(|n| n.starts_with("host tare over"));
    }
    if ended == Ended::Duration {
        let measured = bench.now() + window;
        ended = pump(&mut bench, measured, &mut notes, |s, _| {
            if s.order == Order::InOrder {
                after.add(&s.wrench);
            }
        })
        .await;
    }
    bench.close(&mut NullSink).await;
    let mut code = exit::OK;
    if ended == Ended::Interrupted {
        code = exit::INTERRUPTED;
    } else if after.n == 0 || (host_tare && !tare_done) {
        code = exit::DEVICE;
    }
    let method = if host_tare { "host" } else { "device" };
    if json {
        print_json(&BiasJson {
            command: "netft bias",
            method,
            window_ms,
            before: before.get(),
            after: after.get(),
            samples_before: before.n,
            samples_after: after.n,
            notes,
            exit_code: code,
        });
    } else {
        let show = |m: &Mean| {
            m.get()
                .map_or_else(|| "no samples".into(), |w| fixed_precision::wrench(&w))
        };
        println!("before: {} (mean of {} samples)", show(&before), before.n);
        println!("after:  {} (mean of {} samples)", show(&after), after.n);
        for n in &notes {
            println!("note: {n}");
        }
        println!(
            "{}",
            if host_tare {
                "host tare: subtracted in this process only; the box is unchanged (trials tare themselves, session.tare_ms)"
            } else {
                "device bias set (RDT 0x0042): the box subtracts this reading until it is biased again or power-cycled"
            }
        );
        match code {
            exit::INTERRUPTED => eprintln!("palpate netft bias: interrupted (exit 130)"),
            exit::DEVICE => eprintln!(
                "palpate netft bias: no reading after the {} (exit 4)",
                if host_tare { "tare" } else { "bias" }
            ),
            _ => {}
        }
    }
    code
}
