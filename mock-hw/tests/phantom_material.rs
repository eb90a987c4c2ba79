//! The named phantom materials: names, the constructor a preset builds its phantom with, and each
//! material's relaxation against the constants it cites (`docs/physics.md` §2.1, §3.1, §4.1).

use palpate_mock_hw::phantom::{
    ECOFLEX_00_10_MODULUS_KPA, ECOFLEX_00_10_MODULUS_SD_KPA, ECOFLEX_00_10_PRONY_G,
    ECOFLEX_00_10_PRONY_TAU_S, ECOFLEX_00_10_THINNER_37_5_MODULUS_KPA,
    ECOFLEX_00_10_THINNER_37_5_MODULUS_SD_KPA, Material, ParseMaterialError, Phantom,
    PhantomConfig, Preset, ProbePosition, PronyTerm, SILICONE_NODULE_MODULUS_RATIO, Viscoelastic,
};
use serde::Deserialize;
use serde::de::value::{Error as ValueError, StrDeserializer};

fn at(depth_mm: f64) -> ProbePosition {
    ProbePosition {
        x_mm: 0.0,
        y_mm: 0.0,
        depth_mm,
    }
}

fn close(actual: f64, expected: f64, rel: f64) -> bool {
    (actual - expected).abs() <= rel * expected.abs()
}

fn from_serde(name: &str) -> Result<Material, ValueError> {
    Material::deserialize(StrDeserializer::<ValueError>::new(name))
}

#[test]
fn names_parse_display_and_deserialise_and_a_bad_name_lists_the_valid_ones() {
    assert_eq!(Material::default(), Material::Silicone);
    let names: Vec<String> = Material::ALL.iter().map(ToString::to_string).collect();
    assert_eq!(names, ["silicone", "tissue", "elastic"]);
    for m in Material::ALL {
        assert_eq!(m.name().parse::<Material>(), Ok(m));
        assert_eq!(m.name().to_uppercase().parse::<Material>(), Ok(m));
        assert_eq!(format!(" {m} ").parse::<Material>(), Ok(m));
        assert_eq!(from_serde(m.name()).ok(), Some(m));
    }
    let err: ParseMaterialError = "rubber".parse::<Material>().expect_err("no such material");
    assert_eq!(err.value, "rubber");
    let msg = err.to_string();
    assert!(msg.contains("\"rubber\""), "{msg}");
    for m in Material::ALL {
        assert!(msg.contains(m.name()), "{msg} lacks {m}");
    }
    assert!("".parse::<Material>().is_err());
    let serde_err = from_serde("Silicone").expect_err("serde names are lower case");
    assert!(serde_err.to_string().contains("silicone"), "{serde_err}");
}

#[test]
fn a_preset_builds_its_phantom_in_a_material() {
    assert_eq!(
        PhantomConfig::default(),
        Material::Silicone.phantom_config()
    );
    for preset in Preset::ALL {
        assert_eq!(preset.phantom_config(), preset.phantom(Material::Silicone));
        for m in Material::ALL {
            let c = preset.phantom(m);
            Phantom::new(c.clone()).expect("every preset is valid in every material");
            assert_eq!(c.block, m.phantom_config().block, "{preset} {m}");
            assert_eq!(c.viscoelastic, m.viscoelastic(), "{preset} {m}");
            assert_eq!(
                c.inclusions.first().map(|i| i.diameter_mm),
                preset.nodule_diameter_mm()
            );
            for inc in &c.inclusions {
                assert_eq!(inc.modulus_ratio, m.nodule_modulus_ratio(), "{preset} {m}");
                assert_eq!(inc.top_depth_mm, 5.0);
            }
        }
        // `elastic` is the silicone without relaxation: same block and nodule, no relaxation.
        let silicone = preset.phantom(Material::Silicone);
        let elastic = preset.phantom(Material::Elastic);
        assert_eq!(elastic, silicone.clone().elastic(), "{preset}");
        assert_eq!(elastic.viscoelastic, Viscoelastic::ELASTIC);
        assert_eq!(elastic.inclusions, silicone.inclusions);
    }
}

#[test]
fn tissue_keeps_the_previous_default_constants_exactly() {
    let c = Preset::Nodule9.phantom(Material::Tissue);
    assert_eq!(c.block.modulus_kpa, 19.37);
    // nherzig SLS: E0 = 58.309 kPa, E1 = 53.513 kPa, η1 = 202.18 kPa·s.
    assert_eq!(
        c.viscoelastic,
        Viscoelastic::single(53.513 / (58.309 + 53.513), 202.18 / 53.513)
    );
    assert_eq!(c.inclusions[0].modulus_ratio, 3.0);
    assert_eq!(c.block.thickness_mm, 40.0);
    assert_eq!(c.indenter.radius_mm, 4.0);
    assert_eq!(c.friction.coefficient, 0.6);
    assert_eq!(c.block.deep_crossover_radii, 3.0);
}

#[test]
fn silicone_moduli_are_the_databases_and_the_nodule_ratio_is_their_quotient() {
    // abubakardawood/phantom-material-database, data/processed/phantoms_table.csv:
    // EF10_37.5T 19.37 ± 0.83 kPa (background), EF10_0T 54.21 ± 2.38 kPa (nodules).
    let c = Preset::Nodule15.phantom(Material::Silicone);
    assert_eq!(c.block.modulus_kpa, 19.37);
    let nodule_kpa = c.block.modulus_kpa * c.inclusions[0].modulus_ratio;
    assert!(close(nodule_kpa, 54.21, 1e-12), "{nodule_kpa}");
    // The ratio lies within one standard deviation of the quotient of the two means.
    let rel_sd = (ECOFLEX_00_10_MODULUS_SD_KPA / ECOFLEX_00_10_MODULUS_KPA)
        .hypot(ECOFLEX_00_10_THINNER_37_5_MODULUS_SD_KPA / ECOFLEX_00_10_THINNER_37_5_MODULUS_KPA);
    let k = SILICONE_NODULE_MODULUS_RATIO;
    assert!((0.06..0.07).contains(&rel_sd), "{rel_sd}");
    assert!((2.79..2.81).contains(&k), "{k}");
    // The neat-grade pairs of the same table bracket it: 00-30/00-10 = 1.79, 00-50/00-10 = 2.82.
    assert!(k > 97.26 / 54.21 && k < 152.7 / 54.21 * (1.0 + rel_sd));
}

/// Step to `depth_mm` in 10 ms, hold for `hold_s`; the force right after the step and at the end.
fn step_and_hold(config: PhantomConfig, depth_mm: f64, hold_s: f64) -> (f64, f64, Vec<(f64, f64)>) {
    let mut p = Phantom::new(config).expect("valid");
    let rate_hz = 1000.0;
    let n = ((0.01 + hold_s) * rate_hz).round() as usize;
    let trace: Vec<(f64, f64)> = (0..=n)
        .map(|i| {
            let t = i as f64 / rate_hz;
            (t, p.step(t, at((depth_mm * t / 0.01).min(depth_mm))).fz_n)
        })
        .collect();
    let peak = trace.iter().map(|s| s.1).fold(0.0, f64::max);
    let last = trace.last().map_or(0.0, |s| s.1);
    (peak, last, trace)
}

#[test]
fn tissue_relaxes_by_the_nherzig_fraction_with_the_nherzig_time() {
    // Cited: E0 = 58.309 kPa, E1 = 53.513 kPa, η1 = 202.18 kPa·s (a simulation's constants, no SD):
    // a held step relaxes by E1/(E0 + E1) = 0.4786 with τ = η1/E1 = 3.778 s.
    let (g, tau) = (53.513 / (58.309 + 53.513), 202.18 / 53.513);
    let (peak, last, trace) = step_and_hold(Preset::None.phantom(Material::Tissue), 5.0, 40.0);
    let relaxed = 1.0 - last / peak;
    assert!(close(relaxed, g, 0.01), "relaxed {relaxed} vs {g}");
    let f_tau = trace
        .iter()
        .find(|s| s.0 >= 0.01 + tau)
        .map_or(0.0, |s| s.1);
    let remaining = (f_tau - last) / (peak - last);
    assert!(close(remaining, (-1f64).exp(), 0.01), "{remaining}");
}

#[test]
fn silicone_relaxes_as_the_published_ecoflex_00_10_series() {
    // Helisaz, Bacca & Chiao 2022, Table 1: G(t) = 1 + Σ g_k e^{−t/τ_k}, relative to the
    // long-term modulus, g = (0.33, 0.48, 0.13) at τ = (0.1, 1, 10) s. Over the instantaneous
    // force a held step reads G(t)/G(0).
    let g = [0.33, 0.48, 0.13];
    let tau = [0.1, 1.0, 10.0];
    let big_g = |t: f64| 1.0 + (0..3).map(|k| g[k] * (-t / tau[k]).exp()).sum::<f64>();
    assert_eq!(ECOFLEX_00_10_PRONY_G, g);
    assert_eq!(ECOFLEX_00_10_PRONY_TAU_S, tau);
    let v = Material::Silicone.viscoelastic();
    assert!(close(v.relaxation_fraction(), 0.94 / 1.94, 1e-12));
    for preset in [Preset::None, Preset::Nodule9] {
        // A 1 ms step: the ramp itself relaxes next to nothing of even the 0.1 s arm.
        let c = preset.phantom(Material::Silicone);
        let instantaneous = Phantom::new(c.clone())
            .expect("valid")
            .elastic_force_n(at(3.0));
        let mut p = Phantom::new(c).expect("valid");
        let rate_hz = 1000.0;
        let mut checked = 0;
        for i in 0..=60_010 {
            let t = f64::from(i) / rate_hz;
            let f = p.step(t, at((3.0 * t / 0.001).min(3.0))).fz_n;
            for t_check in [0.1, 1.0, 10.0, 60.0] {
                if (t - 0.001 - t_check).abs() < 0.5 / rate_hz {
                    let expected = big_g(t_check) / big_g(0.0);
                    let read = f / instantaneous;
                    assert!(
                        (read - expected).abs() < 2e-3,
                        "{preset} at {t_check} s: {read} vs G(t)/G(0) = {expected}"
                    );
                    checked += 1;
                }
            }
        }
        assert_eq!(checked, 4, "{preset}");
    }
}

#[test]
fn elastic_holds_its_force() {
    for preset in [Preset::None, Preset::Nodule9] {
        let c = preset.phantom(Material::Elastic);
        let elastic = Phantom::new(c.clone())
            .expect("valid")
            .elastic_force_n(at(5.0));
        let (peak, last, trace) = step_and_hold(c, 5.0, 60.0);
        assert!(close(peak, elastic, 1e-12), "{preset}: {peak} vs {elastic}");
        assert!(close(last, peak, 1e-12), "{preset}: {last} vs {peak}");
        assert!(
            trace
                .iter()
                .filter(|s| s.0 >= 0.01)
                .all(|s| close(s.1, peak, 1e-12)),
            "{preset}"
        );
    }
}

#[test]
fn arms_with_one_time_add_up_to_one_arm_in_contact_and_out_of_it() {
    // Two arms with the same time are one arm with their summed fraction, in every branch of the
    // law: loading, holding, retracting fast enough to lose contact (the coupled free recovery of
    // the dent), and touching the recovering dent again.
    let split = {
        let mut v = Viscoelastic::single(0.2, 2.0);
        v.terms[2] = PronyTerm {
            fraction: 0.28,
            time_s: 2.0,
        };
        v
    };
    let mut one = Phantom::new(PhantomConfig {
        viscoelastic: Viscoelastic::single(0.48, 2.0),
        ..Preset::Nodule6.phantom_config()
    })
    .expect("valid");
    let mut two = Phantom::new(PhantomConfig {
        viscoelastic: split,
        ..Preset::Nodule6.phantom_config()
    })
    .expect("valid");
    let depth_at = |t: f64| match t {
        t if t < 1.0 => 5.0 * t,
        t if t < 3.0 => 5.0,
        t if t < 3.01 => 5.0 - 350.0 * (t - 3.0),
        _ => 1.5,
    };
    let mut lost_contact = false;
    let mut touched_again = false;
    for i in 0..=9000 {
        let t = f64::from(i) / 1000.0;
        let (a, b) = (one.step(t, at(depth_at(t))), two.step(t, at(depth_at(t))));
        assert!(
            (a.fz_n - b.fz_n).abs() <= 1e-9 * a.fz_n.max(1.0),
            "t = {t}: {} vs {}",
            a.fz_n,
            b.fz_n
        );
        if t > 3.0 && a.fz_n == 0.0 {
            lost_contact = true;
        }
        if lost_contact && a.fz_n > 0.0 {
            touched_again = true;
        }
    }
    assert!(
        lost_contact && touched_again,
        "the history did not leave and regain contact"
    );
}

#[test]
fn relaxation_reads_from_toml_as_a_list_or_as_one_arm() {
    #[derive(serde::Deserialize, serde::Serialize)]
    struct Doc {
        viscoelastic: Viscoelastic,
    }
    let parse = |text: &str| toml::from_str::<Doc>(text).map(|d| d.viscoelastic);
    let list = parse(
        "[viscoelastic]\nterms = [{ fraction = 0.2, time_s = 0.5 }, { fraction = 0.1, time_s = 8.0 }]\n",
    )
    .expect("a list of two arms");
    assert_eq!(
        list.terms[0],
        PronyTerm {
            fraction: 0.2,
            time_s: 0.5
        }
    );
    assert_eq!(
        list.terms[1],
        PronyTerm {
            fraction: 0.1,
            time_s: 8.0
        }
    );
    assert_eq!(list.terms[2].fraction, 0.0);
    let one = parse("[viscoelastic]\nrelaxation_fraction = 0.3\nrelaxation_time_s = 4.0\n")
        .expect("the single-arm fields");
    assert_eq!(one, Viscoelastic::single(0.3, 4.0));
    assert_eq!(
        parse("[viscoelastic]\n").expect("nothing"),
        Viscoelastic::ELASTIC
    );
    // What is written reads back the same.
    let text = toml::to_string(&Doc {
        viscoelastic: Viscoelastic::SILICONE,
    })
    .expect("serialises");
    assert_eq!(parse(&text).expect("reads back"), Viscoelastic::SILICONE);

    let four = parse(
        "[viscoelastic]\nterms = [{ fraction = 0.1, time_s = 1.0 }, { fraction = 0.1, time_s = 1.0 }, { fraction = 0.1, time_s = 1.0 }, { fraction = 0.1, time_s = 1.0 }]\n",
    )
    .expect_err("four arms");
    assert!(four.to_string().contains("at most 3"), "{four}");
    let half = parse("[viscoelastic]\nrelaxation_fraction = 0.3\n").expect_err("no time");
    assert!(half.to_string().contains("relaxation_time_s"), "{half}");
}
