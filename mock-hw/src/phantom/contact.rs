//! The pure, history-free part of the contact law: the instantaneous elastic force of the
//! spherical indenter at a given position, with the deep-indentation transition, the
//! finite-thickness correction and the inclusion surrogate. Equations: `docs/physics.md` §2–§3.

use super::config::{BaseCondition, ContactModel, Inclusion, PhantomConfig, PhantomConfigError};
use super::fe_table::{FeLaw, Strain};

/// Dimitriadis et al. (2002) bonded-layer polynomial, incompressible (ν = 0.5).
const BONDED: [f64; 4] = [1.133, 1.283, 0.769, 0.0975];
/// Dimitriadis et al. (2002) non-bonded-layer polynomial, incompressible (ν = 0.5).
const UNBONDED: [f64; 4] = [0.884, 0.781, 0.386, 0.0048];
/// Thinnest soft layer kept between the probe and a nodule top in the coverage term, mm
/// (surrogate floor, harness choice).
const T_MIN_MM: f64 = 1.0;
/// Smoothing width of the floor on the remaining layer, mm (harness choice).
const T_SMOOTH_MM: f64 = 0.5;
/// Thinnest layer over a nodule in the layer-stiffening term, mm: only keeps a nodule at the
/// surface (top depth 0) finite (harness choice).
const LAYER_MIN_MM: f64 = 0.1;
/// Added to the contact radius in the lateral transition width, mm (after the ≈ 1 mm GPAS
/// sigmoid width).
const LATERAL_EXTRA_MM: f64 = 1.0;
/// Beyond this fraction of the thickness the probe is taken to bottom out on the base.
const DEPTH_CAP_FRACTION: f64 = 0.8;
/// Stiffness of bottoming out on the rigid base beyond the depth cap, N/mm.
const BOTTOM_STIFFNESS_N_PER_MM: f64 = 1000.0;
/// Depths are clamped here before any arithmetic so that every finite input stays finite.
const DEPTH_LIMIT_MM: f64 = 1e6;
/// An inclusion term is skipped when its lateral factor is below e^-40.
const LATERAL_CULL: f64 = 40.0;

#[derive(Debug, Clone, Copy)]
struct InclusionTerm {
    x_mm: f64,
    y_mm: f64,
    radius2_mm2: f64,
    top_depth_mm: f64,
    /// 1 / h: the undeformed soft layer over the nodule top, floored at [`LAYER_MIN_MM`].
    inv_layer_mm: f64,
    /// K − 1, the saturation of the stiffening.
    contrast: f64,
}

impl InclusionTerm {
    fn new(inc: &Inclusion) -> Self {
        let radius_mm = 0.5 * inc.diameter_mm;
        Self {
            x_mm: inc.x_mm,
            y_mm: inc.y_mm,
            radius2_mm2: radius_mm * radius_mm,
            top_depth_mm: inc.top_depth_mm,
            inv_layer_mm: 1.0 / inc.top_depth_mm.max(LAYER_MIN_MM),
            contrast: inc.modulus_ratio - 1.0,
        }
    }

    /// (Φ − 1)·L of `docs/physics.md` §3 for contact radius `a_mm` at depth `depth_mm`.
    #[inline]
    fn stiffening(&self, x_mm: f64, y_mm: f64, depth_mm: f64, a_mm: f64) -> f64 {
        if self.contrast <= 0.0 {
            return 0.0;
        }
        let dx = x_mm - self.x_mm;
        let dy = y_mm - self.y_mm;
        let rho2 = dx * dx + dy * dy;
        // Lateral profile: a logistic step at ρ_c = √(r² + (a/2)²) of width w = (a + 1 mm)/4,
        // written in ρ² so that it is smooth at the nodule axis, normalised to 1 there.
        let a2 = a_mm * a_mm;
        let rho_c2 = self.radius2_mm2 + 0.25 * a2;
        let rho_c = rho_c2.sqrt();
        let width = 0.25 * (a_mm + LATERAL_EXTRA_MM);
        let inv = 1.0 / (2.0 * rho_c * width);
        let u = (rho_c2 - rho2) * inv;
        if u < -LATERAL_CULL {
            return 0.0;
        }
        let u0 = rho_c2 * inv;
        let lateral = (1.0 + (-u0).exp()) / (1.0 + (-u).exp());
        // Remaining soft layer between probe and nodule top, smoothly floored at T_MIN.
        let g = self.top_depth_mm - depth_mm - T_MIN_MM;
        let t_eff = T_MIN_MM + 0.5 * (g + g.hypot(T_SMOOTH_MM));
        // Share of the load path the nodule intercepts: its cross-section over that of the
        // stress bulb (radius √(a² + t²)) at its depth.
        let coverage = self.radius2_mm2 / (self.radius2_mm2 + a2 + t_eff * t_eff);
        // Bonded-layer stiffening of the soft layer over the nodule: Dimitriadis et al. (2002)
        // eq. 12 with χ = √(R·d)/h, h the layer's undeformed thickness (the nodule's top depth).
        let chi = a_mm * self.inv_layer_mm;
        let raw = poly(&BONDED, chi);
        // Smooth saturation of Φ − 1 at K − 1.
        let phi_minus_1 = raw * self.contrast / (raw + self.contrast);
        phi_minus_1 * coverage * lateral
    }
}

/// χ·(c1 + χ·(c2 + χ·(c3 + χ·c4))): the correction polynomial minus one.
#[inline]
fn poly(c: &[f64; 4], chi: f64) -> f64 {
    chi * (c[0] + chi * (c[1] + chi * (c[2] + chi * c[3])))
}

/// One evaluation of the elastic contact law.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct ElasticContact {
    /// Instantaneous elastic normal force (unrelaxed modulus), N, >= 0.
    pub(crate) force_n: f64,
    /// Apparent-modulus factor from the inclusions, E_app / E_bg >= 1.
    pub(crate) modulus_factor: f64,
    /// Hertz contact radius √(R·d), mm (0 out of contact).
    pub(crate) contact_radius_mm: f64,
}

/// Precomputed constants of the elastic contact law (built once from a validated config).
#[derive(Debug, Clone)]
pub(crate) struct ContactLaw {
    /// 4·E / (3·(1 − ν²)) in N/mm².
    hertz_n_per_mm2: f64,
    /// Tangential (Mindlin) stiffness per mm of contact radius: 8·G/(2 − ν) in N/mm².
    shear_n_per_mm2: f64,
    radius_mm: f64,
    /// 1/λ (0 for pure Hertz).
    inv_crossover_radii: f64,
    base: Option<[f64; 4]>,
    inv_thickness_mm: f64,
    depth_cap_mm: f64,
    terms: Vec<InclusionTerm>,
    /// The finite-element law, when the config asks for it (replaces the closed forms).
    fe: Option<FeLaw>,
}

impl ContactLaw {
    /// Builds the law from an already-validated configuration.
    ///
    /// # Errors
    /// The finite-element law refuses a phantom its tables do not cover.
    pub(crate) fn new(config: &PhantomConfig) -> Result<Self, PhantomConfigError> {
        let nu = config.block.poisson_ratio;
        let e_n_per_mm2 = config.block.modulus_kpa * 1e-3;
        let g_n_per_mm2 = e_n_per_mm2 / (2.0 * (1.0 + nu));
        let base = match config.block.base {
            BaseCondition::Bonded => Some(BONDED),
            BaseCondition::Unbonded => Some(UNBONDED),
            BaseCondition::HalfSpace => None,
        };
        let fe = match config.contact {
            ContactModel::Fe => Some(FeLaw::new(config, Strain::Large)?),
            ContactModel::FeSmallStrain => Some(FeLaw::new(config, Strain::Small)?),
            ContactModel::Surrogate => None,
        };
        Ok(Self {
            hertz_n_per_mm2: 4.0 * e_n_per_mm2 / (3.0 * (1.0 - nu * nu)),
            shear_n_per_mm2: 8.0 * g_n_per_mm2 / (2.0 - nu),
            radius_mm: config.indenter.radius_mm,
            inv_crossover_radii: 1.0 / config.block.deep_crossover_radii,
            base,
            inv_thickness_mm: 1.0 / config.block.thickness_mm,
            depth_cap_mm: DEPTH_CAP_FRACTION * config.block.thickness_mm,
            terms: config.inclusions.iter().map(InclusionTerm::new).collect(),
            fe,
        })
    }

    /// Elastic (unrelaxed) contact at lateral position (x, y) and depth below the undeformed
    /// surface. Non-finite or non-positive depth, or a non-finite position, means no contact.
    #[inline]
    #[must_use]
    pub(crate) fn evaluate(&self, x_mm: f64, y_mm: f64, depth_mm: f64) -> ElasticContact {
        if depth_mm.is_nan() || depth_mm <= 0.0 || !x_mm.is_finite() || !y_mm.is_finite() {
            return ElasticContact {
                force_n: 0.0,
                modulus_factor: 1.0,
                contact_radius_mm: 0.0,
            };
        }
        let depth_mm = depth_mm.min(DEPTH_LIMIT_MM);
        let d = depth_mm.min(self.depth_cap_mm);
        let r = self.radius_mm;
        let a = (r * d).sqrt();
        if let Some(fe) = &self.fe {
            let (mut force_n, factor) = fe.evaluate(x_mm, y_mm, d);
            if depth_mm > d {
                force_n += BOTTOM_STIFFNESS_N_PER_MM * (depth_mm - d);
            }
            return ElasticContact {
                force_n,
                modulus_factor: factor,
                contact_radius_mm: a,
            };
        }
        // Hertz blended into F ∝ d²: d·√(d·(R + d/λ)) = √R·d^{3/2}·√(1 + d/(λR)).
        let mut shape = d * (d * (r + d * self.inv_crossover_radii)).sqrt();
        if let Some(c) = &self.base {
            shape *= 1.0 + poly(c, a * self.inv_thickness_mm);
        }
        let mut factor = 1.0;
        for term in &self.terms {
            factor += term.stiffening(x_mm, y_mm, d, a);
        }
        let mut force_n = self.hertz_n_per_mm2 * factor * shape;
        if depth_mm > d {
            force_n += BOTTOM_STIFFNESS_N_PER_MM * (depth_mm - d);
        }
        ElasticContact {
            force_n,
            modulus_factor: factor,
            contact_radius_mm: a,
        }
    }

    /// Mindlin tangential stiffness of the current contact, N/mm: 8·G·E_app/E_bg·a/(2 − ν).
    #[inline]
    #[must_use]
    pub(crate) fn shear_stiffness_n_per_mm(&self, contact: &ElasticContact) -> f64 {
        self.shear_n_per_mm2 * contact.modulus_factor * contact.contact_radius_mm
    }
}
