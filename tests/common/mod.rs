//! Shared helpers for the world tests.
#![allow(dead_code, reason = "each test binary uses a different subset")]

use controller::{EndReason, Mode};
use mock_hw::phantom::Preset;
use palpate::host::session::RobotRequest;
use palpate::host::trace::{TraceItem, TraceSink};
use palpate::sim::world::{World, WorldConfig, WorldReport};
use std::time::Duration;

/// The paper's protocol with shortened waits (one definition, shared with the fault campaign).
pub(crate) fn quick_config(seed: u64, preset: Preset) -> WorldConfig {
    palpate::sim::campaign::quick_config(seed, preset)
}

/// Everything a run commanded, and the order of its last items.
#[derive(Debug, Default)]
pub(crate) struct Commands {
    /// Every move target with its kind.
    pub(crate) moves: Vec<(Duration, RobotRequest)>,
    /// Items in order: a short tag per item that is not a sample or a state.
    pub(crate) tags: Vec<&'static str>,
}

impl TraceSink for Commands {
    fn record(&mut self, t: Duration, item: TraceItem<'_>) {
        match item {
            TraceItem::Request(r) => {
                self.moves.push((t, r.clone()));
                self.tags.push(match r {
                    RobotRequest::Move {
                        kind: controller::MoveKind::Retract,
                        ..
                    } => "retract",
                    RobotRequest::Move { .. } => "move",
                    RobotRequest::Stop => "stop",
                });
            }
            TraceItem::Finished(_) => self.tags.push("finished"),
            _ => {}
        }
    }
}

/// Runs one trial, returning the report and the commands.
pub(crate) fn run(config: WorldConfig, mode: Mode) -> (WorldReport, Commands) {
    let mut world = World::new(config, mode).expect("valid world config");
    let mut commands = Commands::default();
    let report = world.run(&mut commands);
    (report, commands)
}

/// The static stiffness of a finished static run.
pub(crate) fn static_kpa(report: &WorldReport) -> f64 {
    let outcome = report.outcome.as_ref().expect("the static trial finished");
    assert_eq!(
        outcome.outcome.reason,
        EndReason::StaticComplete,
        "{outcome:?}"
    );
    outcome
        .outcome
        .summary
        .threshold_kpa
        .expect("a static stiffness")
}
