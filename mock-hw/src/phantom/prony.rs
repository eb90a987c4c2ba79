//! The Prony series in force space, one material point at a time: the exact step coefficients
//! and the update with unilateral contact (`docs/physics.md` §4.2–§4.3). The phantom's single
//! history and the moving contact's strip both advance their points with [`relax_point`].

use super::config::MAX_PRONY_TERMS;

pub(super) const N: usize = MAX_PRONY_TERMS;

/// A 3 × 3 matrix, row-major.
type Mat = [[f64; N]; N];

fn mat_mul(a: &Mat, b: &Mat) -> Mat {
    let mut c = [[0.0; N]; N];
    for (i, row) in c.iter_mut().enumerate() {
        for (j, cell) in row.iter_mut().enumerate() {
            *cell = (0..N).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

/// e^{A}: scaling and squaring with a Taylor series (the matrices here are small and their
/// eigenvalues real and non-positive, so this converges to rounding error).
fn mat_exp(a: &Mat) -> Mat {
    let norm = a
        .iter()
        .map(|row| row.iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let mut squarings = 0;
    let mut scale = 1.0;
    while norm * scale > 0.25 && squarings < 64 {
        scale *= 0.5;
        squarings += 1;
    }
    let scaled: Mat = a.map(|row| row.map(|v| v * scale));
    let mut result: Mat = core::array::from_fn(|i| core::array::from_fn(|j| f64::from(i == j)));
    let mut term = result;
    for order in 1..=16 {
        term = mat_mul(&term, &scaled).map(|row| row.map(|v| v / f64::from(order)));
        for (r, t) in result.iter_mut().zip(term.iter()) {
            for (x, y) in r.iter_mut().zip(t.iter()) {
                *x += y;
            }
        }
    }
    for _ in 0..squarings {
        result = mat_mul(&result, &result);
    }
    result
}

/// Step-size dependent coefficients of the exact exponential update, cached per Δt.
#[derive(Debug, Clone, Copy)]
pub(super) struct StepCoefficients {
    /// The step the coefficients are for, s.
    pub(super) dt_s: f64,
    /// e^{−Δt/τ_k} per arm.
    decay: [f64; N],
    /// 1 − (1 − e^{−Δt/τ_k})·τ_k/Δt per arm: weight of the end-of-step input for a linear
    /// input ramp.
    ramp: [f64; N],
    /// e^{A·Δt} with A_kj = (f_j − δ_kj)/τ_k: free recovery (zero load) of the internal
    /// variables, which the dent couples.
    free: Mat,
}

impl StepCoefficients {
    pub(super) fn new(dt_s: f64, fraction: &[f64; N], tau_s: &[f64; N], arms: usize) -> Self {
        let mut decay = [1.0; N];
        let mut ramp = [0.0; N];
        for ((d, r), tau) in decay.iter_mut().zip(ramp.iter_mut()).zip(tau_s).take(arms) {
            let x = dt_s / tau;
            (*d, *r) = if x < 1e-3 {
                // Series of 1 − (1 − e^{−x})/x, exact to O(x⁴).
                ((-x).exp(), x * (0.5 - x * (1.0 / 6.0 - x / 24.0)))
            } else {
                let em1 = (-x).exp_m1();
                (1.0 + em1, 1.0 + em1 / x)
            };
        }
        let mut a: Mat = [[0.0; N]; N];
        for (k, row) in a.iter_mut().enumerate().take(arms) {
            for (j, cell) in row.iter_mut().enumerate().take(arms) {
                let delta = f64::from(k == j);
                *cell = (fraction[j] - delta) * dt_s / tau_s[k];
            }
        }
        let mut free = mat_exp(&a);
        // Unused slots keep nothing.
        for (k, row) in free.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                if k >= arms || j >= arms {
                    *v = 0.0;
                }
            }
        }
        Self {
            dt_s,
            decay,
            ramp,
            free,
        }
    }
}

/// One material point of the Prony series in force space, advanced over one step whose
/// coefficients are `c`: Lee–Radok while loading, a coupled free recovery of the dent while the
/// surface recovers more slowly than the load falls (`docs/physics.md` §4.3). `internal` holds
/// the arms' relaxed parts and `input` the elastic input at the end of the last step, both in
/// newtons; the return is the point's force, >= 0.
#[inline]
pub(super) fn relax_point(
    c: &StepCoefficients,
    fraction: &[f64; N],
    arms: usize,
    internal: &mut [f64; N],
    input: &mut f64,
    elastic_n: f64,
) -> f64 {
    let u0 = *input;
    // Exact update of dq_k/dt = (u − q_k)/τ_k for u linear over the step (Lee–Radok while
    // loading).
    let mut q_contact = *internal;
    let mut relaxed_n = 0.0;
    for (k, q) in q_contact.iter_mut().enumerate().take(arms) {
        *q = c.decay[k] * *q + (1.0 - c.decay[k]) * u0 + (elastic_n - u0) * c.ramp[k];
        relaxed_n += fraction[k] * *q;
    }
    let f_contact = elastic_n - relaxed_n;
    if f_contact >= 0.0 {
        *internal = q_contact;
        *input = elastic_n;
        f_contact
    } else {
        // The surface recovers more slowly than the probe retracts: contact is lost and
        // the dent creeps back under zero load.
        let q0 = *internal;
        let mut dent_n = 0.0;
        for (k, q) in internal.iter_mut().enumerate().take(arms) {
            *q = c.free[k]
                .iter()
                .zip(&q0)
                .take(arms)
                .map(|(m, q)| m * q)
                .sum();
            dent_n += fraction[k] * *q;
        }
        *input = elastic_n.max(dent_n);
        (elastic_n - dent_n).max(0.0)
    }
}
