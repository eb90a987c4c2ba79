//! Named phantom materials: the constants a preset's block and nodules are built from. Every
//! constant, with its source or the mark "harness choice", is in `docs/physics.md` §2.1, §3.1 and
//! §4.1.

use core::fmt;
use core::str::FromStr;

use super::config::{
    BaseCondition, Block, ContactModel, DEFAULT_BACKGROUND_MODULUS_KPA, ECOFLEX_00_10_MODULUS_KPA,
    ECOFLEX_00_30_MODULUS_KPA, Friction, Inclusion, Indenter, MovingContact, PhantomConfig,
    SILICONE_NODULE_MODULUS_RATIO, Viscoelastic,
};

/// What the phantom is made of. Each material fixes the background modulus, the nodule's modulus
/// ratio and the relaxation; the geometry (thickness, base, indenter, friction) is the same for all.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Material {
    /// Platinum-cure silicone (the default): an Ecoflex 00-10 + 37.5 % thinner background
    /// (19.37 kPa) with neat Ecoflex 00-10 nodules (54.21 kPa, ratio 2.80), both from
    /// `abubakardawood/phantom-material-database`, relaxing as neat Ecoflex 00-10 does
    /// (Helisaz, Bacca & Chiao 2022: three arms at 0.1, 1 and 10 s, 48.5 % in all;
    /// [`Viscoelastic::SILICONE`], `docs/physics.md` §4.1).
    #[default]
    Silicone,
    /// Soft-tissue constants, kept to reproduce earlier results: the same 19.37 kPa background as
    /// the instantaneous modulus, the nherzig soft-tissue SLS (g ≈ 0.479, τ ≈ 3.78 s) and nodules
    /// three times stiffer.
    Tissue,
    /// The silicone's moduli with relaxation switched off, whatever the silicone's relaxation is.
    Elastic,
}

/// A string that names no material.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown phantom material {value:?}; expected one of silicone, tissue, elastic")]
pub struct ParseMaterialError {
    /// The rejected text.
    pub value: String,
}

impl Material {
    /// Every material, the default first.
    pub const ALL: [Self; 3] = [Self::Silicone, Self::Tissue, Self::Elastic];

    /// The material's name as parsed by `FromStr` and written by serde.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Silicone => "silicone",
            Self::Tissue => "tissue",
            Self::Elastic => "elastic",
        }
    }

    /// Background modulus, kPa: the instantaneous modulus E(0⁺) where the material relaxes.
    #[must_use]
    pub const fn background_modulus_kpa(self) -> f64 {
        DEFAULT_BACKGROUND_MODULUS_KPA
    }

    /// Nodule modulus over background modulus.
    #[must_use]
    pub const fn nodule_modulus_ratio(self) -> f64 {
        match self {
            Self::Silicone | Self::Elastic => SILICONE_NODULE_MODULUS_RATIO,
            Self::Tissue => Inclusion::TISSUE_MODULUS_RATIO,
        }
    }

    /// The normalised relaxation function's constants.
    #[must_use]
    pub const fn viscoelastic(self) -> Viscoelastic {
        match self {
            Self::Silicone => Viscoelastic::SILICONE,
            Self::Elastic => Viscoelastic::ELASTIC,
            Self::Tissue => Viscoelastic::TISSUE,
        }
    }

    /// The block of this material without any nodule: 40 mm thick, bonded, R = 4 mm, μ = 0.6.
    #[must_use]
    pub fn phantom_config(self) -> PhantomConfig {
        PhantomConfig {
            block: Block {
                modulus_kpa: self.background_modulus_kpa(),
                poisson_ratio: 0.5,
                thickness_mm: 40.0,
                length_mm: 150.0,
                width_mm: 100.0,
                base: BaseCondition::Bonded,
                deep_crossover_radii: 3.0,
            },
            indenter: Indenter { radius_mm: 4.0 },
            viscoelastic: self.viscoelastic(),
            friction: Friction { coefficient: 0.6 },
            inclusions: Vec::new(),
            contact: ContactModel::default(),
            moving_contact: MovingContact::default(),
        }
    }
}

impl Default for PhantomConfig {
    /// The default material's block ([`Material::Silicone`]) without inclusions.
    fn default() -> Self {
        Material::default().phantom_config()
    }
}

impl fmt::Display for Material {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(self.name())
    }
}

impl FromStr for Material {
    type Err = ParseMaterialError;

    /// Parses `silicone`, `tissue` or `elastic` (ASCII case-insensitive, surrounding whitespace
    /// ignored).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let t = s.trim();
        Self::ALL
            .into_iter()
            .find(|m| m.name().eq_ignore_ascii_case(t))
            .ok_or_else(|| ParseMaterialError {
                value: s.to_owned(),
            })
    }
}

/// Young's modulus of Sylgard 184 (Dow) cured at 25 °C, kPa: Johnston, McCluskey, Tan &
/// Tracey, "Mechanical characterization of bulk Sylgard 184 for microfluidics and
/// microengineering", J. Micromech. Microeng. 24 (2014) 035017 (1.32–2.97 MPa over cure
/// temperatures of 25–200 °C; the room-temperature end). The `rtv-stiff` nodule candidate: a
/// stiff room-temperature-vulcanising silicone.
pub const SYLGARD_184_RT_MODULUS_KPA: f64 = 1320.0;

/// What the nodules are made of, when it is not the material's own choice
/// (`phantom.nodule_material`): each candidate fixes the nodule's Young's modulus, and the
/// modulus ratio K is that over the background's (`docs/physics.md` §3.1).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum NoduleMaterial {
    /// Neat Ecoflex 00-10, 54.21 ± 2.38 kPa (`abubakardawood/phantom-material-database`, row
    /// `EF10_0T`): K = 2.80 on the default background. The `silicone` material's own nodules.
    #[default]
    #[serde(rename = "ecoflex-00-10")]
    Ecoflex0010,
    /// Ecoflex 00-30, 97.26 ± 4.16 kPa (the same table): K = 5.02 on the default background.
    #[serde(rename = "ecoflex-00-30")]
    Ecoflex0030,
    /// A stiff RTV silicone, Sylgard 184 cured at room temperature, 1.32 MPa (Johnston et al.
    /// 2014): K = 68 on the default background, a nearly rigid nodule.
    RtvStiff,
}

/// A string that names no nodule material.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "unknown nodule material {value:?}; expected one of ecoflex-00-10, ecoflex-00-30, rtv-stiff"
)]
pub struct ParseNoduleMaterialError {
    /// The rejected text.
    pub value: String,
}

impl NoduleMaterial {
    /// Every candidate, the default first.
    pub const ALL: [Self; 3] = [Self::Ecoflex0010, Self::Ecoflex0030, Self::RtvStiff];

    /// The candidate's name as parsed by `FromStr` and written by serde.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Ecoflex0010 => "ecoflex-00-10",
            Self::Ecoflex0030 => "ecoflex-00-30",
            Self::RtvStiff => "rtv-stiff",
        }
    }

    /// The nodule's Young's modulus, kPa.
    #[must_use]
    pub const fn modulus_kpa(self) -> f64 {
        match self {
            Self::Ecoflex0010 => ECOFLEX_00_10_MODULUS_KPA,
            Self::Ecoflex0030 => ECOFLEX_00_30_MODULUS_KPA,
            Self::RtvStiff => SYLGARD_184_RT_MODULUS_KPA,
        }
    }

    /// The modulus ratio K of this nodule in a background of `background_kpa`, at least 1.
    #[must_use]
    pub fn modulus_ratio(self, background_kpa: f64) -> f64 {
        (self.modulus_kpa() / background_kpa).max(1.0)
    }
}

impl fmt::Display for NoduleMaterial {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(self.name())
    }
}

impl FromStr for NoduleMaterial {
    type Err = ParseNoduleMaterialError;

    /// Parses `ecoflex-00-10`, `ecoflex-00-30` or `rtv-stiff` (ASCII case-insensitive,
    /// surrounding whitespace ignored).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let t = s.trim();
        Self::ALL
            .into_iter()
            .find(|m| m.name().eq_ignore_ascii_case(t))
            .ok_or_else(|| ParseNoduleMaterialError {
                value: s.to_owned(),
            })
    }
}
