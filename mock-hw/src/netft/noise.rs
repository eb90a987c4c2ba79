//! Seeded standard-normal noise for the emulated transducer: the ziggurat method of Marsaglia and
//! Tsang ("The Ziggurat Method for Generating Random Variables", J. Stat. Software 5(8), 2000), with
//! 256 layers as in Doornik's ZIGNOR and `rand_distr`.
//!
//! The box adds six normal draws to every sample (three forces, three torques); at 1–7 kHz that is
//! the hottest random stream of a simulated trial. Box–Muller costs a logarithm, a square root and a
//! cosine per draw; the ziggurat returns after one 64-bit draw, one multiply and one compare
//! ≈ 99 % of the time. Exact: the layers cover the density, and the rare wedge and tail cases are
//! sampled exactly (the tail by Marsaglia's 1964 exponential method). Deterministic: the tables are
//! computed, not read, and the uniform bits come from [`NoiseRng`], xoshiro256++ (Blackman and
//! Vigna 2018) seeded from one u64 through SplitMix64 — statistically excellent, and several times
//! cheaper per word than ChaCha8, which this stream does not need (it is noise, not a secret).

use std::sync::OnceLock;

/// The noise generator: xoshiro256++ seeded through SplitMix64.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct NoiseRng {
    s: [u64; 4],
}

impl NoiseRng {
    /// A generator for `seed` (every seed, 0 included, gives a valid non-zero state).
    pub(crate) fn seed_from_u64(seed: u64) -> Self {
        let mut z = crate::seed::SplitMix64::new(seed);
        Self {
            s: [z.next_u64(), z.next_u64(), z.next_u64(), z.next_u64()],
        }
    }

    /// The next 64 random bits.
    #[inline]
    pub(crate) fn next_u64(&mut self) -> u64 {
        let [s0, s1, s2, s3] = self.s;
        let result = s0.wrapping_add(s3).rotate_left(23).wrapping_add(s0);
        let t = s1 << 17;
        let s2 = s2 ^ s0;
        let s3 = s3 ^ s1;
        let s1 = s1 ^ s2;
        let s0 = s0 ^ s3;
        let s2 = s2 ^ t;
        let s3 = s3.rotate_left(45);
        self.s = [s0, s1, s2, s3];
        result
    }
}

/// Number of layers.
const LAYERS: usize = 256;
/// Right edge of the base layer (the tail starts here), for 256 layers.
const R: f64 = 3.654_152_885_361_009;
/// Area of each layer (and of the base strip plus the tail), for 256 layers and the unnormalised
/// density `exp(-x²/2)`.
const V: f64 = 0.004_928_673_233_99;

/// The layer edges `x[i]` (decreasing, `x[256] = 0`) and the density at them.
struct Tables {
    x: [f64; LAYERS + 1],
    f: [f64; LAYERS + 1],
}

fn density(x: f64) -> f64 {
    (-0.5 * x * x).exp()
}

fn tables() -> &'static Tables {
    static TABLES: OnceLock<Tables> = OnceLock::new();
    TABLES.get_or_init(|| {
        let mut x = [0.0; LAYERS + 1];
        // x[0] is the width of a rectangle of area V and height f(R): the base strip plus the tail
        // are sampled as if they were that rectangle.
        x[0] = V / density(R);
        x[1] = R;
        for i in 2..LAYERS {
            // The layer above has the same area V: f(x_i) = f(x_{i-1}) + V / x_{i-1}.
            x[i] = (-2.0 * (V / x[i - 1] + density(x[i - 1])).ln()).sqrt();
        }
        x[LAYERS] = 0.0;
        let f = x.map(density);
        Tables { x, f }
    })
}

/// A uniform draw in `[0, 1)` with 53 random bits.
fn uniform01(rng: &mut NoiseRng) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// A uniform draw in the open interval `(0, 1)` (safe to take the logarithm of).
fn uniform_open01(rng: &mut NoiseRng) -> f64 {
    ((rng.next_u64() >> 12) as f64 + 0.5) * (1.0 / (1u64 << 52) as f64)
}

/// One standard-normal draw from `rng` (the box draws through [`add_noise`]).
#[cfg(test)]
fn standard_normal(rng: &mut NoiseRng) -> f64 {
    draw(rng, tables())
}

/// Adds noise to a wrench: `sd_force` times a standard-normal draw to each force (Fx, Fy, Fz), then
/// `sd_torque` times one to each torque, in that order; an axis whose deviation is not positive
/// draws nothing. Exactly six (or fewer) [`standard_normal`] calls, with the tables fetched once.
#[inline]
pub(crate) fn add_noise(rng: &mut NoiseRng, wrench: &mut [f64; 6], sd_force: f64, sd_torque: f64) {
    let t = tables();
    for (i, x) in wrench.iter_mut().enumerate() {
        let sd = if i < 3 { sd_force } else { sd_torque };
        if sd > 0.0 {
            *x += sd * draw(rng, t);
        }
    }
}

/// One draw with the tables at hand. The common case (inside a layer's rectangle, ≈ 99 % of
/// draws) is inlined into the caller; the wedge and the tail are in [`standard_normal_slow`].
#[inline(always)]
fn draw(rng: &mut NoiseRng, t: &Tables) -> f64 {
    let bits = rng.next_u64();
    // The low 8 bits pick the layer; the high 52 bits (disjoint from them) give u in (-1, 1).
    let i = (bits & 0xff) as usize;
    // `bits >> 12 < 2^52` converts exactly through i64 too (one instruction rather than the
    // unsigned sequence).
    let u = (((bits >> 12) as i64) as f64 + 0.5) * (2.0 / (1u64 << 52) as f64) - 1.0;
    if let (Some(&xi), Some(&xi1)) = (t.x.get(i), t.x.get(i + 1)) {
        let x = u * xi;
        if x.abs() < xi1 {
            // Inside the layer's rectangle, under the density for sure.
            return x;
        }
    }
    standard_normal_slow(rng, t, i, u)
}

/// The rest of [`standard_normal`]'s first round (layer `i`, uniform `u`: the wedge or the tail),
/// then further rounds until one accepts.
#[cold]
#[inline(never)]
fn standard_normal_slow(rng: &mut NoiseRng, t: &Tables, mut i: usize, mut u: f64) -> f64 {
    // Bounded: each round accepts with probability > 0.98; 10⁴ rejections in a row are impossible
    // in practice, and the fallback is the mean.
    for round in 0..10_000 {
        if round > 0 {
            let bits = rng.next_u64();
            i = (bits & 0xff) as usize;
            u = ((bits >> 12) as f64 + 0.5) * (2.0 / (1u64 << 52) as f64) - 1.0;
        }
        let (Some(&xi), Some(&xi1)) = (t.x.get(i), t.x.get(i + 1)) else {
            continue;
        };
        let x = u * xi;
        if x.abs() < xi1 {
            return x;
        }
        if i == 0 {
            // The tail beyond R (Marsaglia 1964).
            for _ in 0..10_000 {
                let tx = uniform_open01(rng).ln() / R;
                let ty = uniform_open01(rng).ln();
                if -2.0 * ty >= tx * tx {
                    return if u < 0.0 { tx - R } else { R - tx };
                }
            }
            return 0.0;
        }
        let (Some(&fi), Some(&fi1)) = (t.f.get(i), t.f.get(i + 1)) else {
            continue;
        };
        // The wedge between the layer's rectangle and the density.
        if fi1 + (fi - fi1) * uniform01(rng) < density(x) {
            return x;
        }
    }
    0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The single-loop formulation the split fast/slow path replaced: every draw must match it bit
    /// for bit (a seed reproduces a trial).
    fn reference_standard_normal(rng: &mut NoiseRng) -> f64 {
        let t = tables();
        for _ in 0..10_000 {
            let bits = rng.next_u64();
            let i = (bits & 0xff) as usize;
            let u = ((bits >> 12) as f64 + 0.5) * (2.0 / (1u64 << 52) as f64) - 1.0;
            let (Some(&xi), Some(&xi1)) = (t.x.get(i), t.x.get(i + 1)) else {
                continue;
            };
            let x = u * xi;
            if x.abs() < xi1 {
                return x;
            }
            if i == 0 {
                for _ in 0..10_000 {
                    let tx = uniform_open01(rng).ln() / R;
                    let ty = uniform_open01(rng).ln();
                    if -2.0 * ty >= tx * tx {
                        return if u < 0.0 { tx - R } else { R - tx };
                    }
                }
                return 0.0;
            }
            let (Some(&fi), Some(&fi1)) = (t.f.get(i), t.f.get(i + 1)) else {
                continue;
            };
            if fi1 + (fi - fi1) * uniform01(rng) < density(x) {
                return x;
            }
        }
        0.0
    }

    #[test]
    fn add_noise_draws_in_axis_order_and_skips_zero_deviations() {
        let mut a = NoiseRng::seed_from_u64(3);
        let mut b = NoiseRng::seed_from_u64(3);
        let mut w = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        add_noise(&mut a, &mut w, 0.5, 0.0);
        let expected: Vec<f64> = (0..3)
            .map(|i| f64::from(i + 1) + 0.5 * reference_standard_normal(&mut b))
            .chain([4.0, 5.0, 6.0])
            .collect();
        assert_eq!(w.to_vec(), expected);
        assert_eq!(a, b, "no draw for the torque axes");
        let mut w = [0.0; 6];
        add_noise(&mut a, &mut w, 0.25, 0.125);
        for (i, x) in w.iter().enumerate() {
            let sd = if i < 3 { 0.25 } else { 0.125 };
            assert_eq!(
                x.to_bits(),
                (sd * reference_standard_normal(&mut b)).to_bits()
            );
        }
    }

    #[test]
    fn draws_match_the_single_loop_reference_bit_for_bit() {
        for seed in [0, 1, 7, 0xdead_beef] {
            let mut fast = NoiseRng::seed_from_u64(seed);
            let mut slow = NoiseRng::seed_from_u64(seed);
            let mut tails_and_wedges = 0u32;
            for n in 0..300_000 {
                let a = standard_normal(&mut fast);
                let b = reference_standard_normal(&mut slow);
                assert_eq!(a.to_bits(), b.to_bits(), "seed {seed}, draw {n}");
                tails_and_wedges += u32::from(a.abs() > R);
            }
            assert_eq!(fast, slow, "the generators consumed the same words");
            assert!(tails_and_wedges > 0, "the tail was exercised");
        }
    }

    #[test]
    fn xoshiro256plusplus_matches_the_reference_sequence() {
        // The reference implementation (xoshiro256plusplus.c) from the state {1, 2, 3, 4}.
        let mut rng = NoiseRng { s: [1, 2, 3, 4] };
        let expected = [
            41_943_041_u64,
            58_720_359,
            3_588_806_011_781_223,
            3_591_011_842_654_386,
        ];
        for e in expected {
            assert_eq!(rng.next_u64(), e);
        }
    }

    #[test]
    fn tables_match_the_published_ziggurat_constants() {
        let t = tables();
        // Marsaglia & Tsang / rand_distr ZIG_NORM_X[0], [2], F[0], F[1].
        assert!((t.x[0] - 3.910_757_959_537_09).abs() < 1e-12, "{}", t.x[0]);
        assert!((t.x[2] - 3.449_278_298_560_964).abs() < 1e-12, "{}", t.x[2]);
        assert!((t.f[0] - 0.000_477_467_764_586_655).abs() < 1e-15);
        assert!((t.f[1] - 0.001_260_285_930_498_598).abs() < 1e-15);
        // The recursion must close at the top: the last layer ends near the mode.
        assert!(
            t.x[LAYERS - 1] > 0.0 && t.x[LAYERS - 1] < 0.3,
            "{}",
            t.x[LAYERS - 1]
        );
        assert!(t.x.windows(2).all(|w| w[0] > w[1]));
    }

    #[test]
    fn moments_and_tails_are_those_of_a_standard_normal() {
        let mut rng = NoiseRng::seed_from_u64(12);
        let n = 400_000;
        let (mut sum, mut sum2, mut sum4) = (0.0, 0.0, 0.0);
        let (mut beyond_1, mut beyond_2, mut beyond_3) = (0u32, 0u32, 0u32);
        for _ in 0..n {
            let x = standard_normal(&mut rng);
            sum += x;
            sum2 += x * x;
            sum4 += x * x * x * x;
            beyond_1 += u32::from(x.abs() > 1.0);
            beyond_2 += u32::from(x.abs() > 2.0);
            beyond_3 += u32::from(x.abs() > 3.0);
        }
        let nf = f64::from(n);
        let mean = sum / nf;
        let var = sum2 / nf - mean * mean;
        let kurt = sum4 / nf / (var * var);
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.01, "variance {var}");
        assert!((kurt - 3.0).abs() < 0.05, "kurtosis {kurt}");
        // P(|X| > k) = 0.3173, 0.0455, 0.0027.
        let p = |c: u32| f64::from(c) / nf;
        assert!((p(beyond_1) - 0.3173).abs() < 0.003, "{}", p(beyond_1));
        assert!((p(beyond_2) - 0.0455).abs() < 0.0015, "{}", p(beyond_2));
        assert!((p(beyond_3) - 0.0027).abs() < 0.0004, "{}", p(beyond_3));
    }

    #[test]
    fn the_distribution_function_matches_at_many_points() {
        // The empirical distribution function against Φ at a grid of points (tabulated values).
        let phi = [
            (-2.5, 0.006_209_665),
            (-1.5, 0.066_807_201),
            (-0.5, 0.308_537_539),
            (0.0, 0.5),
            (0.5, 0.691_462_461),
            (1.5, 0.933_192_799),
            (2.5, 0.993_790_335),
        ];
        let mut rng = NoiseRng::seed_from_u64(99);
        let draws: Vec<f64> = (0..200_000).map(|_| standard_normal(&mut rng)).collect();
        for (x, expected) in phi {
            let below = draws.iter().filter(|&&d| d < x).count() as f64 / draws.len() as f64;
            assert!(
                (below - expected).abs() < 0.004,
                "Φ({x}) = {below}, want {expected}"
            );
        }
    }

    #[test]
    fn same_seed_same_noise_other_seed_other_noise() {
        let draw = |seed| {
            let mut rng = NoiseRng::seed_from_u64(seed);
            (0..64)
                .map(|_| standard_normal(&mut rng))
                .collect::<Vec<_>>()
        };
        assert_eq!(draw(5), draw(5));
        assert_ne!(draw(5), draw(6));
    }
}
