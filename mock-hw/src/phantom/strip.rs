//! Relaxation under a moving contact: the material under the indenter as a strip of points along
//! the phantom's x axis (the default sinusoid axis), each with its own Prony history
//! (`docs/physics.md` §4.4).
//!
//! The elastic force of each step is shared among the points under the contact in proportion to
//! the Hertz pressure integrated across the strip, w(x) ∝ 1 − (x − X)²/a² for |x − X| < a
//! (X the probe's x, a = √(R·d)); each point relaxes and loses contact on its own, and the force
//! is the sum. This is the local (Winkler-foundation) reading of viscoelastic contact that
//! rolling and sliding analyses use (Johnson, *Contact Mechanics*, 1985, ch. 9): the points
//! interact only through the shared elastic total. A probe that does not move sideways loads
//! every point in the same proportion, and the strip then gives the single-point law exactly
//! for a step indentation.

use super::prony::{N, StepCoefficients, relax_point};

/// Width of one material point, mm [harness choice: the contact at the protocol's shallowest
/// 0.25 mm step has a radius of √(4 · 0.25) = 1 mm, which this resolves in 8 points].
pub(super) const BIN_MM: f64 = 0.25;
/// Points in the strip: ±16 mm around the first contact [harness choice: wider than the 6 mm
/// contact radius plus the lateral travel of any protocol; material beyond it is fresh].
pub(super) const BINS: usize = 128;

/// The strip's state.
#[derive(Debug, Clone)]
pub(super) struct Strip {
    /// x of the strip's centre (the first contact), mm; `None` before any contact.
    centre_mm: Option<f64>,
    /// Each point's arms' relaxed parts, N.
    internal: Vec<[f64; N]>,
    /// Each point's elastic input at the end of the last step, N.
    input: Vec<f64>,
    /// Points that hold any state: `lo..hi`.
    lo: usize,
    hi: usize,
    /// This step's weights, scratch.
    weight: Vec<f64>,
}

impl Default for Strip {
    fn default() -> Self {
        Self {
            centre_mm: None,
            internal: vec![[0.0; N]; BINS],
            input: vec![0.0; BINS],
            lo: BINS,
            hi: 0,
            weight: vec![0.0; BINS],
        }
    }
}

impl Strip {
    /// Advances every point over one step and returns the total force, N.
    pub(super) fn step(
        &mut self,
        c: &StepCoefficients,
        fraction: &[f64; N],
        arms: usize,
        elastic_n: f64,
        x_mm: f64,
        radius_mm: f64,
    ) -> f64 {
        let loaded = elastic_n > 0.0 && x_mm.is_finite();
        if loaded && self.centre_mm.is_none() {
            self.centre_mm = Some(x_mm);
        }
        let Some(centre) = self.centre_mm else {
            return 0.0;
        };
        // The footprint's weights; the share of points beyond the strip is fresh material,
        // which answers elastically.
        self.weight.iter_mut().for_each(|w| *w = 0.0);
        let mut fresh_n = 0.0;
        if loaded {
            let half = BINS as f64 / 2.0;
            // Far-away probes are clamped: beyond ±2·BINS points nothing is in the strip.
            let u = ((x_mm - centre) / BIN_MM + half).clamp(-2.0 * BINS as f64, 3.0 * BINS as f64);
            let reach = (radius_mm / BIN_MM).max(0.5);
            // Both bounds are within ±4·BINS: the casts cannot overflow.
            let first = (u - reach).floor() as i64;
            let last = (u + reach).ceil() as i64;
            let mut sum = 0.0;
            for b in first..last {
                let xi = (b as f64 + 0.5 - u) / reach;
                sum += (1.0 - xi * xi).max(0.0);
            }
            if sum > 0.0 {
                let scale = elastic_n / sum;
                for b in first..last {
                    let xi = (b as f64 + 0.5 - u) / reach;
                    let w = (1.0 - xi * xi).max(0.0) * scale;
                    match usize::try_from(b) {
                        Ok(i) if i < BINS => {
                            self.weight[i] = w;
                            self.lo = self.lo.min(i);
                            self.hi = self.hi.max(i + 1);
                        }
                        _ => fresh_n += w,
                    }
                }
            } else {
                fresh_n = elastic_n;
            }
        }
        let mut total = fresh_n;
        for b in self.lo..self.hi {
            total += relax_point(
                c,
                fraction,
                arms,
                &mut self.internal[b],
                &mut self.input[b],
                self.weight[b],
            );
        }
        total
    }
}
