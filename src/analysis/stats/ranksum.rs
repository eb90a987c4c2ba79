//! The exact Wilcoxon rank-sum (Mann–Whitney U) test, with ties.
//!
//! The null distribution is computed exactly, by counting every way to choose the `n_x` ranks of the
//! first sample among the pooled **mid-ranks** (dynamic programming over the doubled ranks, which are
//! integers). Without ties this is the classic table (for 5 vs 5: 252 equally likely splits, smallest
//! two-sided p = 2/252 = 0.00794); with ties it is the exact permutation distribution over the actual
//! mid-ranks, which SciPy and statrs do not offer (they refuse or fall back to a normal approximation).
//!
//! Not statrs: statrs 0.19.1's exact mode returns wrong p-values whenever `len(x) <= len(y)`
//! (checked against SciPy's `mannwhitneyu(method="exact")`); the tests below pin the cases it gets wrong.

use serde::{Deserialize, Serialize};

/// Largest pooled sample for which the exact distribution is computed (counts stay exact in `u128`:
/// C(120, 60) ≈ 9.7·10³⁴ < 2¹²⁸ ≈ 3.4·10³⁸).
pub const RANKSUM_POOLED_MAX: usize = 120;

/// Why a rank-sum test cannot be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RankSumError {
    /// One sample has no values.
    #[error("rank-sum: sample `{sample}` is empty")]
    EmptySample {
        /// `"x"` or `"y"`.
        sample: &'static str,
    },
    /// A value is NaN or infinite.
    #[error("rank-sum: sample `{sample}` value {index} is not finite ({value})")]
    NotFinite {
        /// `"x"` or `"y"`.
        sample: &'static str,
        /// Position in the sample.
        index: usize,
        /// The value.
        value: f64,
    },
    /// The pooled sample is too large for the exact distribution.
    #[error("rank-sum: pooled size {pooled} exceeds the exact limit {max}")]
    TooLarge {
        /// n_x + n_y.
        pooled: usize,
        /// [`RANKSUM_POOLED_MAX`].
        max: usize,
    },
}

/// The result of an exact rank-sum test of `x` against `y`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RankSum {
    /// Size of `x`.
    pub n_x: usize,
    /// Size of `y`.
    pub n_y: usize,
    /// Sum of the (mid-)ranks of `x` in the pooled sample.
    pub w_x: f64,
    /// Mann–Whitney U of `x`: `w_x − n_x(n_x+1)/2` (the number of pairs with x > y, ties counting ½).
    pub u_x: f64,
    /// Whether the pooled sample has ties (the exact distribution is then over mid-ranks).
    pub ties: bool,
    /// P(W ≤ w_x) under the null: the one-sided p for "x tends to be smaller than y".
    pub p_less: f64,
    /// P(W ≥ w_x) under the null: the one-sided p for "x tends to be larger than y".
    pub p_greater: f64,
    /// Two-sided p: min(1, 2·min(p_less, p_greater)), as SciPy's and R's exact tests report it.
    pub p_two_sided: f64,
}

fn check(sample: &'static str, values: &[f64]) -> Result<(), RankSumError> {
    if values.is_empty() {
        return Err(RankSumError::EmptySample { sample });
    }
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(RankSumError::NotFinite {
            sample,
            index,
            value: values[index],
        }),
        None => Ok(()),
    }
}

/// Doubled mid-ranks (integers) of the pooled sample, in the pooled order `x ++ y`, and whether
/// there were ties.
fn doubled_midranks(pooled: &[f64]) -> (Vec<u64>, bool) {
    let mut order: Vec<usize> = (0..pooled.len()).collect();
    order.sort_by(|&a, &b| pooled[a].total_cmp(&pooled[b]));
    let mut ranks = vec![0_u64; pooled.len()];
    let mut ties = false;
    let mut start = 0;
    while start < order.len() {
        let mut end = start + 1;
        while end < order.len() && pooled[order[end]].total_cmp(&pooled[order[start]]).is_eq() {
            // Exact equality on purpose: ties are values that are the same to the bit.
            end += 1;
        }
        ties |= end - start > 1;
        // Ranks start..end (1-based start+1..=end); their mean doubled is (start+1)+end.
        let doubled = (start + 1 + end) as u64;
        for &i in &order[start..end] {
            ranks[i] = doubled;
        }
        start = end;
    }
    (ranks, ties)
}

/// Exact two-sided Wilcoxon rank-sum test of `x` against `y`.
pub fn rank_sum_exact(x: &[f64], y: &[f64]) -> Result<RankSum, RankSumError> {
    check("x", x)?;
    check("y", y)?;
    let pooled_len = x.len() + y.len();
    if pooled_len > RANKSUM_POOLED_MAX {
        return Err(RankSumError::TooLarge {
            pooled: pooled_len,
            max: RANKSUM_POOLED_MAX,
        });
    }
    let pooled: Vec<f64> = x.iter().chain(y).copied().collect();
    let (ranks, ties) = doubled_midranks(&pooled);
    let observed: u64 = ranks[..x.len()].iter().sum();
    let sum_max: u64 = ranks.iter().sum();

    // counts[k][s]: ways to choose k of the ranks seen so far with doubled sum s.
    let width = usize::try_from(sum_max).unwrap_or(usize::MAX) + 1;
    let mut counts = vec![vec![0_u128; width]; x.len() + 1];
    counts[0][0] = 1;
    for (seen, &r) in ranks.iter().enumerate() {
        let r = r as usize;
        for k in (1..=x.len().min(seen + 1)).rev() {
            let (lower, upper) = counts.split_at_mut(k);
            let (from, to) = (&lower[k - 1], &mut upper[0]);
            for s in (r..width).rev() {
                to[s] += from[s - r];
            }
        }
    }
    let dist = &counts[x.len()];
    let total: u128 = dist.iter().sum();
    let observed = observed as usize;
    let at_most: u128 = dist[..=observed].iter().sum();
    let at_least: u128 = dist[observed..].iter().sum();
    let p_less = at_most as f64 / total as f64;
    let p_greater = at_least as f64 / total as f64;
    let w_x = observed as f64 / 2.0;
    let n_x = x.len() as f64;
    Ok(RankSum {
        n_x: x.len(),
        n_y: y.len(),
        w_x,
        u_x: w_x - n_x * (n_x + 1.0) / 2.0,
        ties,
        p_less,
        p_greater,
        p_two_sided: (2.0 * p_less.min(p_greater)).min(1.0),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn complete_separation_five_vs_five_is_2_over_252_in_both_orders() {
        let low = [1.0, 2.0, 3.0, 4.0, 5.0];
        let high = [6.0, 7.0, 8.0, 9.0, 10.0];
        let a = rank_sum_exact(&low, &high).unwrap();
        assert!(close(a.p_two_sided, 2.0 / 252.0), "{a:?}");
        assert!(close(a.p_less, 1.0 / 252.0));
        assert!(close(a.p_greater, 1.0));
        assert!(close(a.u_x, 0.0));
        let b = rank_sum_exact(&high, &low).unwrap();
        assert!(close(b.p_two_sided, 2.0 / 252.0));
        assert!(close(b.p_greater, 1.0 / 252.0));
        assert!(close(b.u_x, 25.0));
        assert!((a.p_two_sided - 0.00794).abs() < 5e-6);
    }

    #[test]
    fn scipy_doc_example_in_both_orders_is_0_1111() {
        // The case statrs 0.19.1 gets wrong when n_x < n_y.
        let x = [19.0, 22.0, 16.0, 29.0, 24.0];
        let y = [20.0, 11.0, 17.0, 12.0];
        let a = rank_sum_exact(&x, &y).unwrap();
        let b = rank_sum_exact(&y, &x).unwrap();
        assert!((a.p_two_sided - 0.111_111).abs() < 1e-5, "{a:?}");
        assert!(close(a.p_two_sided, b.p_two_sided));
        assert!(close(a.u_x, 17.0));
    }

    #[test]
    fn the_null_table_for_five_vs_five_matches_the_reference() {
        // The exact null counts of U = 0..12 for 5 vs 5 (Mann & Whitney 1947): 1,1,2,3,5,7,9,11,14,16,18,19,20.
        let counts = [1_u32, 1, 2, 3, 5, 7, 9, 11, 14, 16, 18, 19, 20];
        let mut cumulative = 0;
        for (u, c) in counts.iter().enumerate() {
            cumulative += c;
            // Build x with U = u by moving the largest x values up past y values one rank at a time.
            let mut ranks: Vec<f64> = (1..=5).map(f64::from).collect();
            let mut left = u;
            for i in (0..5).rev() {
                let step = left.min(5);
                ranks[i] += step as f64;
                left -= step;
            }
            let y: Vec<f64> = (1..=10)
                .map(f64::from)
                .filter(|r| !ranks.contains(r))
                .collect();
            let t = rank_sum_exact(&ranks, &y).unwrap();
            assert!(close(t.u_x, u as f64), "u {u}: {t:?}");
            assert!(
                close(t.p_less, f64::from(cumulative) / 252.0),
                "u {u}: {t:?}"
            );
        }
    }

    #[test]
    fn ties_use_the_exact_midrank_permutation_distribution() {
        // x = [1, 2, 2], y = [2, 3]: mid-ranks 1, 3, 3 | 3, 5; W_x = 7 (doubled 14).
        // The exact null is every one of the C(5,3) = 10 subsets of {1,3,3,3,5}: enumerate them.
        let pooled = [1.0, 3.0, 3.0, 3.0, 5.0];
        let mut sums = Vec::new();
        for a in 0..5 {
            for b in a + 1..5 {
                for c in b + 1..5 {
                    sums.push(pooled[a] + pooled[b] + pooled[c]);
                }
            }
        }
        let le = sums.iter().filter(|&&s| s <= 7.0).count() as f64 / 10.0;
        let ge = sums.iter().filter(|&&s| s >= 7.0).count() as f64 / 10.0;
        let t = rank_sum_exact(&[1.0, 2.0, 2.0], &[2.0, 3.0]).unwrap();
        assert!(t.ties);
        assert!(close(t.w_x, 7.0));
        assert!(
            close(t.p_less, le) && close(t.p_greater, ge),
            "{t:?} le {le} ge {ge}"
        );
        assert!(close(t.p_two_sided, (2.0 * le.min(ge)).min(1.0)));
    }

    #[test]
    fn bad_input_is_a_typed_error() {
        assert_eq!(
            rank_sum_exact(&[], &[1.0]),
            Err(RankSumError::EmptySample { sample: "x" })
        );
        assert!(matches!(
            rank_sum_exact(&[1.0], &[2.0, f64::NAN]),
            Err(RankSumError::NotFinite {
                sample: "y",
                index: 1,
                ..
            })
        ));
        let big = vec![1.0; 61];
        assert!(matches!(
            rank_sum_exact(&big, &big),
            Err(RankSumError::TooLarge { pooled: 122, .. })
        ));
    }

    /// Brute force over all subsets: the reference the DP must equal.
    fn brute(x: &[f64], y: &[f64]) -> (f64, f64) {
        let pooled: Vec<f64> = x.iter().chain(y).copied().collect();
        let (ranks, _) = doubled_midranks(&pooled);
        let observed: u64 = ranks[..x.len()].iter().sum();
        let n = pooled.len();
        let (mut le, mut ge, mut total) = (0_u64, 0_u64, 0_u64);
        for mask in 0_u32..(1 << n) {
            if mask.count_ones() as usize != x.len() {
                continue;
            }
            let s: u64 = (0..n)
                .filter(|i| mask & (1 << i) != 0)
                .map(|i| ranks[i])
                .sum();
            total += 1;
            le += u64::from(s <= observed);
            ge += u64::from(s >= observed);
        }
        (le as f64 / total as f64, ge as f64 / total as f64)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(1000))]
        #[test]
        fn dp_equals_brute_force_with_and_without_ties(
            x in prop::collection::vec(0_u8..6, 1..7),
            y in prop::collection::vec(0_u8..6, 1..7),
        ) {
            let x: Vec<f64> = x.into_iter().map(f64::from).collect();
            let y: Vec<f64> = y.into_iter().map(f64::from).collect();
            let t = rank_sum_exact(&x, &y).unwrap();
            let (le, ge) = brute(&x, &y);
            prop_assert!(close(t.p_less, le) && close(t.p_greater, ge), "{:?} vs {} {}", t, le, ge);
            let swapped = rank_sum_exact(&y, &x).unwrap();
            prop_assert!(close(t.p_two_sided, swapped.p_two_sided));
            prop_assert!(t.p_two_sided > 0.0 && t.p_two_sided <= 1.0);
        }
    }
}
