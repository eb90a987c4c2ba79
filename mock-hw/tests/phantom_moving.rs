//! Relaxation under a moving contact (`docs/physics.md` §4.4): the strip of material points
//! against the single shared history.

use palpate_mock_hw::phantom::{
    ContactModel, Material, MovingContact, Phantom, PhantomConfig, ProbePosition,
};

fn silicone(moving: MovingContact) -> Phantom {
    let mut c: PhantomConfig = Material::Silicone.phantom_config();
    // The closed-form law needs no tables; the relaxation is the same with either law.
    c.contact = ContactModel::Surrogate;
    c.moving_contact = moving;
    Phantom::new(c).unwrap()
}

fn at(x_mm: f64, depth_mm: f64) -> ProbePosition {
    ProbePosition {
        x_mm,
        y_mm: 0.0,
        depth_mm,
    }
}

#[test]
fn a_probe_that_stays_put_relaxes_as_one_point() {
    let mut shared = silicone(MovingContact::SharedHistory);
    let mut local = silicone(MovingContact::LocalHistory);
    for n in 0..=20_000 {
        let t = f64::from(n) * 1e-3;
        let a = shared.step(t, at(0.0, 3.0)).fz_n;
        let b = local.step(t, at(0.0, 3.0)).fz_n;
        assert!((a - b).abs() <= 1e-9 * a.max(1e-9), "t = {t}: {a} vs {b}");
    }
    // And the hold did relax: ψ(20 s) of the step.
    let elastic = shared.elastic_force_n(at(0.0, 3.0));
    let last = shared.last_wrench().fz_n;
    let psi = Material::Silicone.viscoelastic().relaxation_function(20.0);
    assert!(
        (last / elastic - psi).abs() < 1e-3,
        "{last} {elastic} {psi}"
    );
}

/// Mean normal force over the last `window_s` of a 1.8 Hz, ±`amp_mm` sinusoid held at depth.
fn sinusoid_mean(p: &mut Phantom, amp_mm: f64, depth_mm: f64, dwell_s: f64, window_s: f64) -> f64 {
    let steps = ((dwell_s + window_s) * 1000.0) as u32;
    let mut sum = 0.0;
    let mut n = 0;
    for k in 0..=steps {
        let t = f64::from(k) * 1e-3;
        let x = amp_mm * (core::f64::consts::TAU * 1.8 * t).sin();
        let f = p.step(t, at(x, depth_mm)).fz_n;
        if t >= dwell_s {
            sum += f;
            n += 1;
        }
    }
    sum / f64::from(n)
}

#[test]
fn a_sweeping_probe_relaxes_less_than_one_shared_history_and_never_exceeds_the_elastic_force() {
    for (amp, depth) in [(1.0, 1.0), (1.0, 3.0), (2.0, 1.0), (1.0, 5.0)] {
        let mut shared = silicone(MovingContact::SharedHistory);
        let mut local = silicone(MovingContact::LocalHistory);
        let s = sinusoid_mean(&mut shared, amp, depth, 10.0, 5.0);
        let l = sinusoid_mean(&mut local, amp, depth, 10.0, 5.0);
        let e = shared.elastic_force_n(at(0.0, depth));
        println!(
            "±{amp} mm at {depth} mm: shared {s:.4} N, local {l:.4} N (+{:.1} %), elastic {e:.4} N",
            100.0 * (l / s - 1.0)
        );
        assert!(l > s * 1.001, "{l} vs {s}");
        assert!(l < e, "{l} vs {e}");
    }
}

#[test]
fn fresh_material_answers_with_its_instantaneous_force() {
    // Dwell 20 s at x = 0, lift off, move 20 mm along x, press again: the strip has never
    // loaded the material there (it lies outside the strip), so the force is the step response.
    let mut shared = silicone(MovingContact::SharedHistory);
    let mut local = silicone(MovingContact::LocalHistory);
    let mut t = 0.0;
    for p in [&mut shared, &mut local] {
        t = 0.0;
        for _ in 0..20_000 {
            t += 1e-3;
            p.step(t, at(0.0, 3.0));
        }
        t += 1e-3;
        p.step(t, at(0.0, -1.0));
        t += 1e-3;
        p.step(t, at(20.0, 3.0));
    }
    let elastic = local.elastic_force_n(at(20.0, 3.0));
    let f_local = local.last_wrench().fz_n;
    let f_shared = shared.last_wrench().fz_n;
    assert!(t > 20.0);
    assert!(
        (f_local / elastic - 1.0).abs() < 0.02,
        "{f_local} {elastic}"
    );
    assert!(f_shared < 0.8 * elastic, "{f_shared} {elastic}");
}
