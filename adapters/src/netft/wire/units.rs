//! Unit codes (force, torque, distance, angle) and the scaling from counts to N and N·m.

use super::WireError;

/// Force unit codes (TCP calinfo, `cfgfu`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum ForceUnit {
    /// 1: pound-force.
    Lbf,
    /// 2: newton.
    N,
    /// 3: kilopound-force.
    Klbf,
    /// 4: kilonewton.
    Kn,
    /// 5: kilogram-force.
    Kgf,
    /// 6: gram-force.
    Gf,
}

impl ForceUnit {
    /// Every unit.
    pub const ALL: [Self; 6] = [
        Self::Lbf,
        Self::N,
        Self::Klbf,
        Self::Kn,
        Self::Kgf,
        Self::Gf,
    ];

    /// The wire code (1-based).
    #[must_use]
    pub const fn code(self) -> u8 {
        match self {
            Self::Lbf => 1,
            Self::N => 2,
            Self::Klbf => 3,
            Self::Kn => 4,
            Self::Kgf => 5,
            Self::Gf => 6,
        }
    }

    /// Decodes a wire code.
    pub const fn from_code(code: u8) -> Result<Self, WireError> {
        Ok(match code {
            1 => Self::Lbf,
            2 => Self::N,
            3 => Self::Klbf,
            4 => Self::Kn,
            5 => Self::Kgf,
            6 => Self::Gf,
            _ => {
                return Err(WireError::Field {
                    message: "units",
                    field: "force_unit",
                    value: code as i64,
                });
            }
        })
    }

    /// One unit in newtons.
    #[must_use]
    pub const fn to_newton(self) -> f64 {
        match self {
            Self::Lbf => 4.448_221_615_260_5,
            Self::N => 1.0,
            Self::Klbf => 4_448.221_615_260_5,
            Self::Kn => 1_000.0,
            Self::Kgf => 9.806_65,
            Self::Gf => 0.009_806_65,
        }
    }

    /// The name used in `scfgfu`.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Lbf => "lbf",
            Self::N => "N",
            Self::Klbf => "klbf",
            Self::Kn => "kN",
            Self::Kgf => "kgf",
            Self::Gf => "gf",
        }
    }

    /// Parses an `scfgfu` string (case-insensitive).
    #[must_use]
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL
            .into_iter()
            .find(|u| u.name().eq_ignore_ascii_case(name.trim()))
    }
}

/// Torque unit codes (TCP calinfo, `cfgtu`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum TorqueUnit {
    /// 1: pound-force inch.
    LbfIn,
    /// 2: pound-force foot.
    LbfFt,
    /// 3: newton metre.
    Nm,
    /// 4: newton millimetre.
    Nmm,
    /// 5: kilogram-force centimetre.
    KgfCm,
    /// 6: kilonewton metre.
    KNm,
}

impl TorqueUnit {
    /// Every unit.
    pub const ALL: [Self; 6] = [
        Self::LbfIn,
        Self::LbfFt,
        Self::Nm,
        Self::Nmm,
        Self::KgfCm,
        Self::KNm,
    ];

    /// The wire code (1-based).
    #[must_use]
    pub const fn code(self) -> u8 {
        match self {
            Self::LbfIn => 1,
            Self::LbfFt => 2,
            Self::Nm => 3,
            Self::Nmm => 4,
            Self::KgfCm => 5,
            Self::KNm => 6,
        }
    }

    /// Decodes a wire code.
    pub const fn from_code(code: u8) -> Result<Self, WireError> {
        Ok(match code {
            1 => Self::LbfIn,
            2 => Self::LbfFt,
            3 => Self::Nm,
            4 => Self::Nmm,
            5 => Self::KgfCm,
            6 => Self::KNm,
            _ => {
                return Err(WireError::Field {
                    message: "units",
                    field: "torque_unit",
                    value: code as i64,
                });
            }
        })
    }

    /// One unit in newton metres.
    #[must_use]
    pub const fn to_newton_metre(self) -> f64 {
        match self {
            Self::LbfIn => 0.112_984_829_027_616_7,
            Self::LbfFt => 1.355_817_948_331_400_4,
            Self::Nm => 1.0,
            Self::Nmm => 0.001,
            Self::KgfCm => 0.098_066_5,
            Self::KNm => 1_000.0,
        }
    }

    /// The name used in `scfgtu`.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::LbfIn => "lbf-in",
            Self::LbfFt => "lbf-ft",
            Self::Nm => "Nm",
            Self::Nmm => "Nmm",
            Self::KgfCm => "kgf-cm",
            Self::KNm => "kNm",
        }
    }

    /// Parses an `scfgtu` string (case-insensitive; `N-m`, `Nm`, `N-mm`, `Nmm` all accepted).
    #[must_use]
    pub fn from_name(name: &str) -> Option<Self> {
        let squashed: String = name
            .trim()
            .chars()
            .filter(|c| *c != '-' && *c != '·' && *c != ' ')
            .collect();
        Self::ALL.into_iter().find(|u| {
            let n: String = u.name().chars().filter(|c| *c != '-').collect();
            n.eq_ignore_ascii_case(&squashed)
        })
    }
}

/// Distance unit codes (WRITETRANSFORM, `cfgtdu`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum DistanceUnit {
    /// 1
    Inch,
    /// 2
    Foot,
    /// 3
    Millimetre,
    /// 4
    Centimetre,
    /// 5
    Metre,
}

impl DistanceUnit {
    /// The wire code.
    #[must_use]
    pub const fn code(self) -> u8 {
        match self {
            Self::Inch => 1,
            Self::Foot => 2,
            Self::Millimetre => 3,
            Self::Centimetre => 4,
            Self::Metre => 5,
        }
    }

    /// Decodes a wire code.
    pub const fn from_code(code: u8) -> Result<Self, WireError> {
        Ok(match code {
            1 => Self::Inch,
            2 => Self::Foot,
            3 => Self::Millimetre,
            4 => Self::Centimetre,
            5 => Self::Metre,
            _ => {
                return Err(WireError::Field {
                    message: "WRITETRANSFORM",
                    field: "dist_units",
                    value: code as i64,
                });
            }
        })
    }

    /// The name used in `scfgtdu`.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Inch => "in",
            Self::Foot => "ft",
            Self::Millimetre => "mm",
            Self::Centimetre => "cm",
            Self::Metre => "m",
        }
    }
}

/// Angle unit codes (WRITETRANSFORM, `cfgtau`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum AngleUnit {
    /// 1
    Degrees,
    /// 2
    Radians,
}

impl AngleUnit {
    /// The wire code.
    #[must_use]
    pub const fn code(self) -> u8 {
        match self {
            Self::Degrees => 1,
            Self::Radians => 2,
        }
    }

    /// Decodes a wire code.
    pub const fn from_code(code: u8) -> Result<Self, WireError> {
        Ok(match code {
            1 => Self::Degrees,
            2 => Self::Radians,
            _ => {
                return Err(WireError::Field {
                    message: "WRITETRANSFORM",
                    field: "angle_units",
                    value: code as i64,
                });
            }
        })
    }

    /// The name used in `scfgtau`.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Degrees => "degrees",
            Self::Radians => "radians",
        }
    }
}

/// Conversion from 32-bit RDT counts to SI units, from the active configuration
/// (`cfgcpf`, `cfgcpt`, `scfgfu`, `scfgtu`; never the calibration's `calcpf`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Scaling {
    /// Counts per force unit (`cfgcpf`).
    pub counts_per_force: u32,
    /// Counts per torque unit (`cfgcpt`).
    pub counts_per_torque: u32,
    /// Force unit of the configuration.
    pub force_unit: ForceUnit,
    /// Torque unit of the configuration.
    pub torque_unit: TorqueUnit,
}

impl Default for Scaling {
    fn default() -> Self {
        Self {
            counts_per_force: 1_000_000,
            counts_per_torque: 1_000_000,
            force_unit: ForceUnit::N,
            torque_unit: TorqueUnit::Nm,
        }
    }
}

impl Scaling {
    /// Newtons per force count.
    #[must_use]
    pub fn force_n_per_count(&self) -> f64 {
        self.force_unit.to_newton() / f64::from(self.counts_per_force.max(1))
    }

    /// Newton metres per torque count.
    #[must_use]
    pub fn torque_nm_per_count(&self) -> f64 {
        self.torque_unit.to_newton_metre() / f64::from(self.counts_per_torque.max(1))
    }

    /// Counts → `[Fx Fy Fz (N), Tx Ty Tz (N·m)]`.
    #[must_use]
    pub fn to_si(&self, counts: &[i32; 6]) -> [f64; 6] {
        let f = self.force_n_per_count();
        let t = self.torque_nm_per_count();
        let mut out = [0.0; 6];
        for (i, (o, c)) in out.iter_mut().zip(counts).enumerate() {
            *o = f64::from(*c) * if i < 3 { f } else { t };
        }
        out
    }

    /// `[N, N·m]` → counts, rounded (half away from zero) and saturated to i32.
    #[must_use]
    pub fn to_counts(&self, wrench_si: &[f64; 6]) -> [i32; 6] {
        counts_from_si(
            wrench_si,
            self.force_n_per_count(),
            self.torque_nm_per_count(),
        )
    }
}

/// [`Scaling::to_counts`] with its two factors given ([`Scaling::force_n_per_count`],
/// [`Scaling::torque_nm_per_count`]): an encoder that converts every sample computes them once.
/// The result is exactly `to_counts`'s.
#[must_use]
#[inline]
pub fn counts_from_si(
    wrench_si: &[f64; 6],
    force_n_per_count: f64,
    torque_nm_per_count: f64,
) -> [i32; 6] {
    let mut out = [0i32; 6];
    for (i, (o, w)) in out.iter_mut().zip(wrench_si).enumerate() {
        *o = round_to_i32(
            w / if i < 3 {
                force_n_per_count
            } else {
                torque_nm_per_count
            },
        );
    }
    out
}

/// `v.round() as i32` (half away from zero, saturating, NaN → 0), without the call to `round`
/// that the baseline x86-64 target makes for it (it has no rounding instruction).
///
/// Adding the largest double below ½ with `v`'s sign and truncating rounds half away from zero for
/// every double: below ½ in magnitude the sum stays below 1; at a tie it rounds up to the next
/// integer; from 2^52 on, where every double is an integer, the addend is less than half an ulp
/// and the sum rounds back to `v`. `as` then truncates, saturates and maps NaN to 0.
#[inline]
fn round_to_i32(v: f64) -> i32 {
    /// ½ − 2^−54, the largest double below ½.
    const JUST_BELOW_HALF: f64 = 0.499_999_999_999_999_94;
    (v + JUST_BELOW_HALF.copysign(v)) as i32
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The reference: what `to_counts` computed before it had its own rounding.
    fn reference(v: f64) -> i32 {
        v.round() as i32
    }

    #[test]
    fn rounding_matches_f64_round_at_the_edges() {
        let edges = [
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.5,
            -1.5,
            2.5,
            -2.5,
            0.499_999_999_999_999_94,
            -0.499_999_999_999_999_94,
            0.500_000_000_000_000_1,
            4_503_599_627_370_495.5,
            -4_503_599_627_370_495.5,
            4_503_599_627_370_496.0,
            2_251_799_813_685_247.5,
            -2_251_799_813_685_247.5,
            2_251_799_813_685_248.5,
            9_007_199_254_740_993.0,
            2_147_483_646.5,
            2_147_483_647.49,
            2_147_483_647.5,
            -2_147_483_648.5,
            -2_147_483_648.49,
            1e300,
            -1e300,
            f64::MIN_POSITIVE,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        for v in edges {
            assert_eq!(round_to_i32(v), reference(v), "{v:e}");
        }
    }

    fn cases() -> ProptestConfig {
        let env = std::env::var("PROPTEST_CASES")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(0);
        ProptestConfig::with_cases(env.max(10_000))
    }

    proptest! {
        #![proptest_config(cases())]

        #[test]
        fn rounding_matches_f64_round_everywhere(bits in any::<u64>()) {
            let v = f64::from_bits(bits);
            prop_assert_eq!(round_to_i32(v), reference(v));
        }

        #[test]
        fn rounding_matches_f64_round_near_halves(k in -3_000_000_000_i64..3_000_000_000, ulps in -2_i64..=2) {
            let half = k as f64 + 0.5;
            let v = f64::from_bits((half.to_bits() as i64 + ulps) as u64);
            prop_assert_eq!(round_to_i32(v), reference(v));
        }

        #[test]
        fn counts_from_si_is_to_counts(w in proptest::array::uniform6(-40.0_f64..40.0), cpf in 1_u32..10_000_000, cpt in 1_u32..10_000_000) {
            let s = Scaling { counts_per_force: cpf, counts_per_torque: cpt, ..Scaling::default() };
            let expected: Vec<i32> = w
                .iter()
                .enumerate()
                .map(|(i, x)| {
                    let per = if i < 3 { s.force_n_per_count() } else { s.torque_nm_per_count() };
                    reference(x / per)
                })
                .collect();
            prop_assert_eq!(s.to_counts(&w).to_vec(), expected);
        }
    }
}
