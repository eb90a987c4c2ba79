//! The phantom held to the finite-element reference of `tools/fe/` (`docs/physics.md` §2.4, §3):
//! the default law (`contact = "fe"`) against every tabulated curve, the closed-form surrogate's
//! errors against the same curves, and nodules between the tabulated ones lying between their
//! neighbours.
//!
//! Run with `-- --nocapture` to see every case's error.

use palpate_mock_hw::phantom::{
    ContactModel, Inclusion, Material, Phantom, PhantomConfig, ProbePosition, reference_curve,
};

const DIAMETERS_MM: [f64; 5] = [3.0, 6.0, 9.0, 12.0, 15.0];
const KS: [f64; 3] = [2.8, 10.0, f64::INFINITY];
const THICKNESS_MM: [f64; 2] = [20.0, 40.0];
/// The background modulus the comparisons use, kPa (every force is linear in it).
const E_KPA: f64 = 19.37;
/// A rigid nodule in the phantom's own terms (its modulus ratio has an upper bound of 1e4).
const RIGID_RATIO: f64 = 1e4;

fn phantom(h_mm: f64, nodule: Option<(f64, f64, f64)>, contact: ContactModel) -> Phantom {
    let mut c: PhantomConfig = Material::Elastic.phantom_config();
    c.block.modulus_kpa = E_KPA;
    c.block.thickness_mm = h_mm;
    c.contact = contact;
    if let Some((diameter_mm, k, offset_mm)) = nodule {
        c.inclusions.push(Inclusion {
            diameter_mm,
            top_depth_mm: Inclusion::PAPER_TOP_DEPTH_MM,
            x_mm: offset_mm,
            y_mm: 0.0,
            modulus_ratio: if k.is_infinite() { RIGID_RATIO } else { k },
        });
    }
    Phantom::new(c).expect("a tabulated phantom")
}

fn force(p: &Phantom, depth_mm: f64) -> f64 {
    p.elastic_force_n(ProbePosition {
        x_mm: 0.0,
        y_mm: 0.0,
        depth_mm,
    })
}

fn k_name(k: f64) -> String {
    if k.is_infinite() {
        "rigid".into()
    } else {
        format!("{k}")
    }
}

/// The largest |relative error| of `law(d)` against `reference` over its depths.
fn worst(reference: &[(f64, f64)], law: impl Fn(f64) -> f64) -> (f64, f64) {
    reference
        .iter()
        .map(|&(d, r)| (d, law(d) / r - 1.0))
        .fold(
            (0.0, 0.0),
            |acc, (d, e)| {
                if e.abs() > acc.1.abs() { (d, e) } else { acc }
            },
        )
}

#[test]
fn the_copies_the_crate_embeds_are_the_committed_tables() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    for (copy, table) in [
        ("mock-hw/data/fe_axisym.csv", "tools/fe/tables/axisym.csv"),
        (
            "mock-hw/data/fe_offaxis3d.csv",
            "tools/fe/tables/offaxis3d.csv",
        ),
    ] {
        let a = std::fs::read(format!("{root}/{copy}")).expect(copy);
        let b = std::fs::read(format!("{root}/{table}")).expect(table);
        assert!(a == b, "{copy} differs from {table}: copy the table again");
    }
}

#[test]
fn homogeneous_force_is_within_five_percent_of_the_tables() {
    let mut fails = Vec::new();
    let mut checked = 0;
    for (strain, contact) in [
        ("large", ContactModel::Fe),
        ("small", ContactModel::FeSmallStrain),
    ] {
        for h in THICKNESS_MM {
            let Some(reference) = reference_curve("axisym", strain, h, 0.0, 1.0, 0.0) else {
                println!("homogeneous h = {h} mm: no {strain}-strain table");
                continue;
            };
            checked += 1;
            let reference: Vec<(f64, f64)> =
                reference.into_iter().map(|(d, f)| (d, f * E_KPA)).collect();
            let fe = phantom(h, None, contact);
            let sur = phantom(h, None, ContactModel::Surrogate);
            let (d_fe, e_fe) = worst(&reference, |d| force(&fe, d));
            let (d_sur, e_sur) = worst(&reference, |d| force(&sur, d));
            println!(
                "homogeneous h = {h} mm, {strain} strain: fe law worst {:+.2} % at {d_fe} mm; surrogate worst {:+.2} % at {d_sur} mm",
                100.0 * e_fe,
                100.0 * e_sur
            );
            for &(d, r) in &reference {
                println!(
                    "  d = {d:4.2} mm: table {r:.4} N, fe {:+.2} %, surrogate {:+.2} %",
                    100.0 * (force(&fe, d) / r - 1.0),
                    100.0 * (force(&sur, d) / r - 1.0)
                );
            }
            if e_fe.abs() > 0.05 {
                fails.push(format!(
                    "h = {h}, {strain}: {:+.2} % at {d_fe} mm",
                    100.0 * e_fe
                ));
            }
        }
    }
    assert!(checked > 0, "no homogeneous tables");
    assert!(fails.is_empty(), "{fails:?}");
}

#[test]
fn between_the_knots_the_law_is_within_half_a_percent_of_a_cubic_through_the_table() {
    // The law interpolates F/(E·d^{3/2}) linearly between the 0.25 mm knots; a cubic
    // (Catmull–Rom) through the same knots estimates what that costs at the midpoints.
    let mut checked = 0;
    for (strain, contact) in [
        ("large", ContactModel::Fe),
        ("small", ContactModel::FeSmallStrain),
    ] {
        for (dia, k) in [(0.0, 1.0), (15.0, f64::INFINITY), (9.0, 2.8)] {
            let Some(curve) = reference_curve("axisym", strain, 40.0, dia, k, 0.0) else {
                continue;
            };
            let nodule = (dia > 0.0).then_some((dia, k, 0.0));
            let p = phantom(40.0, nodule, contact);
            let g: Vec<f64> = curve.iter().map(|&(d, f)| f / (d * d.sqrt())).collect();
            let mut worst_e: f64 = 0.0;
            for j in 1..g.len() - 2 {
                let d = 0.5 * (curve[j].0 + curve[j + 1].0);
                let cubic = (-g[j - 1] + 9.0 * g[j] + 9.0 * g[j + 1] - g[j + 2]) / 16.0;
                let reference = cubic * d * d.sqrt() * E_KPA;
                worst_e = worst_e.max((force(&p, d) / reference - 1.0).abs());
            }
            println!(
                "{strain} strain, D {dia} K {}: worst midpoint difference {:.3} %",
                k_name(k),
                100.0 * worst_e
            );
            assert!(worst_e < 0.005, "{strain} D {dia}: {worst_e}");
            checked += 1;
        }
    }
    assert!(checked > 0);
}

/// F_D/F_none of the phantom against the table's, on the axis, every tabulated (h, D, K).
fn nodule_ratio_errors(strain: &str, contact: ContactModel) -> Vec<(String, f64, f64)> {
    let mut out = Vec::new();
    for h in THICKNESS_MM {
        let Some(none) = reference_curve("axisym", strain, h, 0.0, 1.0, 0.0) else {
            continue;
        };
        let plain = phantom(h, None, contact);
        for dia in DIAMETERS_MM {
            for k in KS {
                let Some(nod) = reference_curve("axisym", strain, h, dia, k, 0.0) else {
                    continue;
                };
                let p = phantom(h, Some((dia, k, 0.0)), contact);
                let ratio: Vec<(f64, f64)> = nod
                    .iter()
                    .zip(&none)
                    .map(|(&(d, f), &(_, f0))| (d, f / f0))
                    .collect();
                let (d, e) = worst(&ratio, |d| force(&p, d) / force(&plain, d));
                out.push((format!("h {h} D {dia} K {}", k_name(k)), d, e));
            }
        }
    }
    out
}

#[test]
fn nodule_contrast_on_the_axis_is_within_ten_percent_of_the_tables() {
    let mut checked = 0;
    for (strain, contact) in [
        ("large", ContactModel::Fe),
        ("small", ContactModel::FeSmallStrain),
    ] {
        let errors = nodule_ratio_errors(strain, contact);
        if errors.is_empty() {
            println!("no {strain}-strain nodule curves");
            continue;
        }
        checked += 1;
        let mut fails = Vec::new();
        for (case, d, e) in &errors {
            println!(
                "{strain} strain, {case}: worst ratio error {:+.2} % at {d} mm",
                100.0 * e
            );
            if e.abs() > 0.10 {
                fails.push(case.clone());
            }
        }
        assert!(fails.is_empty(), "{strain}: {fails:?}");
    }
    assert!(checked > 0, "no nodule tables");
}

#[test]
fn the_surrogate_s_nodule_contrast_against_the_tables_case_by_case() {
    // The closed-form surrogate is kept for geometries outside the tables: this prints how far
    // it is from the reference on the tabulated grid, and pins that it overstates the contrast
    // (the reason the tables are the default).
    let mut over = 0;
    let mut cases = 0;
    for strain in ["large", "small"] {
        for (case, d, e) in &nodule_ratio_errors(strain, ContactModel::Surrogate) {
            println!(
                "surrogate vs {strain} strain, {case}: worst ratio error {:+.2} % at {d} mm",
                100.0 * e
            );
            cases += 1;
            if *e > 0.10 {
                over += 1;
            }
        }
    }
    assert!(
        cases > 0 && over > 0,
        "the surrogate meets ±10 % everywhere: make it the default again"
    );
}

#[test]
fn off_axis_contrast_is_within_ten_percent_of_the_three_dimensional_table() {
    let mut checked = 0;
    let mut fails = Vec::new();
    let h = 40.0;
    let Some(none3d) = reference_curve("3d", "small", h, 0.0, 1.0, 0.0) else {
        panic!("no 3D homogeneous curve");
    };
    let plain = phantom(h, None, ContactModel::FeSmallStrain);
    for dia in [3.0, 9.0, 15.0] {
        for rho in [0.0, 1.0, 2.0, 3.0, 5.0, 8.0] {
            let Some(nod) = reference_curve("3d", "small", h, dia, 2.8, rho) else {
                continue;
            };
            let p = phantom(h, Some((dia, 2.8, rho)), ContactModel::FeSmallStrain);
            let ratio: Vec<(f64, f64)> = nod
                .iter()
                .zip(&none3d)
                .map(|(&(d, f), &(_, f0))| (d, f / f0))
                .collect();
            let (d, e) = worst(&ratio, |d| force(&p, d) / force(&plain, d));
            let sur = phantom(h, Some((dia, 2.8, rho)), ContactModel::Surrogate);
            let sur_plain = phantom(h, None, ContactModel::Surrogate);
            let (ds, es) = worst(&ratio, |d| force(&sur, d) / force(&sur_plain, d));
            println!(
                "3D small strain, D {dia} rho {rho}: worst ratio error {:+.2} % at {d} mm (surrogate {:+.2} % at {ds} mm)",
                100.0 * e,
                100.0 * es
            );
            checked += 1;
            if e.abs() > 0.10 {
                fails.push(format!("D {dia} rho {rho}"));
            }
        }
    }
    assert!(checked > 0, "no 3D nodule curves");
    assert!(fails.is_empty(), "{fails:?}");
}

#[test]
fn nodules_between_the_tabulated_ones_lie_between_their_neighbours() {
    // The law interpolates in D between tabulated diameters and in K between tabulated ratios:
    // the force at D = 7.5 lies between D = 6 and 9, and at K = 5 between K = 2.8 and 10.
    let h = 40.0;
    let plain = phantom(h, None, ContactModel::Fe);
    for d in [1.0, 3.0, 5.0, 6.0] {
        let c = |dia: f64, k: f64| force(&phantom(h, Some((dia, k, 0.0)), ContactModel::Fe), d);
        let (c6, c75, c9) = (c(6.0, 2.8), c(7.5, 2.8), c(9.0, 2.8));
        assert!(c6 <= c75 && c75 <= c9, "D at {d} mm: {c6} {c75} {c9}");
        let (k28, k5, k10) = (c(9.0, 2.8), c(9.0, 5.0), c(9.0, 10.0));
        assert!(k28 <= k5 && k5 <= k10, "K at {d} mm: {k28} {k5} {k10}");
        assert!(force(&plain, d) <= c6);
    }
}

#[test]
fn a_phantom_outside_the_tables_is_refused_naming_the_field() {
    let mut c = Material::Elastic.phantom_config();
    c.block.thickness_mm = 60.0;
    let e = Phantom::new(c.clone()).unwrap_err().to_string();
    assert!(
        e.contains("block.thickness_mm") && e.contains("surrogate"),
        "{e}"
    );
    c.contact = ContactModel::Surrogate;
    assert!(Phantom::new(c).is_ok());
    let mut c = palpate_mock_hw::phantom::Preset::Nodule9.phantom_config();
    c.inclusions[0].top_depth_mm = 3.0;
    let e = Phantom::new(c).unwrap_err().to_string();
    assert!(e.contains("inclusions[0].top_depth_mm"), "{e}");
}

mod properties {
    use super::*;
    use proptest::prelude::*;

    fn config() -> ProptestConfig {
        let env = std::env::var("PROPTEST_CASES")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(0);
        ProptestConfig::with_cases(env.max(1000))
    }

    /// A phantom inside the tables: thickness 20–40 mm, one nodule of 1–15 mm with K from 1 to
    /// rigid, anywhere within ±12 mm of the probe.
    fn tabulated() -> impl Strategy<Value = (f64, f64, f64, f64, f64)> {
        (
            20.0..=40.0_f64,
            1.0..=15.0_f64,
            prop_oneof![1.0..=12.0_f64, Just(RIGID_RATIO)],
            -12.0..=12.0_f64,
            -12.0..=12.0_f64,
        )
    }

    fn build(h: f64, dia: f64, k: f64, x: f64, y: f64) -> Phantom {
        let mut c = Material::Elastic.phantom_config();
        c.block.thickness_mm = h;
        c.inclusions.push(Inclusion {
            diameter_mm: dia,
            top_depth_mm: Inclusion::PAPER_TOP_DEPTH_MM,
            x_mm: x,
            y_mm: y,
            modulus_ratio: k,
        });
        Phantom::new(c).expect("inside the tables")
    }

    fn f(p: &Phantom, x: f64, y: f64, d: f64) -> f64 {
        p.elastic_force_n(ProbePosition {
            x_mm: x,
            y_mm: y,
            depth_mm: d,
        })
    }

    proptest! {
        #![proptest_config(config())]

        #[test]
        fn force_is_finite_positive_and_rises_with_depth(
            (h, dia, k, x, y) in tabulated(),
            d in 0.01..=9.0_f64,
        ) {
            let p = build(h, dia, k, x, y);
            let a = f(&p, 0.0, 0.0, d);
            let b = f(&p, 0.0, 0.0, d + 0.01);
            prop_assert!(a.is_finite() && a > 0.0, "{a}");
            prop_assert!(b > a, "{a} then {b}");
        }

        #[test]
        fn any_nodule_beats_none_and_a_bigger_or_stiffer_one_beats_it(
            (h, dia, k, x, y) in tabulated(),
            d in 0.1..=6.0_f64,
        ) {
            let none = {
                let mut c = Material::Elastic.phantom_config();
                c.block.thickness_mm = h;
                Phantom::new(c).unwrap()
            };
            let p = build(h, dia, k, x, y);
            let bigger = build(h, (dia + 1.0).min(15.0), k, x, y);
            let stiffer = build(h, dia, (k * 1.5).min(RIGID_RATIO), x, y);
            let base = f(&none, 0.0, 0.0, d);
            let this = f(&p, 0.0, 0.0, d);
            prop_assert!(this >= base * (1.0 - 1e-12), "{this} < none {base}");
            prop_assert!(f(&bigger, 0.0, 0.0, d) >= this * (1.0 - 1e-12));
            prop_assert!(f(&stiffer, 0.0, 0.0, d) >= this * (1.0 - 1e-12));
        }

        #[test]
        fn force_is_continuous_in_position((h, dia, k, x, y) in tabulated(), d in 0.1..=6.0_f64) {
            let p = build(h, dia, k, x, y);
            let a = f(&p, 0.0, 0.0, d);
            let b = f(&p, 1e-6, 1e-6, d + 1e-6);
            prop_assert!((a - b).abs() <= 1e-4 * a, "{a} {b}");
        }

        #[test]
        fn the_nodule_s_effect_fades_with_offset((h, dia, k, _x, _y) in tabulated(), d in 0.25..=6.0_f64) {
            let on = build(h, dia, k, 0.0, 0.0);
            let near = build(h, dia, k, 2.0, 0.0);
            let far = build(h, dia, k, 30.0, 0.0);
            let mut c = Material::Elastic.phantom_config();
            c.block.thickness_mm = h;
            let none = Phantom::new(c).unwrap();
            let (e_on, e_near, e_far, e0) = (
                f(&on, 0.0, 0.0, d),
                f(&near, 0.0, 0.0, d),
                f(&far, 0.0, 0.0, d),
                f(&none, 0.0, 0.0, d),
            );
            prop_assert!(e_on >= e_near * (1.0 - 1e-9) && e_near >= e_far * (1.0 - 1e-9));
            prop_assert!((e_far / e0 - 1.0).abs() < 0.01, "{e_far} vs none {e0}");
        }
    }
}
