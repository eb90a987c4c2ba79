//! The silicone tissue phantom and the Nano17 transducer model.
//!
//! Pure code: no clock reads, no I/O, no threads; time is an `f64` of seconds since an epoch
//! chosen by the caller, and the only randomness (sensor noise) comes from a seeded ChaCha8.
//!
//! * [`Phantom`] — a silicone block (background modulus, thickness, base condition) with stiff
//!   inclusions under a rigid spherical indenter. [`Phantom::step`] takes the sample time and
//!   the probe position and returns the [`ContactWrench`] of the tissue on the probe: Hertz at
//!   small depth blended into F ∝ d² at depth, a finite-layer correction, a Prony-series
//!   relaxation of up to three arms updated exactly per step (Lee–Radok while loading,
//!   unilateral contact with a coupled free recovery when the probe retracts faster than the
//!   surface), an inclusion surrogate, and a Mindlin shear spring capped by Coulomb friction.
//! * [`Preset`] — the paper's six probing locations (`none`, `nodule-3` … `nodule-15`), built in
//!   a [`Material`]: `silicone` (the default, relaxing as published for Ecoflex 00-10), `tissue`
//!   (a soft-tissue relaxation) or `elastic` (no relaxation) ([`Preset::phantom`]).
//! * [`Transducer`] — Nano17 SI-12-0.12 ranges and saturation, white noise at 1/320 N, a gauge
//!   offset and optional drift, sampled at caller-given times ([`SampleClock`]).
//!
//! Every equation and constant, with its source, is in `docs/physics.md`.
//!
//! ```
//! use palpate_mock_hw::phantom::{Phantom, Preset, ProbePosition};
//!
//! let mut phantom = Phantom::new(Preset::Nodule9.phantom_config())?;
//! let probe = ProbePosition { x_mm: 0.0, y_mm: 0.0, depth_mm: 2.0 };
//! let w = phantom.step(0.0, probe);
//! assert!(w.fz_n > 0.0);
//! # Ok::<(), palpate_mock_hw::phantom::PhantomConfigError>(())
//! ```

mod config;
mod contact;
mod fe_table;
mod material;
mod model;
mod preset;
mod prony;
mod strip;
mod transducer;

#[allow(deprecated)]
pub use config::ECOFLEX_00_10_THINNER_50_MODULUS_KPA;
pub use config::{
    BaseCondition, Block, ContactModel, DEFAULT_BACKGROUND_MODULUS_KPA, ECOFLEX_00_10_MODULUS_KPA,
    ECOFLEX_00_10_MODULUS_SD_KPA, ECOFLEX_00_10_PRONY_G, ECOFLEX_00_10_PRONY_TAU_S,
    ECOFLEX_00_10_THINNER_37_5_MODULUS_KPA, ECOFLEX_00_10_THINNER_37_5_MODULUS_SD_KPA,
    ECOFLEX_00_30_MODULUS_KPA, ECOFLEX_00_50_MODULUS_KPA, Friction, Inclusion, Indenter,
    MAX_INCLUSIONS, MAX_PRONY_TERMS, MovingContact, PhantomConfig, PhantomConfigError,
    PhantomGeometry, PronyTerm, SILICONE_NODULE_MODULUS_RATIO, SLS_RELAXATION_FRACTION,
    SLS_RELAXATION_TIME_S, Viscoelastic, ViscoelasticFormError,
};
#[doc(hidden)]
pub use fe_table::reference_curve;
pub use material::{
    Material, NoduleMaterial, ParseMaterialError, ParseNoduleMaterialError,
    SYLGARD_184_RT_MODULUS_KPA,
};
pub use model::{ContactWrench, Phantom, ProbePosition};
pub use preset::{ParsePresetError, Preset};
pub use transducer::{Load, Reading, SampleClock, SensorRange, Transducer, TransducerConfig};
