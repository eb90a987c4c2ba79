//! The rest between trials on one connection (`[protocol] rest_s`): a trial that follows another
//! starts no sooner than the rest after the previous one ended, so that a viscoelastic phantom has
//! recovered and the trials are independent, as the world's are.

use std::time::Duration;

use controller::Mode;
use mock_hw::phantom::Preset;
use palpate::host::trace::{TraceItem, TraceSink};
use palpate::rt::cellconfig::CellConfig;
use palpate::rt::embedded::{EmulatorAddrs, EmulatorOptions, Emulators};
use palpate::rt::runner::{CellConnection, NoProgress};

/// Keeps the trace time of a trial's first and last items.
#[derive(Default)]
struct Span {
    first: Option<Duration>,
    last: Option<Duration>,
}

impl TraceSink for Span {
    fn record(&mut self, t: Duration, _item: TraceItem<'_>) {
        self.first.get_or_insert(t);
        self.last = Some(t);
    }
}

/// Two short static trials (the controller's time limit ends each within a second) on one
/// connection; returns the gap from the first trial's last trace item to the second's first.
async fn gap_between_trials(rest_s: f64) -> Duration {
    let mut cell = CellConfig::default();
    cell.protocol.rest_s = rest_s;
    cell.session.controller.limits.max_trial_s = 0.3;
    let emulators = Emulators::spawn(EmulatorOptions::for_cell(
        &cell,
        Preset::Nodule12,
        1,
        EmulatorAddrs::ephemeral(),
    ))
    .await
    .expect("emulators");
    emulators.addrs().apply_to(&mut cell);
    let mut conn = CellConnection::connect(&cell).await.expect("connect");
    let mut spans = [Span::default(), Span::default()];
    for span in &mut spans {
        let result = conn
            .run_trial(&cell.session, Mode::Static, span, &mut NoProgress)
            .await
            .expect("trial");
        assert!(
            result.outcome.is_some(),
            "the trial ended: {:?}",
            result.faults
        );
    }
    conn.close(&mut palpate::host::trace::NullSink).await;
    emulators.shutdown().await;
    let [a, b] = spans;
    let end = a.last.expect("the first trial traced");
    let start = b.first.expect("the second trial traced");
    start.saturating_sub(end)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_next_trial_waits_for_the_rest() {
    let rest_s = 1.5;
    let gap = tokio::time::timeout(Duration::from_secs(60), gap_between_trials(rest_s))
        .await
        .expect("two short trials within 60 s");
    assert!(
        gap >= Duration::from_secs_f64(rest_s),
        "the second trial started {gap:?} after the first ended; the rest is {rest_s} s"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_rest_of_zero_starts_the_next_trial_at_once() {
    let gap = tokio::time::timeout(Duration::from_secs(60), gap_between_trials(0.0))
        .await
        .expect("two short trials within 60 s");
    // No rest: only the runner's own bookkeeping between the two (a loaded machine may take a
    // while to schedule it, hence the generous bound; a rest would show as seconds).
    assert!(
        gap < Duration::from_secs(1),
        "the second trial started {gap:?} after the first ended"
    );
}
