//! `palpate netft stream`: a live table of the wrench (or one JSON line per sample).

use super::*;

#[derive(Debug, Serialize)]
struct SampleJson {
    t_s: f64,
    rdt_sequence: u32,
    ft_sequence: u32,
    status: u32,
    late: bool,
    wrench: [f64; 6],
}

/// The counters a stream's footer shows.
#[derive(Debug, Clone, Serialize)]
struct StreamSummary {
    command: &'static str,
    samples: u64,
    duration_s: f64,
    rate_hz: f64,
    lost: u64,
    duplicates: u64,
    late: u64,
    malformed_datagrams: u64,
    last_status: String,
    interrupted: bool,
    notes: Vec<String>,
    exit_code: i32,
}

fn summary(
    counters: &LinkCounters,
    last_status: Status,
    samples: u64,
    duration_s: f64,
    ended: Ended,
    notes: Vec<String>,
) -> StreamSummary {
    StreamSummary {
        command: "netft stream",
        samples,
        duration_s,
        rate_hz: if duration_s > 0.0 {
            samples as f64 / duration_s
        } else {
            0.0
        },
        lost: counters.lost,
        duplicates: counters.duplicates,
        late: counters.late,
        malformed_datagrams: counters.malformed_datagrams,
        last_status: last_status.to_string(),
        interrupted: ended == Ended::Interrupted,
        notes,
        exit_code: exit::OK,
    }
}

fn footer(s: &StreamSummary) -> String {
    format!(
        "{} samples in {:.2} s ({:.1} Hz); lost {}, duplicate {}, late {}, malformed {}; status {}{}",
        s.samples,
        s.duration_s,
        s.rate_hz,
        s.lost,
        s.duplicates,
        s.late,
        s.malformed_datagrams,
        s.last_status,
        if s.interrupted {
            " (ended by Ctrl-C)"
        } else {
            ""
        }
    )
}

const TABLE_HEADER: &str =
    "  rdt_seq       Fx N      Fy N      Fz N      Tx N·m      Ty N·m      Tz N·m  status";

fn table_row(s: &Sample) -> String {
    let w = s.wrench;
    format!(
        "{:>9} {:>10.4} {:>9.4} {:>9.4} {:>11.6} {:>11.6} {:>11.6}  0x{:08x}",
        s.rdt_sequence, w[0], w[1], w[2], w[3], w[4], w[5], s.status.0
    )
}

pub(super) async fn stream(
    args: &SensorArgs,
    duration: Option<f64>,
    rate: Option<f64>,
    json: bool,
) -> i32 {
    let cell = match cell_of(args) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let duration = match duration.map(|d| seconds("--duration", d)).transpose() {
        Ok(d) => d,
        Err(code) => return code,
    };
    if let Some(r) = rate
        && !(r.is_finite() && r > 0.0 && r <= 10_000.0)
    {
        eprintln!("palpate netft stream: --rate {r}: expected Hz in (0, 10000]");
        return exit::USAGE;
    }
    let mut bench = match open(&cell, "stream").await {
        Ok(b) => b,
        Err(code) => return code,
    };
    bench.start();
    let tty = std::io::stdout().is_terminal();
    let refresh = rate
        .or((!json).then_some(10.0))
        .map(|hz| Duration::from_secs_f64(1.0 / hz));
    let start = bench.now();
    let until = start + duration.unwrap_or(FOREVER);
    let mut out = std::io::BufWriter::new(std::io::stdout());
    if !json {
        let _ = writeln!(
            out,
            "net f/t {}:{} at {} Hz (Ctrl-C to stop)",
            cell.netft.box_ip,
            cell.netft.rdt_port,
            bench.config().rdt_rate_hz
        );
        let _ = writeln!(out, "{TABLE_HEADER}");
        let _ = out.flush();
    }
    let mut notes = Vec::new();
    let mut samples = 0_u64;
    let mut first_at: Option<Duration> = None;
    let mut last_at = start;
    let mut next_show = Duration::ZERO;
    let mut newest: Option<Sample> = None;
    let mut broken_pipe = false;
    let ended = pump(&mut bench, until, &mut notes, |s, now| {
        if s.order == Order::InOrder {
            samples += 1;
            first_at.get_or_insert(now);
            last_at = now;
            newest = Some(*s);
        }
        if broken_pipe {
            return;
        }
        let show = refresh.is_none_or(|_| now >= next_show);
        if !show {
            return;
        }
        if let Some(period) = refresh {
            next_show = now + period;
        }
        let written = if json {
            serde_json::to_string(&SampleJson {
                t_s: now.saturating_sub(start).as_secs_f64(),
                rdt_sequence: s.rdt_sequence,
                ft_sequence: s.ft_sequence,
                status: s.status.0,
                late: s.order == Order::Late,
                wrench: s.wrench,
            })
            .map_err(std::io::Error::other)
            .and_then(|line| writeln!(out, "{line}"))
        } else if s.order == Order::InOrder {
            if tty {
                write!(out, "\r\x1b[2K{}", table_row(s))
            } else {
                writeln!(out, "{}", table_row(s))
            }
        } else {
            Ok(())
        };
        if written.and_then(|()| out.flush()).is_err() {
            broken_pipe = true;
        }
    })
    .await;
    let last_status = bench.link().last_status();
    let counters = *bench.link().counters();
    bench.close(&mut NullSink).await;
    if ended == Ended::NoData {
        return no_data("stream", &cell);
    }
    let span = first_at.map_or(0.0, |f| last_at.saturating_sub(f).as_secs_f64());
    let s = summary(&counters, last_status, samples, span, ended, notes);
    if broken_pipe {
        return exit::OK;
    }
    if json {
        let _ = out.flush();
        drop(out);
        print_json(&s);
    } else {
        if tty {
            let _ = writeln!(out);
        }
        if let (false, Some(n)) = (tty, newest) {
            // The last sample, so that a pipe always sees the newest reading.
            let _ = writeln!(out, "{}", table_row(&n));
        }
        for n in &s.notes {
            let _ = writeln!(out, "note: {n}");
        }
        let _ = writeln!(out, "{}", footer(&s));
        let _ = out.flush();
    }
    exit::OK
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_table_row_has_fixed_width_columns() {
        let s = Sample {
            received_at: Duration::ZERO,
            rdt_sequence: 42,
            ft_sequence: 7,
            status: Status(0),
            counts: [0; 6],
            wrench: [
                0.119_368_999_999_999_99,
                -0.084_489,
                0.25,
                0.0015,
                -0.0009,
                0.0003,
            ],
            order: Order::InOrder,
        };
        let row = table_row(&s);
        assert_eq!(
            row.len(),
            table_row(&Sample {
                rdt_sequence: 43,
                ..s
            })
            .len()
        );
        assert!(row.contains("    0.1194"), "{row}");
        assert!(!row.contains("0.1193689"), "no float tails: {row}");
    }
}
