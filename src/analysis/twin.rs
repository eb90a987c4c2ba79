//! The world and its real-time twin: `palpate demo`'s pair of trials (a static indentation, then an
//! autonomous trial with the static stiffness as its threshold) run either in the virtual-time
//! world or on the in-process emulators in real time over loopback, both read with the same
//! [`TimingProbe`]. Running a set of seeds each way and comparing them
//! ([`super::timing::compare`]) shows where the world's timing model departs from what
//! the same code does on real sockets (`examples/world_vs_loopback.rs`, `docs/world.md`).

use controller::Mode;
use mock_hw::phantom::Preset;

use super::timing::{TimingProbe, TrialTiming};
use crate::rt::cellconfig::CellConfig;
use crate::rt::embedded::{EmulatorAddrs, EmulatorError, EmulatorOptions, Emulators};
use crate::rt::runner::{CellConnection, NoProgress, RunnerError};
use crate::sim::world::{World, WorldConfig, WorldError};

/// Why a pair of trials could not run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TwinError {
    /// The world could not be built.
    #[error("world, seed {seed}: {source}")]
    World {
        /// The pair's seed.
        seed: u64,
        /// The world's refusal.
        source: WorldError,
    },
    /// The emulators did not start.
    #[error("loopback, seed {seed}: emulators: {source}")]
    Emulators {
        /// The pair's seed.
        seed: u64,
        /// Why.
        source: EmulatorError,
    },
    /// The runner could not connect to the emulators.
    #[error("loopback, seed {seed}: connect: {source}")]
    Connect {
        /// The pair's seed.
        seed: u64,
        /// Why.
        source: RunnerError,
    },
    /// A trial on loopback failed.
    #[error("loopback, seed {seed}: trial: {source}")]
    Trial {
        /// The pair's seed.
        seed: u64,
        /// Why.
        source: RunnerError,
    },
    /// The static trial gave no stiffness, so there is no threshold for the autonomous one.
    #[error("seed {seed}: the static trial gave no stiffness")]
    NoThreshold {
        /// The pair's seed.
        seed: u64,
    },
}

/// The world configuration `palpate demo --virtual --seed SEED --phantom PRESET` runs.
pub fn demo_world(preset: Preset, seed: u64) -> WorldConfig {
    let mut config = WorldConfig {
        seed,
        preset,
        ..WorldConfig::default()
    };
    config.session.controller.ar.seed = seed;
    config
}

/// The cell configuration `palpate demo --seed SEED` runs (before the emulators' addresses).
pub fn demo_cell(seed: u64) -> CellConfig {
    let mut cell = CellConfig::default();
    cell.session.controller.ar.seed = seed;
    cell
}

/// Runs the pair in the world `config`; the timing of its autonomous trial.
pub fn world_pair(config: &WorldConfig) -> Result<TrialTiming, TwinError> {
    let seed = config.seed;
    let run = |mode: Mode| {
        let mut world =
            World::new(config.clone(), mode).map_err(|source| TwinError::World { seed, source })?;
        let mut probe = TimingProbe::default();
        world.run(&mut probe);
        Ok::<_, TwinError>(probe)
    };
    let static_probe = run(Mode::Static)?;
    let (threshold, mode) = after_static(&static_probe).ok_or(TwinError::NoThreshold { seed })?;
    let probe = run(mode)?;
    Ok(TrialTiming {
        static_contact_z_mm: static_probe.contact_z_mm(),
        ..probe.timing(seed, Some(threshold))
    })
}

/// The threshold and the autonomous mode that follow the static trial `probe` saw.
fn after_static(probe: &TimingProbe) -> Option<(f64, Mode)> {
    let summary = &probe.outcome()?.outcome.summary;
    Some((summary.threshold_kpa?, Mode::after_static(summary)?))
}

/// Runs the pair on fresh emulators (the phantom `preset`, noise seeded by `seed`) over loopback,
/// in real time, through the runner's [`CellConnection`]; the timing of its autonomous trial.
pub async fn loopback_pair(
    cell: &CellConfig,
    preset: Preset,
    seed: u64,
) -> Result<TrialTiming, TwinError> {
    let mut cell = cell.clone();
    let emulators = Emulators::spawn(EmulatorOptions::for_cell(
        &cell,
        preset,
        seed,
        EmulatorAddrs::ephemeral(),
    ))
    .await
    .map_err(|source| TwinError::Emulators { seed, source })?;
    emulators.addrs().apply_to(&mut cell);
    let result = async {
        let mut conn = CellConnection::connect(&cell)
            .await
            .map_err(|source| TwinError::Connect { seed, source })?;
        let mut trial = async |mode: Mode| {
            let mut probe = TimingProbe::default();
            conn.run_trial(&cell.session, mode, &mut probe, &mut NoProgress)
                .await
                .map_err(|source| TwinError::Trial { seed, source })?;
            Ok::<_, TwinError>(probe)
        };
        let static_probe = trial(Mode::Static).await?;
        let (threshold, mode) =
            after_static(&static_probe).ok_or(TwinError::NoThreshold { seed })?;
        let probe = trial(mode).await?;
        conn.close(&mut crate::host::trace::NullSink).await;
        Ok(TrialTiming {
            static_contact_z_mm: static_probe.contact_z_mm(),
            ..probe.timing(seed, Some(threshold))
        })
    }
    .await;
    emulators.shutdown().await;
    result
}
