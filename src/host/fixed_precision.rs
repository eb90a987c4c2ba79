//! Numbers for people: to a fixed precision, with units. The device and event types render
//! themselves (`Display`); these are the plain numbers and vectors they and the command line share.

/// A number to at most 3 decimals, trailing zeros dropped (`25`, `32.1`, `0.3` for
/// 0.30000000000000004).
pub fn num(v: f64) -> String {
    let text = format!("{v:.3}");
    let text = if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.').to_owned()
    } else {
        text
    };
    if text == "-0" { "0".into() } else { text }
}

/// `(x, y, z) mm` to 3 decimals.
pub fn position_mm(p: [f64; 3]) -> String {
    format!("({:.3}, {:.3}, {:.3}) mm", p[0], p[1], p[2])
}

/// A wrench (Fx Fy Fz Tx Ty Tz): forces in N to 4 decimals, torques in N·m to 6.
pub fn wrench(w: &[f64; 6]) -> String {
    format!(
        "Fx {:.4} Fy {:.4} Fz {:.4} N, Tx {:.6} Ty {:.6} Tz {:.6} N·m",
        w[0], w[1], w[2], w[3], w[4], w[5]
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::host::safety::Violation;

    #[test]
    fn numbers_drop_float_tails_and_trailing_zeros() {
        assert_eq!(num(0.1 + 0.2), "0.3");
        assert_eq!(num(25.0), "25");
        assert_eq!(num(32.1), "32.1");
        assert_eq!(num(-0.0001), "0");
        assert_eq!(num(-2.5), "-2.5");
    }

    #[test]
    fn a_box_violation_prints_the_target_to_three_decimals() {
        let v = Violation::OutsideEnvelope {
            target_mm: [0.1 + 0.2, 1.0 / 3.0, 520.0],
        };
        assert_eq!(
            v.to_string(),
            "target (0.300, 0.333, 520.000) mm is outside the safety monitor's box"
        );
    }

    #[test]
    fn a_wrench_has_fixed_decimals_per_unit() {
        assert_eq!(
            wrench(&[0.1 + 0.2, -1.0, 2.0, 0.001, 0.0, -0.5]),
            "Fx 0.3000 Fy -1.0000 Fz 2.0000 N, Tx 0.001000 Ty 0.000000 Tz -0.500000 N·m"
        );
    }
}
