//! The real-time trial runner of `palpate experiment --config`: the paper's protocol against a
//! cell (a real one, or `palpate mock`) through the same [`CellConnection`] as `palpate run`, one trial
//! at a time. Each location's trials run at its site from `[experiment] sites_mm` (every layer's
//! limits derived from that site, on a connection of its own); each trial writes its own
//! replayable recording, `DIR/trials/LOCATION-MODE-N.mcap` (and `.csv`).
//!
//! Unlike the world, a cell is not deterministic: the report's statistics are of what the cell did,
//! the seeds only name trials, and there is no trace hash.

use std::path::PathBuf;
use std::sync::Mutex;

use mock_hw::phantom::Preset;

use std::time::Duration;

use super::runner::{Collect, mode_of, result_of};
use super::{CellTrialFacts, ExperimentError, TrialResult, TrialRunner, TrialSpec};
use crate::host::session::RobotRequest;
use crate::host::trace::{Tee, TraceItem, TraceSink};
use crate::rt::cellconfig::CellConfig;
use crate::rt::recording::{Recorder, RecorderOptions};
use crate::rt::runner::{CellConnection, NoProgress};

/// See the module docs.
pub struct CellTrialRunner {
    base: CellConfig,
    sites: Vec<(Preset, CellConfig)>,
    trials_dir: PathBuf,
    /// The runtime the trials run on: the caller's (the CLI's multi-threaded one), or one of our
    /// own when there is none.
    handle: tokio::runtime::Handle,
    _owned: Option<tokio::runtime::Runtime>,
    connection: Mutex<Option<(Preset, CellConnection)>>,
}

impl std::fmt::Debug for CellTrialRunner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CellTrialRunner")
            .field("trials_dir", &self.trials_dir)
            .finish_non_exhaustive()
    }
}

impl CellTrialRunner {
    /// A runner for `locations` on the cell in `base`, writing trial recordings under `out/trials`.
    /// Every location needs a site in `[experiment] sites_mm`, except a single location, which may
    /// run at `geometry.site_mm`.
    pub fn new(
        base: CellConfig,
        locations: &[Preset],
        out: &std::path::Path,
    ) -> Result<Self, ExperimentError> {
        let mut sites = Vec::with_capacity(locations.len());
        for &location in locations {
            let cell = match base.for_site(location) {
                Some(Ok(cell)) => cell,
                Some(Err(e)) => {
                    return Err(ExperimentError::Cell {
                        message: format!("experiment.sites_mm.{location}: {e}"),
                    });
                }
                None if locations.len() == 1 => base.clone(),
                None => {
                    return Err(ExperimentError::Cell {
                        message: format!(
                            "`experiment.sites_mm` has no site for `{location}`: with more than one location each needs its site (x, y, surface z in mm), e.g. `{location} = [400.0, 0.0, 40.0]` under [experiment.sites_mm]"
                        ),
                    });
                }
            };
            sites.push((location, cell));
        }
        // Trials block on the runtime from the protocol's worker thread, which only a
        // multi-threaded runtime drives from outside; the CLI's is one.
        let (handle, owned) = match tokio::runtime::Handle::try_current() {
            Ok(h) if h.runtime_flavor() == tokio::runtime::RuntimeFlavor::MultiThread => (h, None),
            _ => {
                let rt = tokio::runtime::Builder::new_multi_thread()
                    .worker_threads(1)
                    .enable_all()
                    .build()
                    .map_err(|e| ExperimentError::Cell {
                        message: format!("tokio runtime: {e}"),
                    })?;
                (rt.handle().clone(), Some(rt))
            }
        };
        Ok(Self {
            base,
            sites,
            trials_dir: out.join("trials"),
            handle,
            _owned: owned,
            connection: Mutex::new(None),
        })
    }

    fn cell(&self, location: Preset) -> Option<&CellConfig> {
        self.sites
            .iter()
            .find(|(l, _)| *l == location)
            .map(|(_, c)| c)
    }

    /// Closes the connection (call when the protocol is over; from any thread, async or not).
    pub fn close(&self) {
        let taken = match self.connection.lock() {
            Ok(mut guard) => guard.take(),
            Err(poisoned) => poisoned.into_inner().take(),
        };
        if let Some((_, conn)) = taken {
            let handle = self.handle.clone();
            // A thread of its own: blocking on the runtime is not allowed from inside it.
            let closer = std::thread::spawn(move || {
                handle.block_on(conn.close(&mut crate::host::trace::NullSink));
            });
            let _ = closer.join();
        }
    }
}

impl TrialRunner for CellTrialRunner {
    fn run_trial(&self, spec: &TrialSpec) -> Result<TrialResult, ExperimentError> {
        let mode = mode_of(spec)?;
        let fail = |message: String| ExperimentError::Runner {
            location: spec.location,
            mode: spec.mode.name(),
            trial: spec.trial,
            message,
        };
        let cell = self
            .cell(spec.location)
            .ok_or_else(|| fail("location not in the protocol".into()))?;
        let mut guard = self
            .connection
            .lock()
            .map_err(|_| fail("connection lock poisoned".into()))?;
        self.handle.block_on(async {
            // One connection per location: its link envelope is derived from that site.
            if guard.as_ref().is_some_and(|(l, _)| *l != spec.location)
                && let Some((_, old)) = guard.take()
            {
                old.close(&mut crate::host::trace::NullSink).await;
            }
            if guard.is_none() {
                let conn = CellConnection::connect(cell)
                    .await
                    .map_err(|e| fail(format!("connect: {e}")))?;
                *guard = Some((spec.location, conn));
            }
            let Some((_, conn)) = guard.as_mut() else {
                return Err(fail("no connection".into()));
            };
            let name = format!("{}-{}-{}", spec.location, spec.mode.name(), spec.trial);
            let mut recorder = Recorder::create(
                &self.trials_dir,
                &name,
                RecorderOptions::real_time(conn.now(), None, cell.recording.raw_bytes)
                    .with_mode(mode),
            )
            .map_err(|e| fail(e.to_string()))?;
            let mut collect = Collect::default();
            let mut moves = Moves::default();
            let result = conn
                .run_trial(
                    &cell.session,
                    mode,
                    &mut Tee {
                        a: &mut recorder,
                        b: &mut Tee {
                            a: &mut collect,
                            b: &mut moves,
                        },
                    },
                    &mut NoProgress,
                )
                .await;
            let finished = recorder.finish();
            let result = result.map_err(|e| fail(e.to_string()))?;
            finished.map_err(|e| fail(e.to_string()))?;
            if result.interrupted {
                return Err(ExperimentError::Interrupted {
                    location: spec.location,
                    mode: spec.mode.name(),
                    trial: spec.trial,
                    recordings: self.trials_dir.clone(),
                });
            }
            let mut trial = result_of(
                spec,
                result.outcome.as_ref(),
                result.duration_s,
                None,
                collect,
            );
            trial.cell = Some(facts_of(&result, &moves, &name));
            Ok(trial)
        })
    }

    fn concurrent(&self) -> bool {
        false
    }

    fn name(&self) -> &str {
        "cell"
    }

    fn config_json(&self) -> serde_json::Value {
        serde_json::to_value(&self.base).unwrap_or(serde_json::Value::Null)
    }
}

/// Counts the moves the session commanded and keeps the kind of the last one.
#[derive(Debug, Default)]
struct Moves {
    moves: u32,
    last: Option<controller::MoveKind>,
}

impl TraceSink for Moves {
    fn record(&mut self, _t: Duration, item: TraceItem<'_>) {
        if let TraceItem::Request(RobotRequest::Move { kind, .. }) = item {
            self.moves = self.moves.saturating_add(1);
            self.last = Some(*kind);
        }
    }
}

/// The facts of a trial the report keeps for a cell (`name` is the recording's file stem).
fn facts_of(result: &crate::rt::runner::TrialResult, moves: &Moves, name: &str) -> CellTrialFacts {
    let summary = result.outcome.as_ref().map(|o| &o.outcome.summary);
    CellTrialFacts {
        samples: result.samples,
        datagrams: result.stats.datagrams,
        max_datagram_gap_ms: result.stats.max_datagram_gap_ms,
        datagram_gaps_over_10ms: result.stats.datagram_gaps_over_10ms,
        moves: moves.moves,
        last_move: moves.last.map(|kind| kind.name().to_owned()),
        retract_confirmed: summary.is_some_and(|s| s.retract_confirmed),
        safety_violation: result
            .outcome
            .as_ref()
            .and_then(|o| o.safety_violation.as_ref())
            .map(ToString::to_string),
        faults: result.faults.clone(),
        recording: format!("trials/{name}.mcap"),
    }
}
