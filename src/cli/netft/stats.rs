//! `palpate netft stats`: rate, loss and per-axis noise against the Nano17's resolution.

use super::*;

/// Running mean, variance (Welford) and range of one axis.
#[derive(Debug, Clone, Copy, Default)]
struct Axis {
    n: u64,
    mean: f64,
    m2: f64,
    min: f64,
    max: f64,
}

impl Axis {
    fn add(&mut self, v: f64) {
        if self.n == 0 {
            self.min = v;
            self.max = v;
        }
        self.n += 1;
        let d = v - self.mean;
        self.mean += d / self.n as f64;
        self.m2 += d * (v - self.mean);
        self.min = self.min.min(v);
        self.max = self.max.max(v);
    }
    fn sd(&self) -> f64 {
        if self.n > 1 {
            (self.m2 / (self.n - 1) as f64).sqrt()
        } else {
            0.0
        }
    }
}

#[derive(Debug, Serialize)]
struct AxisJson {
    axis: &'static str,
    unit: &'static str,
    mean: f64,
    sd: f64,
    peak_to_peak: f64,
    resolution: f64,
    sd_over_resolution: f64,
}

#[derive(Debug, Serialize)]
struct StatsJson {
    command: &'static str,
    duration_s: f64,
    samples: u64,
    rate_hz: f64,
    configured_rate_hz: u32,
    lost: u64,
    duplicates: u64,
    late: u64,
    loss_percent: f64,
    resolution: nano17::Resolution,
    axes: Vec<AxisJson>,
    interrupted: bool,
    notes: Vec<String>,
    exit_code: i32,
}

const AXES: [(&str, &str); 6] = [
    ("Fx", "N"),
    ("Fy", "N"),
    ("Fz", "N"),
    ("Tx", "N·m"),
    ("Ty", "N·m"),
    ("Tz", "N·m"),
];

pub(super) async fn stats(args: &SensorArgs, duration: f64, json: bool) -> i32 {
    let cell = match cell_of(args) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let duration = match seconds("--duration", duration) {
        Ok(d) => d,
        Err(code) => return code,
    };
    let mut bench = match open(&cell, "stats").await {
        Ok(b) => b,
        Err(code) => return code,
    };
    let part = inspect::read_box_info(&cell.netft)
        .await
        .ok()
        .and_then(|i| i.calibration_part);
    let resolution = nano17::resolution(part.as_deref());
    bench.start();
    let spinner = Spinner::new(json);
    spinner.message(format!("measuring for {:.1} s", duration.as_secs_f64()));
    let mut notes = Vec::new();
    let mut axes = [Axis::default(); 6];
    let mut last = Duration::ZERO;
    // The window starts at the first sample.
    let (ended, first) = first_sample_window(
        &mut bench,
        duration,
        &mut NullSink,
        &mut notes,
        |_, s, now| {
            if s.order != Order::InOrder {
                return;
            }
            last = now;
            for (a, v) in axes.iter_mut().zip(s.wrench) {
                a.add(v);
            }
        },
    )
    .await;
    spinner.finish();
    let counters = *bench.link().counters();
    let configured_rate_hz = bench.config().rdt_rate_hz;
    bench.close(&mut NullSink).await;
    if ended == Ended::NoData || first.is_none() {
        return no_data("stats", &cell);
    }
    let samples = axes[0].n;
    let span_s = first.map_or(0.0, |f| last.saturating_sub(f).as_secs_f64());
    let rate_hz = if span_s > 0.0 {
        (samples.saturating_sub(1)) as f64 / span_s
    } else {
        0.0
    };
    let loss_percent = if samples + counters.lost > 0 {
        100.0 * counters.lost as f64 / (samples + counters.lost) as f64
    } else {
        0.0
    };
    let code = if ended == Ended::Interrupted {
        exit::INTERRUPTED
    } else {
        exit::OK
    };
    let rows: Vec<AxisJson> = AXES
        .iter()
        .zip(axes)
        .enumerate()
        .map(|(i, ((axis, unit), a))| {
            let res = if i < 3 {
                resolution.force_n
            } else {
                resolution.torque_nm
            };
            AxisJson {
                axis,
                unit,
                mean: a.mean,
                sd: a.sd(),
                peak_to_peak: a.max - a.min,
                resolution: res,
                sd_over_resolution: a.sd() / res,
            }
        })
        .collect();
    if json {
        print_json(&StatsJson {
            command: "netft stats",
            duration_s: span_s,
            samples,
            rate_hz,
            configured_rate_hz,
            lost: counters.lost,
            duplicates: counters.duplicates,
            late: counters.late,
            loss_percent,
            resolution,
            axes: rows,
            interrupted: ended == Ended::Interrupted,
            notes,
            exit_code: code,
        });
    } else {
        println!(
            "{samples} samples in {span_s:.2} s: {rate_hz:.1} Hz (configured {configured_rate_hz} Hz); lost {} ({loss_percent:.2} %), duplicate {}, late {}",
            counters.lost, counters.duplicates, counters.late
        );
        println!(
            "resolution of the Nano17 {}{}: {:.5} N, {:.7} N·m",
            resolution.calibration,
            if resolution.assumed {
                " (assumed: the box did not name its calibration)"
            } else {
                ""
            },
            resolution.force_n,
            resolution.torque_nm
        );
        println!(
            "  {:<8} {:>12} {:>12} {:>12} {:>8}",
            "axis", "mean", "SD", "peak-peak", "SD/res"
        );
        for r in &rows {
            let (digits, unit) = if r.unit == "N" { (5, "N") } else { (7, "N·m") };
            println!(
                "  {:<8} {:>12.digits$} {:>12.digits$} {:>12.digits$} {:>8.2}{}",
                format!("{} {unit}", r.axis),
                r.mean,
                r.sd,
                r.peak_to_peak,
                r.sd_over_resolution,
                if r.sd_over_resolution > 3.0 {
                    "  noisy: SD over 3x the resolution"
                } else {
                    ""
                }
            );
        }
        for n in &notes {
            println!("note: {n}");
        }
        if code == exit::INTERRUPTED {
            eprintln!(
                "palpate netft stats: interrupted: the figures cover what was measured (exit 130)"
            );
        }
    }
    code
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_statistics_match_a_direct_computation() {
        let values = [0.1, 0.3, -0.2, 0.4, 0.0];
        let mut a = Axis::default();
        for v in values {
            a.add(v);
        }
        let mean = values.iter().sum::<f64>() / 5.0;
        let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / 4.0;
        assert!((a.mean - mean).abs() < 1e-12);
        assert!((a.sd() - var.sqrt()).abs() < 1e-12);
        assert!((a.max - a.min - 0.6).abs() < 1e-12);
    }
}
