//! `palpate netft record`: the stream to MCAP and CSV.

use super::*;

#[derive(Debug, Serialize)]
struct RecordJson<'a> {
    command: &'static str,
    mcap: &'a Path,
    csv: &'a Path,
    samples: u64,
    duration_s: f64,
    lost: u64,
    duplicates: u64,
    late: u64,
    malformed_datagrams: u64,
    interrupted: bool,
    notes: &'a [String],
    exit_code: i32,
}

pub(super) async fn record(args: &SensorArgs, duration: f64, out: &Path, json: bool) -> i32 {
    let cell = match cell_of(args) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let duration = match seconds("--duration", duration) {
        Ok(d) => d,
        Err(code) => return code,
    };
    let (Some(stem), true) = (
        out.file_stem().and_then(|s| s.to_str()),
        out.extension().is_some_and(|e| e == "mcap"),
    ) else {
        eprintln!(
            "palpate netft record: --out {}: expected a file name ending in .mcap",
            out.display()
        );
        return exit::USAGE;
    };
    let dir = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_owned(),
        _ => PathBuf::from("."),
    };
    let mut bench = match open(&cell, "record").await {
        Ok(b) => b,
        Err(code) => return code,
    };
    let options = RecorderOptions {
        csv: CsvTable::Forces,
        ..RecorderOptions::real_time(bench.now(), None, cell.recording.raw_bytes)
    };
    let mut recorder = match Recorder::create(&dir, stem, options) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("palpate netft {e}");
            bench.close(&mut NullSink).await;
            return exit::ERROR;
        }
    };
    recorder.diagnostics(bench.now(), "netft_config", bench.config());
    // The normal force as a trial computes it from the wrench (the configured mounting and tool
    // orientation), without a trial's tare.
    let mounting = cell.session.mounting.oriented(cell.session.tool_wpr);
    bench.start();
    let spinner = Spinner::new(json);
    let mut notes = Vec::new();
    let mut samples = 0_u64;
    let mut first: Option<Duration> = None;
    let mut last = Duration::ZERO;
    let mut next_progress = Duration::ZERO;
    let (ended, _) = first_sample_window(
        &mut bench,
        duration,
        &mut recorder,
        &mut notes,
        |recorder, s, now| {
            if first.is_none() && s.order == Order::InOrder {
                first = Some(now);
            }
            last = now;
            samples += 1;
            let [fx, fy, fz, ..] = s.wrench;
            let normal_force_n = mounting.normal_force_n([fx, fy, fz]);
            recorder.force(now, &ForceRecord::from_sample(s, normal_force_n));
            if last >= next_progress {
                next_progress = last + Duration::from_millis(200);
                spinner.message(format!(
                    "recording {}: {samples} samples, {:.1} s",
                    out.display(),
                    first.map_or(0.0, |f| last.saturating_sub(f).as_secs_f64())
                ));
            }
        },
    )
    .await;
    spinner.finish();
    let counters = *bench.link().counters();
    recorder.diagnostics(bench.now(), "netft_counters", &counters);
    bench.close(&mut recorder).await;
    let files = match recorder.finish() {
        Ok(f) => f,
        Err(e) => {
            eprintln!("palpate netft {e}");
            return exit::ERROR;
        }
    };
    if ended == Ended::NoData || first.is_none() {
        return no_data("record", &cell);
    }
    let code = if ended == Ended::Interrupted {
        exit::INTERRUPTED
    } else {
        exit::OK
    };
    let duration_s = first.map_or(0.0, |f| last.saturating_sub(f).as_secs_f64());
    if json {
        print_json(&RecordJson {
            command: "netft record",
            mcap: &files.mcap,
            csv: &files.csv,
            samples,
            duration_s,
            lost: counters.lost,
            duplicates: counters.duplicates,
            late: counters.late,
            malformed_datagrams: counters.malformed_datagrams,
            interrupted: ended == Ended::Interrupted,
            notes: &notes,
            exit_code: code,
        });
    } else {
        println!(
            "{samples} samples in {duration_s:.2} s; lost {}, duplicate {}, late {}, malformed {}",
            counters.lost, counters.duplicates, counters.late, counters.malformed_datagrams
        );
        for n in &notes {
            println!("note: {n}");
        }
        println!("recording: {}", files.mcap.display());
        println!("           {}", files.csv.display());
        if code == exit::INTERRUPTED {
            eprintln!(
                "palpate netft record: interrupted: the files are closed and complete up to here (exit 130)"
            );
        }
    }
    code
}
