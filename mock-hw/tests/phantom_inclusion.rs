//! The inclusion surrogate against published closed forms, in the one limit where they apply: a
//! nodule much wider than the contact and much stiffer than the background is a rigid support
//! under a soft layer as thick as the nodule's top depth (`docs/physics.md` §3.2).
//!
//! - Dimitriadis, Horkay, Maresca, Kachar, Chadwick, "Determination of elastic moduli of thin
//!   layers of soft material using the atomic force microscope", Biophys. J. 82 (2002),
//!   https://www.ncbi.nlm.nih.gov/pmc/articles/PMC1302067/, eq. 12 (bonded, incompressible, paraboloid):
//!   F/F_Hertz = 1 + 1.133χ + 1.283χ² + 0.769χ³ + 0.0975χ⁴, χ = √(R·d)/h.
//! - Garcia & Garcia, "Determination of the elastic moduli of a single cell cultured on a rigid
//!   support by force microscopy", Biophys. J. 114 (2018),
//!   https://www.cell.com/biophysj/pdf/S0006-3495(18)30590-3.pdf (paraboloid): 1 + 1.133χ + 1.497χ² + 1.469χ³ + 0.755χ⁴.
//!
//! Coefficients as implemented in `jlopezalo/PyFMRheo`, `pyafmrheo/models/bec.py`.

use palpate_mock_hw::phantom::{BaseCondition, Inclusion, Phantom, PhantomConfig, ProbePosition};

/// These tests pin the closed-form surrogate law (`contact = "surrogate"`, `docs/physics.md`
/// §2.2–§3); the finite-element law is held to its tables in `phantom_fe.rs`.
fn surrogate_phantom(
    config: PhantomConfig,
) -> Result<Phantom, palpate_mock_hw::phantom::PhantomConfigError> {
    Phantom::new(config.surrogate())
}

const R_MM: f64 = 4.0;
const TOP_MM: f64 = 5.0;

fn dimitriadis_bonded(chi: f64) -> f64 {
    1.0 + 1.133 * chi + 1.283 * chi.powi(2) + 0.769 * chi.powi(3) + 0.0975 * chi.powi(4)
}

fn garcia_garcia(chi: f64) -> f64 {
    1.0 + 1.133 * chi + 1.497 * chi.powi(2) + 1.469 * chi.powi(3) + 0.755 * chi.powi(4)
}

/// Pure Hertz half-space (no base, no deep branch, no relaxation).
fn half_space() -> PhantomConfig {
    let mut c = PhantomConfig::default().elastic();
    c.block.base = BaseCondition::HalfSpace;
    c.block.deep_crossover_radii = f64::INFINITY;
    c.block.thickness_mm = 1e4;
    c.indenter.radius_mm = R_MM;
    c
}

/// The surrogate's force ratio over a 1 m nodule, K = 10⁴, top 5 mm deep, on its axis.
fn surrogate_ratio(depth_mm: f64) -> f64 {
    let plain = surrogate_phantom(half_space()).expect("valid");
    let mut c = half_space();
    c.inclusions.push(Inclusion {
        diameter_mm: 1000.0,
        top_depth_mm: TOP_MM,
        x_mm: 0.0,
        y_mm: 0.0,
        modulus_ratio: 1e4,
    });
    let with = surrogate_phantom(c).expect("valid");
    let probe = ProbePosition {
        x_mm: 0.0,
        y_mm: 0.0,
        depth_mm,
    };
    with.elastic_force_n(probe) / plain.elastic_force_n(probe)
}

#[test]
fn a_wide_stiff_nodule_matches_the_bonded_layer_closed_forms() {
    println!("d (mm)   χ      surrogate  Dimitriadis  err      Garcia&Garcia  err");
    let mut worst_d = 0.0f64;
    let mut worst_gg = 0.0f64;
    for i in 1..=16 {
        let d = 0.25 * f64::from(i); // 0.25 … 4 mm: χ = 0.2 … 0.8
        let chi = (R_MM * d).sqrt() / TOP_MM;
        let s = surrogate_ratio(d);
        let (dim, gg) = (dimitriadis_bonded(chi), garcia_garcia(chi));
        let (e_d, e_gg) = (s / dim - 1.0, s / gg - 1.0);
        println!(
            "{d:5.2}  {chi:5.3}  {s:9.4}  {dim:11.4}  {:+6.2} %  {gg:13.4}  {:+6.2} %",
            100.0 * e_d,
            100.0 * e_gg
        );
        worst_d = worst_d.max(e_d.abs());
        worst_gg = worst_gg.max(e_gg.abs());
        // Within 0.5 % of Dimitriadis eq. 12: what is left is the surrogate's coverage term
        // (1 − (a² + t²)/r² for a 0.5 m radius) and its saturation at K = 10⁴.
        assert!(
            e_d.abs() < 5e-3,
            "d = {d} mm: surrogate {s} vs Dimitriadis {dim}"
        );
        // Inside the band the two published results span (they part by up to 20 % at χ = 0.8).
        let (lo, hi) = (dim.min(gg), dim.max(gg));
        assert!(
            s > lo * (1.0 - 5e-3) && s < hi * (1.0 + 5e-3),
            "d = {d} mm: {s} outside [{lo}, {hi}]"
        );
    }
    println!(
        "largest error: {:.2} % against Dimitriadis, {:.1} % against Garcia & Garcia",
        100.0 * worst_d,
        100.0 * worst_gg
    );
}

#[test]
fn the_stiffening_stays_bounded_as_the_probe_nears_a_wide_stiff_nodule() {
    // χ uses the layer's undeformed thickness h (Dimitriadis' definition), not the gap h − d left
    // under the probe: at d = 0.8·h the closed form gives 3.16, a layer taken as 1 mm thick
    // (the gap, floored) would give ≈ 50.
    let at_4 = surrogate_ratio(4.0);
    let chi = (R_MM * 4.0).sqrt() / TOP_MM;
    assert!((chi - 0.8).abs() < 1e-12);
    assert!(at_4 < 1.005 * dimitriadis_bonded(chi), "{at_4}");
    assert!(at_4 < 3.2, "{at_4}");
}
