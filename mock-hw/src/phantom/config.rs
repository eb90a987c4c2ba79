//! Phantom configuration: the silicone block, the indenter, the viscoelastic and friction
//! constants and the embedded inclusions. Every default is listed with its source in
//! `docs/physics.md`.

use serde::{Deserialize, Serialize};

/// Most inclusions one phantom may hold (each costs one term per force evaluation).
pub const MAX_INCLUSIONS: usize = 8;

/// Ecoflex 00-10 + 37.5 % thinner, uniaxial compression, mean of
/// `abubakardawood/phantom-material-database`, `data/processed/phantoms_table.csv` row
/// `EF10_37.5T` (19.37 ± 0.83 kPa). The background of every [`crate::phantom::Material`]
/// (`docs/physics.md` §2.1): it keeps the paper's protocol inside a 5 N force limit and near the
/// 20 kPa reasoning of the reference.
pub const ECOFLEX_00_10_THINNER_37_5_MODULUS_KPA: f64 = 19.37;

/// The same value under the name it had before the database row was checked: 19.37 kPa is the
/// 37.5 % thinner mix (the 50 % mix is 15.52 kPa).
#[deprecated(
    note = "19.37 kPa is Ecoflex 00-10 + 37.5 % thinner: use ECOFLEX_00_10_THINNER_37_5_MODULUS_KPA"
)]
pub const ECOFLEX_00_10_THINNER_50_MODULUS_KPA: f64 = ECOFLEX_00_10_THINNER_37_5_MODULUS_KPA;

/// Standard deviation of [`ECOFLEX_00_10_THINNER_37_5_MODULUS_KPA`] in the same table, kPa.
pub const ECOFLEX_00_10_THINNER_37_5_MODULUS_SD_KPA: f64 = 0.83;

/// Ecoflex 00-10 without thinner, uniaxial compression, mean of the same table (row `EF10_0T`,
/// 54.21 ± 2.38 kPa): the nodule silicone of the `silicone` and `elastic` materials.
pub const ECOFLEX_00_10_MODULUS_KPA: f64 = 54.21;

/// Standard deviation of [`ECOFLEX_00_10_MODULUS_KPA`] in the same table, kPa.
pub const ECOFLEX_00_10_MODULUS_SD_KPA: f64 = 2.38;

/// Ecoflex 00-30, uniaxial compression, mean of `abubakardawood/phantom-material-database`
/// (97.26 ± 4.16 kPa), a named alternative background. Select it with
/// `config.block.modulus_kpa = ECOFLEX_00_30_MODULUS_KPA` (or `block.modulus_kpa: 97.26` in a
/// serialised config); every force then scales by ≈ 5.02 (`docs/physics.md` §2.1).
pub const ECOFLEX_00_30_MODULUS_KPA: f64 = 97.26;

/// Ecoflex 00-50, uniaxial compression, mean of the same table (152.7 ± 4.8 kPa).
pub const ECOFLEX_00_50_MODULUS_KPA: f64 = 152.7;

/// Modulus of the default background silicone, kPa
/// ([`ECOFLEX_00_10_THINNER_37_5_MODULUS_KPA`]).
pub const DEFAULT_BACKGROUND_MODULUS_KPA: f64 = ECOFLEX_00_10_THINNER_37_5_MODULUS_KPA;

/// Nodule-to-background modulus ratio of the `silicone` and `elastic` materials: neat Ecoflex
/// 00-10 nodules in an Ecoflex 00-10 + 37.5 % thinner background, 54.21 / 19.37 = 2.80 (± 0.17
/// from the two standard deviations). Both moduli come from the same table; the pairing is a
/// harness choice (`docs/physics.md` §3.1).
pub const SILICONE_NODULE_MODULUS_RATIO: f64 =
    ECOFLEX_00_10_MODULUS_KPA / ECOFLEX_00_10_THINNER_37_5_MODULUS_KPA;

/// SLS constants of `nherzig/Simulation-palpation-no-nodule` (E0 = 58.309 kPa, E1 = 53.513 kPa,
/// η1 = 202.18 kPa·s), soft-tissue values used by the `tissue` material: relaxing fraction
/// E1 / (E0 + E1) ≈ 0.4786.
pub const SLS_RELAXATION_FRACTION: f64 = 53.513 / (58.309 + 53.513);

/// SLS relaxation time η1 / E1 of the same source, in seconds (≈ 3.778 s), `tissue` material.
pub const SLS_RELAXATION_TIME_S: f64 = 202.18 / 53.513;

/// How the bottom of the block is held (finite-thickness correction, `docs/physics.md` §2.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BaseCondition {
    /// Cast onto and bonded to a rigid base (Dimitriadis et al. 2002, bonded coefficients).
    Bonded,
    /// Resting on a rigid, frictionless base (Dimitriadis et al. 2002, non-bonded coefficients).
    Unbonded,
    /// No base correction: an elastic half-space (plain Hertz geometry).
    HalfSpace,
}

/// The silicone block (background material).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Block {
    /// Young's modulus of the background, kPa: the instantaneous (short-time) modulus E(0⁺)
    /// when `viscoelastic` relaxes, the modulus at every time scale when it does not.
    pub modulus_kpa: f64,
    /// Poisson ratio, in [0, 0.5].
    pub poisson_ratio: f64,
    /// Block thickness (surface to base), mm.
    pub thickness_mm: f64,
    /// Block extent along x, mm (centred on the phantom origin; description only).
    pub length_mm: f64,
    /// Block extent along y, mm (centred on the phantom origin; description only).
    pub width_mm: f64,
    /// How the block is held at its base.
    pub base: BaseCondition,
    /// Depth, in indenter radii, where the Hertz branch hands over to the F ∝ d² branch
    /// (λ of `docs/physics.md` §2.2). `f64::INFINITY` gives pure Hertz.
    pub deep_crossover_radii: f64,
}

/// The rigid spherical indenter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Indenter {
    /// Sphere radius, mm (the paper's 8 mm sphere is taken as a diameter: R = 4 mm).
    pub radius_mm: f64,
}

/// Most Maxwell arms one relaxation function may have (each costs one exponential update per
/// sensor sample while the probe touches the phantom).
pub const MAX_PRONY_TERMS: usize = 3;

/// Prony weights g_k of neat Ecoflex 00-10 in the normalisation G(t) = 1 + Σ g_k·e^{−t/τ_k}
/// (relative to the long-term modulus): Helisaz, Bacca & Chiao, Experimental Mechanics 62
/// (2022) 893–908, Table 1 (uniaxial compression, with the Ogden constants μ = 3.98 kPa,
/// α = 5.39), as quoted with the table's reference by a third-party implementation of the
/// paper's eq. 8; not checked against the paper's own text (`docs/physics.md` §4.1).
pub const ECOFLEX_00_10_PRONY_G: [f64; MAX_PRONY_TERMS] = [0.33, 0.48, 0.13];

/// The relaxation times of [`ECOFLEX_00_10_PRONY_G`], s (the same table).
pub const ECOFLEX_00_10_PRONY_TAU_S: [f64; MAX_PRONY_TERMS] = [0.1, 1.0, 10.0];

/// One Maxwell arm of a normalised relaxation function: `fraction·e^{−t/time_s}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PronyTerm {
    /// Fraction of the instantaneous force this arm carries and relaxes away, [0, 0.99].
    pub fraction: f64,
    /// Relaxation time of the arm at fixed indentation, s.
    pub time_s: f64,
}

impl PronyTerm {
    /// An arm that carries nothing (an unused slot).
    pub const NONE: Self = Self {
        fraction: 0.0,
        time_s: 1.0,
    };
}

/// The normalised relaxation function of the material, a Prony series of at most
/// [`MAX_PRONY_TERMS`] arms normalised to the instantaneous force:
/// ψ(t) = (1 − Σ f_k) + Σ f_k·e^{−t/τ_k}, so ψ(0) = 1. One arm is the standard linear solid.
///
/// In a serialised configuration it is `terms = [{ fraction = …, time_s = … }, …]` (0 to
/// [`MAX_PRONY_TERMS`] entries); the single-arm form `relaxation_fraction = g,
/// relaxation_time_s = τ` is read too.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ViscoelasticRepr", into = "ViscoelasticRepr")]
pub struct Viscoelastic {
    /// The arms; a slot with `fraction` 0 is unused.
    pub terms: [PronyTerm; MAX_PRONY_TERMS],
}

impl Viscoelastic {
    /// Purely elastic material (no relaxation).
    pub const ELASTIC: Self = Self {
        terms: [PronyTerm::NONE; MAX_PRONY_TERMS],
    };
    /// The SLS constants of `nherzig/Simulation-palpation-no-nodule` (≈ 48 %, τ ≈ 3.78 s): the
    /// `tissue` material's relaxation.
    pub const TISSUE: Self = Self::single(SLS_RELAXATION_FRACTION, SLS_RELAXATION_TIME_S);
    /// Neat Ecoflex 00-10 (Helisaz, Bacca & Chiao 2022, Table 1): the series of
    /// [`ECOFLEX_00_10_PRONY_G`] renormalised to the instantaneous force,
    /// f_k = g_k / (1 + Σ g): 0.170, 0.247 and 0.067 at 0.1, 1 and 10 s (48.5 % in all). The
    /// `silicone` material's relaxation.
    pub const SILICONE: Self =
        Self::from_long_term_prony(ECOFLEX_00_10_PRONY_G, ECOFLEX_00_10_PRONY_TAU_S);
    /// The same constants under the name they had while they were the default.
    #[deprecated(note = "the nherzig SLS is the `tissue` material now: use Viscoelastic::TISSUE")]
    pub const SLS_DEFAULT: Self = Self::TISSUE;

    /// A standard linear solid: one arm relaxing `fraction` of the force with time `time_s`.
    #[must_use]
    pub const fn single(fraction: f64, time_s: f64) -> Self {
        let mut terms = [PronyTerm::NONE; MAX_PRONY_TERMS];
        terms[0] = PronyTerm { fraction, time_s };
        Self { terms }
    }

    /// A series given, as stress-relaxation papers often give it, relative to the long-term
    /// modulus, G(t) = 1 + Σ g_k·e^{−t/τ_k}; renormalised to the instantaneous force.
    #[must_use]
    pub const fn from_long_term_prony(
        g: [f64; MAX_PRONY_TERMS],
        tau_s: [f64; MAX_PRONY_TERMS],
    ) -> Self {
        let mut sum = 0.0;
        let mut k = 0;
        while k < MAX_PRONY_TERMS {
            sum += g[k];
            k += 1;
        }
        let mut terms = [PronyTerm::NONE; MAX_PRONY_TERMS];
        let mut k = 0;
        while k < MAX_PRONY_TERMS {
            terms[k] = PronyTerm {
                fraction: g[k] / (1.0 + sum),
                time_s: tau_s[k],
            };
            k += 1;
        }
        Self { terms }
    }

    /// Σ f_k: the fraction of the instantaneous force that relaxes away under a held
    /// indentation.
    #[must_use]
    pub fn relaxation_fraction(&self) -> f64 {
        self.terms.iter().map(|t| t.fraction).sum()
    }

    /// Whether any arm relaxes.
    #[must_use]
    pub fn relaxes(&self) -> bool {
        self.terms.iter().any(|t| t.fraction > 0.0)
    }

    /// ψ(t): the force under an indentation held from t = 0, over the instantaneous force.
    #[must_use]
    pub fn relaxation_function(&self, t_s: f64) -> f64 {
        1.0 - self
            .terms
            .iter()
            .map(|t| t.fraction * (1.0 - (-t_s / t.time_s).exp()))
            .sum::<f64>()
    }
}

/// The serialised form of [`Viscoelastic`]: a list of arms, or the single-arm fields.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct ViscoelasticRepr {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    terms: Option<Vec<PronyTerm>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    relaxation_fraction: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    relaxation_time_s: Option<f64>,
}

/// A serialised relaxation function that names no valid set of arms.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ViscoelasticFormError {
    /// More arms than [`MAX_PRONY_TERMS`].
    #[error("viscoelastic.terms has {count} entries, at most {max} are supported")]
    TooManyTerms {
        /// Arms given.
        count: usize,
        /// Supported maximum.
        max: usize,
    },
    /// Both the list and the single-arm fields, or only one of the single-arm fields.
    #[error(
        "viscoelastic: give either terms = [...] or both relaxation_fraction and relaxation_time_s"
    )]
    Ambiguous,
}

impl TryFrom<ViscoelasticRepr> for Viscoelastic {
    type Error = ViscoelasticFormError;

    fn try_from(r: ViscoelasticRepr) -> Result<Self, Self::Error> {
        match (r.terms, r.relaxation_fraction, r.relaxation_time_s) {
            (Some(list), None, None) => {
                if list.len() > MAX_PRONY_TERMS {
                    return Err(ViscoelasticFormError::TooManyTerms {
                        count: list.len(),
                        max: MAX_PRONY_TERMS,
                    });
                }
                let mut terms = [PronyTerm::NONE; MAX_PRONY_TERMS];
                terms[..list.len()].copy_from_slice(&list);
                Ok(Self { terms })
            }
            (None, Some(fraction), Some(time_s)) => Ok(Self::single(fraction, time_s)),
            (None, None, None) => Ok(Self::ELASTIC),
            _ => Err(ViscoelasticFormError::Ambiguous),
        }
    }
}

impl From<Viscoelastic> for ViscoelasticRepr {
    fn from(v: Viscoelastic) -> Self {
        Self {
            terms: Some(
                v.terms
                    .iter()
                    .copied()
                    .filter(|t| t.fraction != 0.0)
                    .collect(),
            ),
            relaxation_fraction: None,
            relaxation_time_s: None,
        }
    }
}

/// Tangential contact behaviour (Mindlin shear spring with a Coulomb limit).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Friction {
    /// Coulomb friction coefficient between indenter and silicone, >= 0.
    pub coefficient: f64,
}

/// A stiff spherical inclusion (nodule) in the block.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Inclusion {
    /// Nodule diameter, mm.
    pub diameter_mm: f64,
    /// Depth of the nodule's top below the undeformed surface, mm.
    pub top_depth_mm: f64,
    /// Lateral position of the nodule centre, phantom frame, mm.
    pub x_mm: f64,
    /// Lateral position of the nodule centre, phantom frame, mm.
    pub y_mm: f64,
    /// Young's modulus of the nodule over that of the background, >= 1.
    pub modulus_ratio: f64,
}

impl Inclusion {
    /// Nodule-to-background modulus ratio of the default material (`silicone`,
    /// [`SILICONE_NODULE_MODULUS_RATIO`], `docs/physics.md` §3.1).
    pub const DEFAULT_MODULUS_RATIO: f64 = SILICONE_NODULE_MODULUS_RATIO;
    /// Nodule-to-background modulus ratio of the `tissue` material (3, inferred from the tissue
    /// contrasts of `docs/physics.md` §3.1).
    pub const TISSUE_MODULUS_RATIO: f64 = 3.0;
    /// Depth of the paper's nodules below the surface, mm.
    pub const PAPER_TOP_DEPTH_MM: f64 = 5.0;
}

/// Which elastic contact law the phantom follows (`docs/physics.md` §2.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ContactModel {
    /// The finite-element reference tables of `tools/fe/`, large strain on the axis and small
    /// strain for the lateral decay (the default). Holds for an incompressible layer 20–40 mm
    /// thick, bonded, under the 4 mm sphere, with nodules of up to 15 mm whose tops lie 5 mm
    /// deep; any other phantom is refused with the field that lies outside.
    #[default]
    Fe,
    /// The same tables, small strain throughout.
    FeSmallStrain,
    /// The closed-form surrogate (`docs/physics.md` §2.2–§3): any geometry, with the errors
    /// against the reference stated there.
    Surrogate,
}

/// How the relaxation sees a contact that moves sideways (`docs/physics.md` §4.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MovingContact {
    /// The whole contact shares one history, as if the probe never moved sideways (the default):
    /// the most relaxation a moving probe can see.
    #[default]
    SharedHistory,
    /// Each material point under the contact, along x, keeps its own history: the sinusoid
    /// brings fresh material under the indenter.
    LocalHistory,
}

/// Everything that defines one phantom. `PhantomConfig::default()` is the default material's
/// block (`silicone`) without inclusions; `crate::phantom::Material::phantom_config` gives the others.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PhantomConfig {
    /// Background silicone block.
    pub block: Block,
    /// Spherical indenter.
    pub indenter: Indenter,
    /// Relaxation function (a Prony series); `Viscoelastic::ELASTIC` disables it.
    pub viscoelastic: Viscoelastic,
    /// Tangential contact constants.
    pub friction: Friction,
    /// Embedded nodules, at most [`MAX_INCLUSIONS`].
    pub inclusions: Vec<Inclusion>,
    /// The elastic contact law (absent in a serialised config: [`ContactModel::Fe`]).
    #[serde(default)]
    pub contact: ContactModel,
    /// How the relaxation sees a moving contact (absent: [`MovingContact::SharedHistory`]).
    #[serde(default)]
    pub moving_contact: MovingContact,
}

/// The geometry the world needs to place the phantom.
///
/// Phantom frame: origin on the base plane below the block centre, z up, x/y lateral. The
/// undeformed top surface is the plane z = `surface_z_mm`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PhantomGeometry {
    /// Height of the undeformed surface above the base plane, mm (= block thickness).
    pub surface_z_mm: f64,
    /// Block extent along x, mm.
    pub length_mm: f64,
    /// Block extent along y, mm.
    pub width_mm: f64,
}

impl PhantomGeometry {
    /// Indentation depth below the undeformed surface of a probe tip at height `tip_z_mm`
    /// (phantom frame). Positive means pressed in; `<= 0` means not touching.
    #[must_use]
    pub fn depth_mm(&self, tip_z_mm: f64) -> f64 {
        self.surface_z_mm - tip_z_mm
    }
}

/// A configuration value that cannot describe a physical phantom.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PhantomConfigError {
    /// A field is NaN/infinite or outside its allowed range.
    #[error("{field} = {value} is outside [{min}, {max}]")]
    OutOfRange {
        /// Dotted path of the field, e.g. `block.modulus_kpa` or `inclusions[2].diameter_mm`.
        field: String,
        /// The rejected value.
        value: f64,
        /// Smallest allowed value.
        min: f64,
        /// Largest allowed value.
        max: f64,
    },
    /// More inclusions than [`MAX_INCLUSIONS`].
    #[error("{count} inclusions given, at most {max} are supported")]
    TooManyInclusions {
        /// Inclusions given.
        count: usize,
        /// Supported maximum.
        max: usize,
    },
    /// The finite-element law was asked for a phantom its tables do not cover.
    #[error(
        "{field} = {value} is outside the finite-element tables ({table}); set contact = \"surrogate\" for the closed-form law"
    )]
    OutsideFeTable {
        /// Dotted path of the field.
        field: String,
        /// The rejected value.
        value: f64,
        /// What the tables hold.
        table: &'static str,
    },
    /// The finite-element law holds for a layer bonded to its base only.
    #[error(
        "block.base: the finite-element tables are for a bonded base; set contact = \"surrogate\" for the closed-form law"
    )]
    FeTableBase,
    /// The embedded finite-element tables lack a curve the law needs.
    #[error("the finite-element tables: {what}")]
    FeTableMissing {
        /// What is missing.
        what: String,
    },
    /// An inclusion reaches below the base of the block.
    #[error(
        "inclusions[{index}] reaches {bottom_depth_mm} mm deep, the block is {thickness_mm} mm thick"
    )]
    InclusionBelowBase {
        /// Index of the inclusion.
        index: usize,
        /// Depth of the nodule's bottom, mm.
        bottom_depth_mm: f64,
        /// Block thickness, mm.
        thickness_mm: f64,
    },
}

fn check(field: &str, value: f64, min: f64, max: f64) -> Result<(), PhantomConfigError> {
    // `contains` is false for NaN, so NaN is rejected too.
    if (min..=max).contains(&value) {
        Ok(())
    } else {
        Err(PhantomConfigError::OutOfRange {
            field: field.to_owned(),
            value,
            min,
            max,
        })
    }
}

impl PhantomConfig {
    /// Checks every field; [`crate::phantom::Phantom::new`] calls this.
    ///
    /// # Errors
    /// The first field found outside its range, with its path and value.
    pub fn validate(&self) -> Result<(), PhantomConfigError> {
        let b = &self.block;
        check("block.modulus_kpa", b.modulus_kpa, 1e-3, 1e7)?;
        check("block.poisson_ratio", b.poisson_ratio, 0.0, 0.5)?;
        check("block.thickness_mm", b.thickness_mm, 1.0, 1e4)?;
        check("block.length_mm", b.length_mm, 1.0, 1e5)?;
        check("block.width_mm", b.width_mm, 1.0, 1e5)?;
        if b.deep_crossover_radii != f64::INFINITY {
            check(
                "block.deep_crossover_radii",
                b.deep_crossover_radii,
                1e-2,
                1e6,
            )?;
        }
        check("indenter.radius_mm", self.indenter.radius_mm, 0.05, 1e3)?;
        for (k, term) in self.viscoelastic.terms.iter().enumerate() {
            check(
                &format!("viscoelastic.terms[{k}].fraction"),
                term.fraction,
                0.0,
                0.99,
            )?;
            check(
                &format!("viscoelastic.terms[{k}].time_s"),
                term.time_s,
                1e-4,
                1e6,
            )?;
        }
        check(
            "viscoelastic.relaxation_fraction",
            self.viscoelastic.relaxation_fraction(),
            0.0,
            0.99,
        )?;
        check("friction.coefficient", self.friction.coefficient, 0.0, 10.0)?;
        if self.inclusions.len() > MAX_INCLUSIONS {
            return Err(PhantomConfigError::TooManyInclusions {
                count: self.inclusions.len(),
                max: MAX_INCLUSIONS,
            });
        }
        for (index, inc) in self.inclusions.iter().enumerate() {
            check(
                &format!("inclusions[{index}].diameter_mm"),
                inc.diameter_mm,
                0.1,
                1e3,
            )?;
            check(
                &format!("inclusions[{index}].top_depth_mm"),
                inc.top_depth_mm,
                0.0,
                1e4,
            )?;
            check(&format!("inclusions[{index}].x_mm"), inc.x_mm, -1e5, 1e5)?;
            check(&format!("inclusions[{index}].y_mm"), inc.y_mm, -1e5, 1e5)?;
            check(
                &format!("inclusions[{index}].modulus_ratio"),
                inc.modulus_ratio,
                1.0,
                1e4,
            )?;
            let bottom_depth_mm = inc.top_depth_mm + inc.diameter_mm;
            if bottom_depth_mm > b.thickness_mm {
                return Err(PhantomConfigError::InclusionBelowBase {
                    index,
                    bottom_depth_mm,
                    thickness_mm: b.thickness_mm,
                });
            }
        }
        Ok(())
    }

    /// Where the world must put the phantom (pure description, no state).
    #[must_use]
    pub fn geometry(&self) -> PhantomGeometry {
        PhantomGeometry {
            surface_z_mm: self.block.thickness_mm,
            length_mm: self.block.length_mm,
            width_mm: self.block.width_mm,
        }
    }

    /// Height of the undeformed surface above the base plane (phantom frame), mm.
    #[must_use]
    pub fn surface_z_mm(&self) -> f64 {
        self.block.thickness_mm
    }

    /// The same phantom on the closed-form surrogate law ([`ContactModel::Surrogate`]).
    #[must_use]
    pub fn surrogate(mut self) -> Self {
        self.contact = ContactModel::Surrogate;
        self
    }

    /// The same phantom without relaxation (purely elastic mode).
    #[must_use]
    pub fn elastic(mut self) -> Self {
        self.viscoelastic = Viscoelastic::ELASTIC;
        self
    }
}
