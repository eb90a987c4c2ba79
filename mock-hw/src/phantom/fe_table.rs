//! The finite-element contact law: the elastic force of the rigid sphere on the bonded layer with
//! its nodules, interpolated from the reference tables of `tools/fe/` (`docs/physics.md` §2.4 and
//! §3). The tables are committed under `tools/fe/tables/`; the copies in `mock-hw/data/` are
//! what this crate embeds (a test checks that they are the same bytes).
//!
//! A table gives the force per kPa of background modulus against depth for one geometry. The law
//! is built once per phantom: the homogeneous curve for the layer's thickness, and per nodule its
//! excess over the homogeneous curve on the axis and the lateral decay of that excess with the
//! offset. An evaluation is then a few one- and two-dimensional linear interpolations.

use std::sync::LazyLock;

use super::config::{BaseCondition, Inclusion, PhantomConfig, PhantomConfigError};

/// The axisymmetric table (small and large strain, on the axis).
const AXISYM_CSV: &str = include_str!("../../data/fe_axisym.csv");
/// The three-dimensional table (small strain, nodules off the axis).
const OFFAXIS_CSV: &str = include_str!("../../data/fe_offaxis3d.csv");

/// Depth spacing of the axisymmetric tables, mm.
const STEP_MM: f64 = 0.25;
/// Knots of the resampled curves: depth 0, 0.25, …, 6 mm.
const KNOTS: usize = 25;
/// Deepest tabulated depth, mm.
const DEPTH_MAX_MM: f64 = STEP_MM * (KNOTS - 1) as f64;
/// Thicknesses the tables hold, mm.
const THICKNESS_MM: [f64; 2] = [20.0, 40.0];
/// Nodule diameters the axisymmetric tables hold, mm.
const DIAMETERS_MM: [f64; 5] = [3.0, 6.0, 9.0, 12.0, 15.0];
/// The tables' nodule top depth, mm.
const TOP_DEPTH_MM: f64 = 5.0;
/// The tables' indenter radius, mm.
const RADIUS_MM: f64 = 4.0;
/// Hertz's F/(E·d^{3/2}) for R = 4 mm, ν = 0.5, in N per kPa per mm^{3/2}: (16/9)·√R·10⁻³.
const HERTZ_PER_KPA: f64 = 16.0 / 9.0 * 2.0 * 1e-3;

/// Which finite-element curves the law follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Strain {
    /// Neo-Hookean large strain on the axis (the default).
    Large,
    /// Linear elasticity throughout.
    Small,
}

impl Strain {
    fn name(self) -> &'static str {
        match self {
            Self::Large => "large",
            Self::Small => "small",
        }
    }
}

/// One tabulated force–depth curve.
#[derive(Debug, Clone)]
struct Curve {
    strain: String,
    h_mm: f64,
    diameter_mm: f64,
    /// E_inc / E_bg; infinite for a rigid nodule, 1 for none.
    k: f64,
    offset_mm: f64,
    depth_mm: Vec<f64>,
    force_per_kpa_n: Vec<f64>,
}

impl Curve {
    /// Linear interpolation of the force at `depth_mm` (clamped to the tabulated range).
    fn force_at(&self, depth_mm: f64) -> f64 {
        interp(&self.depth_mm, &self.force_per_kpa_n, depth_mm)
    }
}

/// Piecewise-linear interpolation of (xs, ys) at x, clamped at both ends.
fn interp(xs: &[f64], ys: &[f64], x: f64) -> f64 {
    match xs.iter().position(|&k| k >= x) {
        None => *ys.last().unwrap_or(&0.0),
        Some(0) => ys[0],
        Some(j) => {
            let t = (x - xs[j - 1]) / (xs[j] - xs[j - 1]);
            ys[j - 1] + t * (ys[j] - ys[j - 1])
        }
    }
}

/// Every parsed curve of both tables.
#[derive(Debug)]
struct Tables {
    curves: Vec<Curve>,
    offaxis: Vec<Curve>,
}

fn parse(csv: &str) -> Result<Vec<Curve>, String> {
    let mut lines = csv.lines().filter(|l| !l.trim().is_empty());
    let header = lines.next().ok_or("empty table")?;
    if header.trim() != "model,strain,h_mm,diameter_mm,K,offset_mm,depth_mm,force_per_kpa_n" {
        return Err(format!("unexpected header {header:?}"));
    }
    let mut curves: Vec<Curve> = Vec::new();
    for (n, line) in lines.enumerate() {
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if f.len() != 8 {
            return Err(format!("row {}: {} fields, expected 8", n + 2, f.len()));
        }
        let num = |i: usize| -> Result<f64, String> {
            f[i].parse::<f64>()
                .map_err(|_| format!("row {}: field {} = {:?}", n + 2, i + 1, f[i]))
        };
        let k = if f[4] == "rigid" {
            f64::INFINITY
        } else {
            num(4)?
        };
        let (h_mm, diameter_mm, offset_mm) = (num(2)?, num(3)?, num(5)?);
        let (depth_mm, force) = (num(6)?, num(7)?);
        let same = |c: &Curve| {
            c.strain == f[1]
                && c.h_mm == h_mm
                && c.diameter_mm == diameter_mm
                && c.k == k
                && c.offset_mm == offset_mm
        };
        let curve = if let Some(c) = curves.iter_mut().find(|c| same(c)) {
            c
        } else {
            curves.push(Curve {
                strain: f[1].to_owned(),
                h_mm,
                diameter_mm,
                k,
                offset_mm,
                depth_mm: Vec::new(),
                force_per_kpa_n: Vec::new(),
            });
            curves.last_mut().ok_or("unreachable")?
        };
        if curve.depth_mm.last().is_some_and(|&d| d >= depth_mm) {
            return Err(format!("row {}: depths not increasing", n + 2));
        }
        curve.depth_mm.push(depth_mm);
        curve.force_per_kpa_n.push(force);
    }
    Ok(curves)
}

static TABLES: LazyLock<Result<Tables, String>> = LazyLock::new(|| {
    Ok(Tables {
        curves: parse(AXISYM_CSV).map_err(|e| format!("fe_axisym.csv: {e}"))?,
        offaxis: parse(OFFAXIS_CSV).map_err(|e| format!("fe_offaxis3d.csv: {e}"))?,
    })
});

impl Tables {
    /// The embedded tables (compiled in, and parsed by this module's tests).
    fn get() -> Result<&'static Self, PhantomConfigError> {
        TABLES
            .as_ref()
            .map_err(|e| PhantomConfigError::FeTableMissing { what: e.clone() })
    }

    fn find(&self, strain: Strain, h_mm: f64, diameter_mm: f64, k: f64) -> Option<&Curve> {
        self.curves.iter().find(|c| {
            c.strain == strain.name()
                && c.h_mm == h_mm
                && c.diameter_mm == diameter_mm
                && (c.k == k || (diameter_mm == 0.0))
                && c.offset_mm == 0.0
        })
    }

    /// The force per kPa of a tabulated (strain, h, D, K) at depth `d`. A large-strain curve
    /// whose solution stopped converging before 6 mm continues beyond its last depth as the
    /// small-strain curve times their ratio there [harness choice].
    fn force_at(&self, strain: Strain, h_mm: f64, diameter_mm: f64, k: f64, d: f64) -> Option<f64> {
        let c = self.find(strain, h_mm, diameter_mm, k)?;
        let last = *c.depth_mm.last()?;
        if d <= last || strain == Strain::Small {
            return Some(c.force_at(d));
        }
        let small = self.find(Strain::Small, h_mm, diameter_mm, k)?;
        Some(small.force_at(d) * c.force_at(last) / small.force_at(last))
    }

    /// The homogeneous curve at thickness `h_mm` (one of the tabulated ones), resampled on the
    /// knots as F/(E·d^{3/2}).
    fn homogeneous_g(&self, strain: Strain, h_mm: f64) -> Option<[f64; KNOTS]> {
        self.find(strain, h_mm, 0.0, 1.0)?;
        let mut g = [HERTZ_PER_KPA; KNOTS];
        for (j, v) in g.iter_mut().enumerate().skip(1) {
            let d = STEP_MM * j as f64;
            *v = self.force_at(strain, h_mm, 0.0, 1.0, d)? / (d * d.sqrt());
        }
        Some(g)
    }

    /// F_D / F_none on the axis for a tabulated (strain, h, D, K) at depth `d`, both curves
    /// within the depths they reached.
    fn ratio_at(&self, strain: Strain, h_mm: f64, diameter_mm: f64, k: f64, d: f64) -> Option<f64> {
        let nodule = self.find(strain, h_mm, diameter_mm, k)?;
        let none = self.find(strain, h_mm, 0.0, 1.0)?;
        Some(nodule.force_at(d) / none.force_at(d))
    }

    /// F_D / F_none − 1 on the axis for a tabulated (h, D, K), on the knots. Beyond the last
    /// depth where both large-strain curves converged, the ratio continues with the shape of the
    /// small-strain ratio: ratio(d) = ratio(last) · ratio_small(d) / ratio_small(last) [harness
    /// choice: the homogeneous layer's own large-strain softening then stays in F_none, and only
    /// the nodule's contrast is extrapolated].
    fn excess(&self, strain: Strain, h_mm: f64, diameter_mm: f64, k: f64) -> Option<[f64; KNOTS]> {
        let none = self.find(strain, h_mm, 0.0, 1.0)?;
        let nodule = self.find(strain, h_mm, diameter_mm, k)?;
        let last = nodule.depth_mm.last()?.min(*none.depth_mm.last()?);
        let mut e = [0.0; KNOTS];
        for (j, v) in e.iter_mut().enumerate() {
            // Below the first knot the excess is held at its 0.25 mm value.
            let d = (STEP_MM * j as f64).max(STEP_MM);
            let ratio = if d <= last || strain == Strain::Small {
                self.ratio_at(strain, h_mm, diameter_mm, k, d)?
            } else {
                self.ratio_at(strain, h_mm, diameter_mm, k, last)?
                    * self.ratio_at(Strain::Small, h_mm, diameter_mm, k, d)?
                    / self.ratio_at(Strain::Small, h_mm, diameter_mm, k, last)?
            };
            *v = ratio - 1.0;
        }
        Some(e)
    }
}

/// The K coordinate the excess is interpolated in: s = (K − 1)/(K + 3), 0 for K = 1 and 1 for a
/// rigid nodule. The form is that of a dilute inclusion's stiffening, (K − 1)/(K + β); β = 3 is
/// the value at which K = 10, rebuilt from K = 1, 2.8 and rigid, comes closest to its own
/// tabulated curve in small strain (1.7 % worst on F_D/F_none, against 5.0 % for β = 1; 2.1 % in
/// large strain) [harness choice,
/// `docs/physics.md` §3.2].
const K_BETA: f64 = 3.0;

fn k_coordinate(k: f64) -> f64 {
    if k.is_infinite() {
        1.0
    } else {
        (k - 1.0) / (k + K_BETA)
    }
}

impl NoduleTerm {
    /// Without a three-dimensional table: the closed-form surrogate's lateral profile
    /// (`docs/physics.md` §3), a logistic step at ρ_c = √(r² + (a/2)²) of width (a + 1 mm)/4,
    /// normalised to 1 on the axis.
    fn surrogate_lateral(&self, rho_mm: f64, depth_mm: f64) -> f64 {
        let a2 = RADIUS_MM * depth_mm;
        let rho_c2 = self.radius2_mm2 + 0.25 * a2;
        let rho_c = rho_c2.sqrt();
        let width = 0.25 * (a2.sqrt() + 1.0);
        let inv = 1.0 / (2.0 * rho_c * width);
        let u = (rho_c2 - rho_mm * rho_mm) * inv;
        let u0 = rho_c2 * inv;
        (1.0 + (-u0).exp()) / (1.0 + (-u).exp())
    }
}

/// A nodule's share of the law, resampled for its (h, D, K).
#[derive(Debug, Clone)]
struct NoduleTerm {
    x_mm: f64,
    y_mm: f64,
    /// r², mm² (the surrogate's lateral profile, without a three-dimensional table).
    radius2_mm2: f64,
    /// On-axis excess F_D/F_none − 1 on the depth knots.
    excess: [f64; KNOTS],
    /// Offsets of the lateral table, mm (ascending, first 0).
    rho_mm: Vec<f64>,
    /// Depths of the lateral table, mm (ascending).
    lateral_depth_mm: Vec<f64>,
    /// lateral[i][j]: the excess at offset rho_mm[i] and depth lateral_depth_mm[j] over the
    /// excess on the axis at that depth.
    lateral: Vec<Vec<f64>>,
}

impl NoduleTerm {
    /// The lateral factor at offset ρ (mm) and depth d.
    fn lateral(&self, rho_mm: f64, depth_mm: f64) -> f64 {
        let n = self.rho_mm.len();
        if n < 2 {
            return self.surrogate_lateral(rho_mm, depth_mm);
        }
        let at = |i: usize| interp(&self.lateral_depth_mm, &self.lateral[i], depth_mm);
        let last = self.rho_mm[n - 1];
        if rho_mm >= last {
            // Beyond the last offset the excess decays exponentially at the rate of the last
            // interval [harness choice].
            let (l0, l1) = (at(n - 2), at(n - 1));
            if l1 <= 0.0 {
                return 0.0;
            }
            let rate = if l0 > l1 {
                (l0 / l1).ln() / (last - self.rho_mm[n - 2])
            } else {
                1.0
            };
            return l1 * (-(rho_mm - last) * rate).exp();
        }
        let j = self
            .rho_mm
            .iter()
            .position(|&r| r > rho_mm)
            .unwrap_or(n - 1);
        let (r0, r1) = (self.rho_mm[j - 1], self.rho_mm[j]);
        let (l0, l1) = (at(j - 1), at(j));
        let t = if j == 1 {
            // The first interval in ρ², so that the factor is smooth on the axis.
            (rho_mm * rho_mm) / (r1 * r1)
        } else {
            (rho_mm - r0) / (r1 - r0)
        };
        l0 + t * (l1 - l0)
    }
}

/// How a thickness h is made of the tabulated ones: h itself if tabulated, else the two
/// tabulated thicknesses, weighted linearly in 1/h [harness choice].
#[derive(Debug, Clone, Copy)]
struct Span {
    /// (thickness, weight) pairs.
    parts: [(f64, f64); 2],
}

impl Span {
    fn new(t: &Tables, strain: Strain, h_mm: f64) -> Self {
        if t.homogeneous_g(strain, h_mm).is_some() {
            return Self {
                parts: [(h_mm, 1.0), (h_mm, 0.0)],
            };
        }
        let w_thin = weight(1.0 / THICKNESS_MM[1], 1.0 / THICKNESS_MM[0], 1.0 / h_mm);
        Self {
            parts: [(THICKNESS_MM[1], 1.0 - w_thin), (THICKNESS_MM[0], w_thin)],
        }
    }

    /// The weighted sum of `curve` at the span's thicknesses.
    fn mix(
        &self,
        mut curve: impl FnMut(f64) -> Option<[f64; KNOTS]>,
    ) -> Result<[f64; KNOTS], PhantomConfigError> {
        let mut out = [0.0; KNOTS];
        for &(h_mm, w) in &self.parts {
            if w == 0.0 {
                continue;
            }
            let c = curve(h_mm).ok_or_else(|| PhantomConfigError::FeTableMissing {
                what: format!("no curve at h = {h_mm} mm"),
            })?;
            for (o, v) in out.iter_mut().zip(c) {
                *o += w * v;
            }
        }
        Ok(out)
    }
}

/// The law built for one phantom.
#[derive(Debug, Clone)]
pub(crate) struct FeLaw {
    /// Background modulus, kPa.
    modulus_kpa: f64,
    /// F/(E·d^{3/2}) of the homogeneous layer on the knots, N/(kPa·mm^{3/2}).
    g: [f64; KNOTS],
    nodules: Vec<NoduleTerm>,
}

fn outside(field: String, value: f64, table: &'static str) -> PhantomConfigError {
    PhantomConfigError::OutsideFeTable {
        field,
        value,
        table,
    }
}

/// Linear interpolation weight of `x` between `a` and `b`.
fn weight(a: f64, b: f64, x: f64) -> f64 {
    if b == a { 0.0 } else { (x - a) / (b - a) }
}

fn lerp_arrays(a: &[f64; KNOTS], b: &[f64; KNOTS], t: f64) -> [f64; KNOTS] {
    core::array::from_fn(|j| a[j] + t * (b[j] - a[j]))
}

impl FeLaw {
    /// Builds the law for `config`, or says which field lies outside the tables.
    pub(crate) fn new(config: &PhantomConfig, strain: Strain) -> Result<Self, PhantomConfigError> {
        let t = Tables::get()?;
        let b = &config.block;
        if (b.poisson_ratio - 0.5).abs() > 1e-9 {
            return Err(outside(
                "block.poisson_ratio".into(),
                b.poisson_ratio,
                "0.5 (incompressible)",
            ));
        }
        if b.base != BaseCondition::Bonded {
            return Err(PhantomConfigError::FeTableBase);
        }
        if (config.indenter.radius_mm - RADIUS_MM).abs() > 1e-9 {
            return Err(outside(
                "indenter.radius_mm".into(),
                config.indenter.radius_mm,
                "4 mm",
            ));
        }
        let h = b.thickness_mm;
        if !(THICKNESS_MM[0]..=THICKNESS_MM[1]).contains(&h) {
            return Err(outside("block.thickness_mm".into(), h, "20–40 mm"));
        }
        // The small-strain curve at h (from the two tabulated thicknesses), then the asked
        // strain: its own curve where it covers h, else the small-strain curve at h times the
        // asked strain's ratio to small strain at the one tabulated thickness it has
        // [harness choice: continuous in h].
        let small =
            Span::new(t, Strain::Small, h).mix(|h_mm| t.homogeneous_g(Strain::Small, h_mm))?;
        let has = |s: Strain, h_mm: f64| t.homogeneous_g(s, h_mm).is_some();
        let g = if strain == Strain::Small {
            small
        } else if has(strain, h) || THICKNESS_MM.iter().all(|&x| has(strain, x)) {
            Span::new(t, strain, h).mix(|h_mm| t.homogeneous_g(strain, h_mm))?
        } else if let Some((own, base)) = THICKNESS_MM.iter().rev().find_map(|&x| {
            Some((
                t.homogeneous_g(strain, x)?,
                t.homogeneous_g(Strain::Small, x)?,
            ))
        }) {
            core::array::from_fn(|j| small[j] * own[j] / base[j])
        } else {
            small
        };
        let mut nodules = Vec::with_capacity(config.inclusions.len());
        for (i, inc) in config.inclusions.iter().enumerate() {
            nodules.push(nodule_term(t, i, inc, strain, h)?);
        }
        Ok(Self {
            modulus_kpa: b.modulus_kpa,
            g,
            nodules,
        })
    }

    /// The elastic force (N) and the nodules' modulus factor at lateral (x, y) and depth
    /// `depth_mm` > 0 (already capped by the caller).
    #[inline]
    pub(crate) fn evaluate(&self, x_mm: f64, y_mm: f64, depth_mm: f64) -> (f64, f64) {
        let d = depth_mm.min(DEPTH_MAX_MM);
        let u = d * (1.0 / STEP_MM);
        // `u` is in [0, 24]: the cast cannot overflow.
        let j = (u as usize).min(KNOTS - 2);
        let frac = u - j as f64;
        let g = self.g[j] + frac * (self.g[j + 1] - self.g[j]);
        let mut factor = 1.0;
        for n in &self.nodules {
            let e = n.excess[j] + frac * (n.excess[j + 1] - n.excess[j]);
            if e != 0.0 {
                let dx = x_mm - n.x_mm;
                let dy = y_mm - n.y_mm;
                factor += e * n.lateral((dx * dx + dy * dy).sqrt(), d);
            }
        }
        // Beyond the tables' 6 mm the force grows as d^{3/2} from its 6 mm shape
        // [harness choice]; the protocol never goes there.
        let force = self.modulus_kpa * depth_mm * depth_mm.sqrt() * g * factor;
        (force.max(0.0), factor.max(0.0))
    }
}

/// One nodule's term: the on-axis excess interpolated in D, K and 1/h, and the lateral table.
fn nodule_term(
    t: &Tables,
    index: usize,
    inc: &Inclusion,
    strain: Strain,
    h_mm: f64,
) -> Result<NoduleTerm, PhantomConfigError> {
    if (inc.top_depth_mm - TOP_DEPTH_MM).abs() > 1e-9 {
        return Err(outside(
            format!("inclusions[{index}].top_depth_mm"),
            inc.top_depth_mm,
            "5 mm",
        ));
    }
    let dia = inc.diameter_mm;
    if dia > DIAMETERS_MM[4] {
        return Err(outside(
            format!("inclusions[{index}].diameter_mm"),
            dia,
            "≤ 15 mm",
        ));
    }
    let k = inc.modulus_ratio;
    // Excess at a tabulated (h, D), interpolated in K's coordinate through K = 1 (no excess),
    // the tabulated ratios and the rigid nodule; the asked strain where tabulated, else small.
    let at_hd = |h: f64, d_mm: f64| -> Option<[f64; KNOTS]> {
        let mut pts: Vec<(f64, [f64; KNOTS])> = vec![(0.0, [0.0; KNOTS])];
        for kk in [2.8, 10.0, f64::INFINITY] {
            let e = t
                .excess(strain, h, d_mm, kk)
                .or_else(|| t.excess(Strain::Small, h, d_mm, kk));
            if let Some(e) = e {
                pts.push((k_coordinate(kk), e));
            }
        }
        if pts.len() < 2 {
            return None;
        }
        let s = k_coordinate(k);
        let j = pts
            .iter()
            .position(|p| p.0 >= s)
            .unwrap_or(pts.len() - 1)
            .max(1);
        let (a, b) = (&pts[j - 1], &pts[j]);
        Some(lerp_arrays(&a.1, &b.1, weight(a.0, b.0, s).min(1.0)))
    };
    let span = Span::new(t, Strain::Small, h_mm);
    let at_d = |d_mm: f64| span.mix(|h| at_hd(h, d_mm));
    let excess = if dia < DIAMETERS_MM[0] {
        // Below the smallest tabulated nodule the excess scales with the nodule's volume, as a
        // dilute inclusion's does [inferred].
        let e3 = at_d(DIAMETERS_MM[0])?;
        let scale = (dia / DIAMETERS_MM[0]).powi(3);
        e3.map(|v| v * scale)
    } else {
        let j = DIAMETERS_MM
            .iter()
            .position(|&x| x >= dia)
            .unwrap_or(4)
            .max(1);
        let (d0, d1) = (DIAMETERS_MM[j - 1], DIAMETERS_MM[j]);
        lerp_arrays(&at_d(d0)?, &at_d(d1)?, weight(d0, d1, dia))
    };
    let (rho_mm, lateral_depth_mm, lateral) = lateral_table(t, dia);
    Ok(NoduleTerm {
        x_mm: inc.x_mm,
        y_mm: inc.y_mm,
        radius2_mm2: 0.25 * dia * dia,
        excess,
        rho_mm,
        lateral_depth_mm,
        lateral,
    })
}

/// The lateral decay of the excess for a nodule of diameter `dia` (mm): from the 3D table, at
/// the tabulated diameters around `dia` (linearly in D, clamped at the ends).
fn lateral_table(t: &Tables, dia: f64) -> (Vec<f64>, Vec<f64>, Vec<Vec<f64>>) {
    let mut diameters: Vec<f64> = t
        .offaxis
        .iter()
        .filter(|c| c.diameter_mm > 0.0)
        .map(|c| c.diameter_mm)
        .collect();
    diameters.sort_by(f64::total_cmp);
    diameters.dedup();
    let Some(none) = t.offaxis.iter().find(|c| c.diameter_mm == 0.0) else {
        return (vec![0.0], Vec::new(), Vec::new());
    };
    let one = |d_mm: f64| -> (Vec<f64>, Vec<f64>, Vec<Vec<f64>>) {
        let mut curves: Vec<&Curve> = t
            .offaxis
            .iter()
            .filter(|c| c.diameter_mm == d_mm && c.k == 2.8)
            .collect();
        curves.sort_by(|a, b| a.offset_mm.total_cmp(&b.offset_mm));
        let depths = none.depth_mm.clone();
        let axis = curves.first().filter(|c| c.offset_mm == 0.0);
        let Some(axis) = axis else {
            return (vec![0.0], Vec::new(), Vec::new());
        };
        let rows = curves
            .iter()
            .map(|c| {
                depths
                    .iter()
                    .map(|&d| {
                        let e0 = axis.force_at(d) / none.force_at(d) - 1.0;
                        let e = c.force_at(d) / none.force_at(d) - 1.0;
                        if e0 > 0.0 { (e / e0).max(0.0) } else { 1.0 }
                    })
                    .collect()
            })
            .collect();
        (curves.iter().map(|c| c.offset_mm).collect(), depths, rows)
    };
    if diameters.is_empty() {
        return (vec![0.0], Vec::new(), Vec::new());
    }
    let j = diameters.iter().position(|&x| x >= dia);
    match j {
        None => one(diameters[diameters.len() - 1]),
        Some(0) => one(diameters[0]),
        Some(j) => {
            let (a, b) = (one(diameters[j - 1]), one(diameters[j]));
            if a.0 != b.0 || a.1 != b.1 {
                return a;
            }
            let w = weight(diameters[j - 1], diameters[j], dia);
            let rows =
                a.2.iter()
                    .zip(&b.2)
                    .map(|(ra, rb)| ra.iter().zip(rb).map(|(x, y)| x + w * (y - x)).collect())
                    .collect();
            (a.0, a.1, rows)
        }
    }
}

/// One tabulated curve as (depth_mm, force_per_kpa_n) pairs, for the tests that compare the law
/// with the tables: `model` is `axisym` or `3d`, `k` infinite for rigid.
#[doc(hidden)]
#[must_use]
pub fn reference_curve(
    model: &str,
    strain: &str,
    h_mm: f64,
    diameter_mm: f64,
    k: f64,
    offset_mm: f64,
) -> Option<Vec<(f64, f64)>> {
    let t = Tables::get().ok()?;
    let list = if model == "3d" { &t.offaxis } else { &t.curves };
    list.iter()
        .find(|c| {
            c.strain == strain
                && c.h_mm == h_mm
                && c.diameter_mm == diameter_mm
                && (diameter_mm == 0.0 || c.k == k)
                && c.offset_mm == offset_mm
        })
        .map(|c| {
            c.depth_mm
                .iter()
                .copied()
                .zip(c.force_per_kpa_n.iter().copied())
                .collect()
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_embedded_tables_parse() {
        assert!(TABLES.is_ok(), "{:?}", TABLES.as_ref().err());
    }

    #[test]
    fn bad_tables_are_errors_naming_the_row() {
        let h = "model,strain,h_mm,diameter_mm,K,offset_mm,depth_mm,force_per_kpa_n\n";
        assert!(parse("").is_err());
        assert!(parse("a,b\n").unwrap_err().contains("header"));
        let e = parse(&format!("{h}axisym,small,40,0,1,0,x,1\n")).unwrap_err();
        assert!(e.contains("row 2"), "{e}");
        let e = parse(&format!(
            "{h}axisym,small,40,0,1,0,1,1\naxisym,small,40,0,1,0,0.5,1\n"
        ))
        .unwrap_err();
        assert!(e.contains("row 3") && e.contains("increasing"), "{e}");
        let c = parse(&format!("{h}axisym,large,40,3,rigid,0,1,2\n")).unwrap();
        assert!(c[0].k.is_infinite());
    }

    /// The worst |(1 + e_interp)/(1 + e_table) − 1| over the knots.
    fn ratio_error(a: &[f64; KNOTS], b: &[f64; KNOTS]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| ((1.0 + x) / (1.0 + y) - 1.0).abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn leaving_a_tabulated_ratio_or_diameter_out_interpolates_it_within_two_percent() {
        // K = 10 rebuilt from K = 1, 2.8 and rigid in the coordinate (K − 1)/(K + 1); D = 9
        // rebuilt from D = 6 and 12 linearly: the error on F_D/F_none says what the
        // interpolation costs between tabulated nodules.
        let t = Tables::get().unwrap();
        let mut checked = 0;
        for strain in [Strain::Small, Strain::Large] {
            for h in THICKNESS_MM {
                for dia in DIAMETERS_MM {
                    let (Some(e28), Some(e10), Some(er)) = (
                        t.excess(strain, h, dia, 2.8),
                        t.excess(strain, h, dia, 10.0),
                        t.excess(strain, h, dia, f64::INFINITY),
                    ) else {
                        continue;
                    };
                    let w = weight(k_coordinate(2.8), 1.0, k_coordinate(10.0));
                    let err = ratio_error(&lerp_arrays(&e28, &er, w), &e10);
                    println!(
                        "{strain:?} h {h} D {dia}: K = 10 from 2.8 and rigid: {:.2} %",
                        100.0 * err
                    );
                    assert!(
                        err < 0.02 || strain == Strain::Large && err < 0.03,
                        "{strain:?} h {h} D {dia}: {err}"
                    );
                    checked += 1;
                }
                for k in [2.8, 10.0, f64::INFINITY] {
                    let (Some(e6), Some(e9), Some(e12)) = (
                        t.excess(strain, h, 6.0, k),
                        t.excess(strain, h, 9.0, k),
                        t.excess(strain, h, 12.0, k),
                    ) else {
                        continue;
                    };
                    let err = ratio_error(&lerp_arrays(&e6, &e12, 0.5), &e9);
                    println!(
                        "{strain:?} h {h} K {k}: D = 9 from 6 and 12: {:.2} %",
                        100.0 * err
                    );
                    assert!(
                        err < 0.02 || strain == Strain::Large && err < 0.03,
                        "{strain:?} h {h} K {k}: {err}"
                    );
                    checked += 1;
                }
            }
        }
        assert!(checked > 0);
    }

    #[test]
    fn interpolation_is_linear_and_clamped() {
        let xs = [1.0, 2.0, 4.0];
        let ys = [10.0, 20.0, 0.0];
        assert_eq!(interp(&xs, &ys, 0.0), 10.0);
        assert_eq!(interp(&xs, &ys, 1.5), 15.0);
        assert_eq!(interp(&xs, &ys, 3.0), 10.0);
        assert_eq!(interp(&xs, &ys, 9.0), 0.0);
        assert_eq!(k_coordinate(1.0), 0.0);
        assert_eq!(k_coordinate(f64::INFINITY), 1.0);
        assert!((k_coordinate(5.0) - 0.5).abs() < 1e-15);
    }
}
