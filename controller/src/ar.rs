//! Auto-regressive force model in MATLAB's A-polynomial convention, with a seeded noise source.
//!
//! Coefficients are `[1, a1, …, an]` as printed by MATLAB `ar`/`idpoly` (`A(q)·y(t) = e(t)`,
//! `A(q) = 1 + a1·q⁻¹ + … + an·q⁻ⁿ`). With the default [`ArSign::Matlab`] reading the model is
//!
//! ```text
//! X_t = c − Σ a_i·X_{t−i} + ε_t,   ε_t ~ N(0, σ²) from a ChaCha8 generator seeded by the config
//! ```
//!
//! The paper's `[1, −1.706, 0.721]` gives `X_t = 1.706·X_{t−1} − 0.721·X_{t−2} + c`: characteristic polynomial
//! `z² − 1.706z + 0.721`, roots ≈ 0.934 and 0.772 (stable, overdamped), DC gain `1/(1 − 1.706 + 0.721) = 66.7`.
//! With `c = 0` and no noise the prediction therefore decays toward 0 (half-life ≈ 10 steps); a plateau needs
//! `c > 0` (level `66.7·c`), noise, or measured forces fed back (see the controller's `ArFeedback`).
//! [`ArSign::Opposite`] (`X_t = c + Σ a_i·X_{t−i}`) turns the same numbers into roots ≈ 0.351 and −2.057 (unstable);
//! it is refused unless explicitly allowed.

use std::collections::VecDeque;
use std::fmt;

use nalgebra::{Complex, DMatrix, DVector};
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

/// Highest supported model order.
pub const MAX_ORDER: usize = 8;

/// How the A-polynomial coefficients enter the recursion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ArSign {
    /// MATLAB/`idpoly`: `X_t = c − Σ a_i·X_{t−i} + ε_t` (default; the only stable reading of the paper's numbers).
    #[default]
    Matlab,
    /// The literal sum `X_t = c + Σ a_i·X_{t−i} + ε_t`.
    Opposite,
}

/// One root of the characteristic polynomial.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Root {
    /// Real part.
    pub re: f64,
    /// Imaginary part.
    pub im: f64,
}

impl Root {
    /// |root|; the model is stable when every root has modulus < 1.
    pub fn modulus(&self) -> f64 {
        self.re.hypot(self.im)
    }
}

impl From<Complex<f64>> for Root {
    fn from(c: Complex<f64>) -> Self {
        Self { re: c.re, im: c.im }
    }
}

impl fmt::Display for Root {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.im.abs() < 1e-12 {
            write!(f, "{:.4} (|z| = {:.4})", self.re, self.modulus())
        } else {
            write!(
                f,
                "{:.4}{:+.4}i (|z| = {:.4})",
                self.re,
                self.im,
                self.modulus()
            )
        }
    }
}

/// A list of roots that prints as `[r1, r2, …]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Roots(pub Vec<Root>);

impl fmt::Display for Roots {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("[")?;
        for (i, r) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str(", ")?;
            }
            write!(f, "{r}")?;
        }
        f.write_str("]")
    }
}

/// Why a model could not be built or used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ArError {
    /// The A-polynomial must be `[1, a1, …, an]` with 1 ≤ n ≤ [`MAX_ORDER`].
    #[error("A-polynomial has order {order}; allowed 1..={max}")]
    Order {
        /// Requested order (coefficients minus one).
        order: usize,
        /// [`MAX_ORDER`].
        max: usize,
    },
    /// The leading coefficient must be exactly 1.
    #[error("A-polynomial must start with 1, got {value}")]
    Leading {
        /// The leading coefficient found.
        value: f64,
    },
    /// A parameter is NaN or infinite, or a noise level is negative.
    #[error("{what} = {value} must be finite (and non-negative for a noise level)")]
    NonFinite {
        /// Which parameter.
        what: &'static str,
        /// Its value.
        value: f64,
    },
    /// A root lies on or outside the unit circle.
    #[error(
        "unstable AR model: roots {roots} (all |z| must be < 1; set allow_unstable to override)"
    )]
    Unstable {
        /// Every root of the characteristic polynomial.
        roots: Roots,
    },
    /// Re-discretisation to another period needs real positive or complex roots (a negative real root has no
    /// real fractional power).
    #[error("cannot re-discretise by a factor {ratio}: root {root} is real and negative")]
    CannotResample {
        /// New period / old period.
        ratio: f64,
        /// The offending root.
        root: Root,
    },
}

/// An AR(n) predictor with its history and a seeded noise generator.
#[derive(Debug, Clone, PartialEq)]
pub struct ArModel {
    a_poly: Vec<f64>,
    phi: Vec<f64>,
    c: f64,
    noise_sigma: f64,
    rng: ChaCha8Rng,
    /// Most recent first; always `order()` long (zeros until pushed).
    history: VecDeque<f64>,
}

impl ArModel {
    /// Build a model. `a_poly = [1, a1, …, an]`; `noise_sigma` in the unit of the series (N); `seed` seeds ChaCha8.
    ///
    /// Refuses |root| ≥ 1 unless `allow_unstable`; the error lists every root.
    pub fn new(
        a_poly: &[f64],
        c: f64,
        noise_sigma: f64,
        seed: u64,
        sign: ArSign,
        allow_unstable: bool,
    ) -> Result<Self, ArError> {
        let order = a_poly.len().saturating_sub(1);
        if !(1..=MAX_ORDER).contains(&order) {
            return Err(ArError::Order {
                order,
                max: MAX_ORDER,
            });
        }
        let (&lead, rest) = a_poly.split_first().ok_or(ArError::Order {
            order,
            max: MAX_ORDER,
        })?;
        if lead.to_bits() != 1.0f64.to_bits() {
            return Err(ArError::Leading { value: lead });
        }
        if let Some(&bad) = rest.iter().find(|v| !v.is_finite()) {
            return Err(ArError::NonFinite {
                what: "ar.a",
                value: bad,
            });
        }
        if !c.is_finite() {
            return Err(ArError::NonFinite {
                what: "ar.c",
                value: c,
            });
        }
        if !noise_sigma.is_finite() || noise_sigma < 0.0 {
            return Err(ArError::NonFinite {
                what: "ar.noise_sigma_n",
                value: noise_sigma,
            });
        }
        let phi: Vec<f64> = match sign {
            ArSign::Matlab => rest.iter().map(|a| -a).collect(),
            ArSign::Opposite => rest.to_vec(),
        };
        let model = Self {
            a_poly: a_poly.to_vec(),
            phi,
            c,
            noise_sigma,
            rng: ChaCha8Rng::seed_from_u64(seed),
            history: core::iter::repeat_n(0.0, order).collect(),
        };
        let roots = model.roots();
        if !allow_unstable && roots.iter().any(|r| r.norm() >= 1.0 || r.norm().is_nan()) {
            return Err(ArError::Unstable {
                roots: Roots(roots.into_iter().map(Root::from).collect()),
            });
        }
        Ok(model)
    }

    /// Model order n.
    pub fn order(&self) -> usize {
        self.phi.len()
    }

    /// The A-polynomial as configured.
    pub fn a_poly(&self) -> &[f64] {
        &self.a_poly
    }

    /// Effective recursion coefficients: `X_t = c + Σ phi_i·X_{t−i} + ε_t`.
    pub fn phi(&self) -> &[f64] {
        &self.phi
    }

    /// The constant term c.
    pub fn c(&self) -> f64 {
        self.c
    }

    /// Roots of the characteristic polynomial `zⁿ − Σ phi_i·z^{n−i}` (companion-matrix eigenvalues).
    pub fn roots(&self) -> Vec<Complex<f64>> {
        let mut monic = Vec::with_capacity(self.phi.len() + 1);
        monic.push(1.0);
        monic.extend(self.phi.iter().map(|p| -p));
        polynomial_roots(&monic)
    }

    /// Steady-state gain `1 / (1 − Σ phi_i)`; `None` for a unit root.
    pub fn dc_gain(&self) -> Option<f64> {
        let denom = 1.0 - self.phi.iter().sum::<f64>();
        (denom.abs() > 1e-12).then(|| 1.0 / denom)
    }

    /// The noise-free one-step prediction `c + Σ phi_i·X_{t−i}`.
    pub fn predict_mean(&self) -> f64 {
        self.c
            + self
                .phi
                .iter()
                .zip(&self.history)
                .map(|(p, x)| p * x)
                .sum::<f64>()
    }

    /// The one-step prediction plus one noise draw (no draw when σ = 0, so the generator does not advance).
    pub fn predict(&mut self) -> f64 {
        let mean = self.predict_mean();
        if self.noise_sigma > 0.0 {
            mean + self.noise_sigma * standard_normal(&mut self.rng)
        } else {
            mean
        }
    }

    /// Append an observation (the newest `X_{t−1}`). Non-finite values are refused and leave the history unchanged.
    pub fn push(&mut self, x: f64) -> Result<(), ArError> {
        if !x.is_finite() {
            return Err(ArError::NonFinite {
                what: "ar observation",
                value: x,
            });
        }
        self.history.pop_back();
        self.history.push_front(x);
        Ok(())
    }

    /// History, most recent first.
    pub fn history(&self) -> impl Iterator<Item = f64> + '_ {
        self.history.iter().copied()
    }
}

/// One N(0, 1) draw by Box–Muller from two 53-bit uniforms.
fn standard_normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1 = unit_open(rng.next_u64());
    let u2 = unit_open(rng.next_u64());
    (-2.0 * u1.ln()).sqrt() * (core::f64::consts::TAU * u2).cos()
}

/// A u64 to a uniform in (0, 1].
#[allow(clippy::cast_precision_loss, reason = "53-bit integer, exact in f64")]
fn unit_open(bits: u64) -> f64 {
    ((bits >> 11) as f64 + 1.0) * (1.0 / 9_007_199_254_740_992.0)
}

/// Roots of the monic polynomial `z^n + p1·z^{n−1} + … + pn` given as `[1, p1, …, pn]`.
///
/// Closed form for n ≤ 2; companion-matrix eigenvalues (nalgebra Schur) above. Empty for n = 0.
pub fn polynomial_roots(monic: &[f64]) -> Vec<Complex<f64>> {
    let n = monic.len().saturating_sub(1);
    let coef = |i: usize| monic.get(i).copied().unwrap_or(0.0);
    match n {
        0 => Vec::new(),
        1 => vec![Complex::new(-coef(1), 0.0)],
        2 => {
            let (b, c) = (coef(1), coef(2));
            let disc = b * b - 4.0 * c;
            if disc >= 0.0 {
                let s = disc.sqrt();
                // Numerically stable pair: q = −(b + sign(b)·s)/2, roots q and c/q.
                let q = -0.5 * (b + if b >= 0.0 { s } else { -s });
                if q == 0.0 {
                    vec![Complex::new(0.0, 0.0), Complex::new(0.0, 0.0)]
                } else {
                    let (r1, r2) = (q, c / q);
                    let (hi, lo) = if r1 >= r2 { (r1, r2) } else { (r2, r1) };
                    vec![Complex::new(hi, 0.0), Complex::new(lo, 0.0)]
                }
            } else {
                let s = (-disc).sqrt();
                vec![
                    Complex::new(-b / 2.0, s / 2.0),
                    Complex::new(-b / 2.0, -s / 2.0),
                ]
            }
        }
        _ => {
            let companion = DMatrix::from_fn(n, n, |r, col| {
                if r == 0 {
                    -coef(col + 1)
                } else if r == col + 1 {
                    1.0
                } else {
                    0.0
                }
            });
            let mut roots: Vec<Complex<f64>> =
                companion.complex_eigenvalues().iter().copied().collect();
            roots.sort_by(|x, y| y.norm().total_cmp(&x.norm()).then(y.re.total_cmp(&x.re)));
            roots
        }
    }
}

/// Re-discretise an A-polynomial from one sampling period to another: every pole z becomes `z^ratio`
/// (`ratio = new period / old period`), and the polynomial is rebuilt from the new poles.
///
/// The constant is not touched here; keep the steady state with `c_new = c·A_new(1)/A_old(1)`.
pub fn resample_a_poly(a_poly: &[f64], ratio: f64) -> Result<Vec<f64>, ArError> {
    if !ratio.is_finite() || ratio <= 0.0 {
        return Err(ArError::NonFinite {
            what: "resampling ratio",
            value: ratio,
        });
    }
    let roots = polynomial_roots(a_poly);
    let integral = (ratio - ratio.round()).abs() < 1e-12;
    let mut new_roots = Vec::with_capacity(roots.len());
    for r in roots {
        if !integral && r.im.abs() < 1e-12 && r.re < 0.0 {
            return Err(ArError::CannotResample {
                ratio,
                root: r.into(),
            });
        }
        new_roots.push(if r.norm() == 0.0 { r } else { r.powf(ratio) });
    }
    // Multiply out Π (z − r_k).
    let mut poly = vec![Complex::new(1.0, 0.0)];
    for r in &new_roots {
        let mut next = vec![Complex::new(0.0, 0.0); poly.len() + 1];
        for (i, p) in poly.iter().enumerate() {
            if let Some(slot) = next.get_mut(i) {
                *slot += *p;
            }
            if let Some(slot) = next.get_mut(i + 1) {
                *slot -= *p * *r;
            }
        }
        poly = next;
    }
    Ok(poly.into_iter().map(|c| c.re).collect())
}

/// A fitted AR model: A-polynomial `[1, a1, …, an]` (MATLAB sign), constant and residual σ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArFit {
    /// `[1, a1, …, an]` in the MATLAB convention.
    pub a_poly: Vec<f64>,
    /// Constant c such that `X_t = c − Σ a_i·X_{t−i} + ε_t`.
    pub c: f64,
    /// Residual (innovation) standard deviation.
    pub noise_sigma: f64,
}

/// Why a fit failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FitError {
    /// Order outside 1..=[`MAX_ORDER`].
    #[error("order {order} outside 1..={max}")]
    Order {
        /// Requested order.
        order: usize,
        /// [`MAX_ORDER`].
        max: usize,
    },
    /// Not enough samples for the order.
    #[error("series of {len} samples is too short for order {order} (need at least {needed})")]
    TooShort {
        /// Samples given.
        len: usize,
        /// Requested order.
        order: usize,
        /// Minimum length.
        needed: usize,
    },
    /// A sample is NaN or infinite.
    #[error("sample {index} is not finite ({value})")]
    NonFinite {
        /// Index of the sample.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// The normal equations are singular (e.g. a constant series).
    #[error("singular system: the series does not excite an order-{order} model")]
    Singular {
        /// Requested order.
        order: usize,
    },
}

fn check_series(series: &[f64], order: usize) -> Result<(), FitError> {
    if !(1..=MAX_ORDER).contains(&order) {
        return Err(FitError::Order {
            order,
            max: MAX_ORDER,
        });
    }
    let needed = 3 * order + 2;
    if series.len() < needed {
        return Err(FitError::TooShort {
            len: series.len(),
            order,
            needed,
        });
    }
    if let Some((index, &value)) = series.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(FitError::NonFinite { index, value });
    }
    Ok(())
}

fn phi_to_fit(phi: &[f64], c: f64, noise_sigma: f64) -> ArFit {
    let mut a_poly = Vec::with_capacity(phi.len() + 1);
    a_poly.push(1.0);
    a_poly.extend(phi.iter().map(|p| -p));
    ArFit {
        a_poly,
        c,
        noise_sigma,
    }
}

/// Ordinary least squares of `X_t` on `[1, X_{t−1}, …, X_{t−n}]` (conditional maximum likelihood under Gaussian
/// noise). Returns MATLAB-sign coefficients, the intercept c and the residual σ (dof-corrected).
pub fn fit_least_squares(series: &[f64], order: usize) -> Result<ArFit, FitError> {
    check_series(series, order)?;
    let rows = series.len() - order;
    let cols = order + 1;
    let x = DMatrix::from_fn(rows, cols, |r, col| {
        if col == 0 {
            1.0
        } else {
            series.get(r + order - col).copied().unwrap_or(0.0)
        }
    });
    let y = DVector::from_fn(rows, |r, _| series.get(r + order).copied().unwrap_or(0.0));
    let xtx = x.transpose() * &x;
    let xty = x.transpose() * &y;
    let beta = xtx
        .cholesky()
        .ok_or(FitError::Singular { order })?
        .solve(&xty);
    if beta.iter().any(|b| !b.is_finite()) {
        return Err(FitError::Singular { order });
    }
    let resid = &y - &x * &beta;
    #[allow(
        clippy::cast_precision_loss,
        reason = "sample counts are far below 2^53"
    )]
    let dof = (rows.saturating_sub(cols)).max(1) as f64;
    let sigma = (resid.norm_squared() / dof).sqrt();
    let c = beta.get(0).copied().unwrap_or(0.0);
    let phi: Vec<f64> = beta.iter().skip(1).copied().collect();
    Ok(phi_to_fit(&phi, c, sigma))
}

/// Yule–Walker (autocorrelation) estimate: solve the Toeplitz system `R·phi = r` of biased autocovariances of the
/// demeaned series; `c = mean·(1 − Σ phi_i)`, `σ² = r0 − Σ phi_i·r_i`. Always yields a stable model for a
/// non-degenerate series.
pub fn fit_yule_walker(series: &[f64], order: usize) -> Result<ArFit, FitError> {
    check_series(series, order)?;
    #[allow(
        clippy::cast_precision_loss,
        reason = "sample counts are far below 2^53"
    )]
    let len = series.len() as f64;
    let mean = series.iter().sum::<f64>() / len;
    let acov = |lag: usize| -> f64 {
        series
            .iter()
            .zip(series.iter().skip(lag))
            .map(|(a, b)| (a - mean) * (b - mean))
            .sum::<f64>()
            / len
    };
    let r: Vec<f64> = (0..=order).map(acov).collect();
    let r0 = r.first().copied().unwrap_or(0.0);
    if r0 <= 0.0 || r0.is_nan() {
        return Err(FitError::Singular { order });
    }
    let toeplitz = DMatrix::from_fn(order, order, |i, j| {
        r.get(i.abs_diff(j)).copied().unwrap_or(0.0)
    });
    let rhs = DVector::from_fn(order, |i, _| r.get(i + 1).copied().unwrap_or(0.0));
    let phi = toeplitz
        .cholesky()
        .ok_or(FitError::Singular { order })?
        .solve(&rhs);
    let phi: Vec<f64> = phi.iter().copied().collect();
    if phi.iter().any(|p| !p.is_finite()) {
        return Err(FitError::Singular { order });
    }
    let var = r0
        - phi
            .iter()
            .zip(r.iter().skip(1))
            .map(|(p, ri)| p * ri)
            .sum::<f64>();
    let c = mean * (1.0 - phi.iter().sum::<f64>());
    Ok(phi_to_fit(&phi, c, var.max(0.0).sqrt()))
}

#[cfg(test)]
mod tests {
    use super::*;

    const PAPER: [f64; 3] = [1.0, -1.706, 0.721];

    fn model(a: &[f64], c: f64) -> ArModel {
        match ArModel::new(a, c, 0.0, 0, ArSign::Matlab, false) {
            Ok(m) => m,
            Err(e) => panic!("model: {e}"),
        }
    }

    #[test]
    fn predictions_match_hand_computation() {
        let mut m = model(&PAPER, 0.0);
        m.push(0.05).unwrap_or(());
        m.push(0.12).unwrap_or(());
        // X = 1.706·0.12 − 0.721·0.05 = 0.20472 − 0.03605 = 0.16867
        assert!(
            (m.predict_mean() - 0.16867).abs() < 1e-12,
            "{}",
            m.predict_mean()
        );
        assert!((m.predict() - 0.16867).abs() < 1e-12);
        m.push(0.16867).unwrap_or(());
        // 1.706·0.16867 − 0.721·0.12 = 0.28775102 − 0.08652 = 0.20123102
        assert!(
            (m.predict_mean() - 0.201_231_02).abs() < 1e-12,
            "{}",
            m.predict_mean()
        );
        let mut with_c = model(&PAPER, 0.01);
        with_c.push(1.0).unwrap_or(());
        with_c.push(1.0).unwrap_or(());
        // 0.01 + 1.706 − 0.721 = 0.995
        assert!((with_c.predict_mean() - 0.995).abs() < 1e-12);
        assert_eq!(with_c.history().collect::<Vec<_>>(), vec![1.0, 1.0]);
        assert!(with_c.push(f64::NAN).is_err());
        assert_eq!(with_c.history().collect::<Vec<_>>(), vec![1.0, 1.0]);
        let dc = with_c.dc_gain().unwrap_or(f64::NAN);
        assert!((dc - 1.0 / 0.015).abs() < 1e-9, "{dc}");
    }

    #[test]
    fn opposite_sign_uses_plus() {
        let m = ArModel::new(&[1.0, 0.5], 0.0, 0.0, 0, ArSign::Opposite, false);
        let mut m = m.unwrap_or_else(|e| panic!("{e}"));
        m.push(2.0).unwrap_or(());
        assert!((m.predict_mean() - 1.0).abs() < 1e-15);
    }

    #[test]
    fn paper_roots_and_decay() {
        let m = model(&PAPER, 0.0);
        let roots = m.roots();
        assert_eq!(roots.len(), 2);
        let r0 = roots.first().copied().unwrap_or_default();
        let r1 = roots.get(1).copied().unwrap_or_default();
        assert!((r0.re - 0.9338).abs() < 1e-3 && r0.im == 0.0, "{r0}");
        assert!((r1.re - 0.7722).abs() < 1e-3 && r1.im == 0.0, "{r1}");
        // Free response from a constant history decays toward zero.
        let mut m = m;
        m.push(1.0).unwrap_or(());
        m.push(1.0).unwrap_or(());
        let mut x = 1.0;
        for _ in 0..100 {
            x = m.predict();
            m.push(x).unwrap_or(());
        }
        assert!(x.abs() < 0.02 && x > 0.0, "{x}");
    }

    #[test]
    fn stability_check_names_the_roots() {
        let err = ArModel::new(&PAPER, 0.0, 0.0, 0, ArSign::Opposite, false);
        match err {
            Err(ArError::Unstable { roots }) => {
                let text = ArError::Unstable {
                    roots: roots.clone(),
                }
                .to_string();
                assert!(
                    roots.0.iter().any(|r| (r.re + 2.057).abs() < 1e-3),
                    "{text}"
                );
                assert!(
                    roots.0.iter().any(|r| (r.re - 0.351).abs() < 1e-3),
                    "{text}"
                );
                assert!(text.contains("-2.05"), "{text}");
            }
            other => panic!("expected Unstable, got {other:?}"),
        }
        assert!(ArModel::new(&PAPER, 0.0, 0.0, 0, ArSign::Opposite, true).is_ok());
        // A unit root is unstable too.
        assert!(matches!(
            ArModel::new(&[1.0, -1.0], 0.0, 0.0, 0, ArSign::Matlab, false),
            Err(ArError::Unstable { .. })
        ));
        assert!(matches!(
            ArModel::new(&[1.0], 0.0, 0.0, 0, ArSign::Matlab, false),
            Err(ArError::Order { .. })
        ));
        assert!(matches!(
            ArModel::new(&[2.0, 0.1], 0.0, 0.0, 0, ArSign::Matlab, false),
            Err(ArError::Leading { .. })
        ));
        assert!(matches!(
            ArModel::new(&[1.0, 0.1], 0.0, -1.0, 0, ArSign::Matlab, false),
            Err(ArError::NonFinite { .. })
        ));
    }

    #[test]
    fn general_root_path_agrees_with_closed_form() {
        // (z − 0.5)(z + 0.25)(z² − z + 0.5): roots 0.5, −0.25, 0.5 ± 0.5i.
        let poly = [1.0, -1.25, 0.625, 0.0, -0.0625];
        let roots = polynomial_roots(&poly);
        assert_eq!(roots.len(), 4);
        for want in [
            Complex::new(0.5, 0.0),
            Complex::new(-0.25, 0.0),
            Complex::new(0.5, 0.5),
            Complex::new(0.5, -0.5),
        ] {
            assert!(
                roots.iter().any(|r| (r - want).norm() < 1e-9),
                "{want} not in {roots:?}"
            );
        }
        // A cubic with a zero cubic term reduces to the quadratic's roots plus 0.
        let cubic = polynomial_roots(&[1.0, -1.706, 0.721, 0.0]);
        let quad = polynomial_roots(&PAPER);
        for q in quad {
            assert!(cubic.iter().any(|r| (r - q).norm() < 1e-9));
        }
    }

    #[test]
    fn resampling_moves_poles() {
        let a2 = resample_a_poly(&PAPER, 2.0).unwrap_or_default();
        let roots = polynomial_roots(&a2);
        let orig = polynomial_roots(&PAPER);
        for o in orig {
            assert!(roots.iter().any(|r| (r - o * o).norm() < 1e-9));
        }
        let same = resample_a_poly(&PAPER, 1.0).unwrap_or_default();
        for (x, y) in same.iter().zip(PAPER) {
            assert!((x - y).abs() < 1e-12);
        }
        assert!(matches!(
            resample_a_poly(&[1.0, 0.5], 0.5),
            Err(ArError::CannotResample { .. })
        ));
    }

    fn synthetic(phi: [f64; 2], c: f64, sigma: f64, len: usize, seed: u64) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut out = Vec::with_capacity(len);
        let (mut x1, mut x2) = (0.0, 0.0);
        for i in 0..len + 500 {
            let x = c + phi[0] * x1 + phi[1] * x2 + sigma * standard_normal(&mut rng);
            x2 = x1;
            x1 = x;
            if i >= 500 {
                out.push(x);
            }
        }
        out
    }

    #[test]
    fn fits_recover_known_coefficients() {
        // The paper's model with c = 0.01, σ = 0.01, 100 000 samples, seed 7: both estimators within 0.01 of
        // a1 = −1.706, a2 = 0.721 (observed: LS −1.7019/0.7166, YW −1.7007/0.7155; the standard error at this
        // length is ≈ 0.002), σ within 5 %.
        let series = synthetic([1.706, -0.721], 0.01, 0.01, 100_000, 7);
        for (fit, tol) in [
            (fit_least_squares(&series, 2), 0.01),
            (fit_yule_walker(&series, 2), 0.01),
        ] {
            let fit = fit.unwrap_or_else(|e| panic!("{e}"));
            let a1 = fit.a_poly.get(1).copied().unwrap_or(f64::NAN);
            let a2 = fit.a_poly.get(2).copied().unwrap_or(f64::NAN);
            assert_eq!(fit.a_poly.first().copied(), Some(1.0));
            assert!((a1 + 1.706).abs() < tol, "a1 = {a1}");
            assert!((a2 - 0.721).abs() < tol, "a2 = {a2}");
            assert!(
                (fit.noise_sigma - 0.01).abs() < 0.0005,
                "sigma = {}",
                fit.noise_sigma
            );
            // Steady state c/(1+a1+a2) = 0.667 recovered within 5 %.
            let level = fit.c / (1.0 + a1 + a2);
            assert!((level - 0.01 / 0.015).abs() < 0.05 * 0.667, "level {level}");
        }
    }

    #[test]
    fn fit_errors() {
        assert!(matches!(
            fit_least_squares(&[1.0; 3], 2),
            Err(FitError::TooShort { .. })
        ));
        assert!(matches!(
            fit_least_squares(&[1.0; 30], 0),
            Err(FitError::Order { .. })
        ));
        assert!(matches!(
            fit_yule_walker(&[1.0; 30], 2),
            Err(FitError::Singular { .. })
        ));
        let mut s = synthetic([0.5, 0.1], 0.0, 1.0, 100, 1);
        if let Some(v) = s.get_mut(10) {
            *v = f64::NAN;
        }
        assert!(matches!(
            fit_least_squares(&s, 2),
            Err(FitError::NonFinite { index: 10, .. })
        ));
    }
}
