//! The seed's ten-IBR case study in the d-q model: three stable microgrids become unstable
//! when networked, and a single SEI at IBR 5, designed by the real pipeline from IBR 5's
//! certificate, keeps the system stable through all three topology changes.

mod common;
use common::load;

use grid_sim::analysis::analyse;
use grid_sim::output::summary;
use grid_sim::sim::{simulate, SimOptions};

#[test]
fn networking_the_three_microgrids_is_unstable() {
    let sys = load("ten-ibr");
    let a0 = analyse(&sys, 0.0).unwrap();
    assert_eq!(a0.islands.len(), 3);
    assert!(a0.stable, "MG1, MG2, MG3 alone: max Re {}", a0.max_real_eig);
    for t in [0.5, 1.2, 2.0] {
        let a = analyse(&sys, t).unwrap();
        assert!(!a.stable, "t = {t}: max Re {}", a.max_real_eig);
    }
    // and the current amplitudes at IBR 1 grow after the first tie closes
    let mut short = sys.clone();
    short.t_end = 0.9;
    let tr = simulate(&short, &SimOptions::default(), &mut grid_sim::sim::quiet).unwrap();
    let s = summary(&short, &tr).unwrap();
    let e = &s.stages[1].envelopes[0];
    assert_eq!(e.ibr, "IBR1");
    assert!(e.growth_rate.unwrap() > 0.5, "{e:?}");
}

#[test]
fn one_sei_at_ibr5_stabilises_all_three_events() {
    let sys = load("ten-ibr-sei5");
    for t in [0.5, 1.2, 2.0] {
        let a = analyse(&sys, t).unwrap();
        assert!(a.stable, "t = {t}: max Re {}", a.max_real_eig);
        assert_eq!(
            a.eigenvalues.iter().filter(|m| m.angle_reference).count(),
            a.islands.len()
        );
    }
    let tr = simulate(&sys, &SimOptions::default(), &mut grid_sim::sim::quiet).unwrap();
    assert!(tr.failure.is_none());
    let s = summary(&sys, &tr).unwrap();
    for st in &s.stages[1..] {
        assert!(st.stable);
        for e in st.envelopes.iter().filter(|e| e.growth_rate.is_some()) {
            assert!(
                e.growth_rate.unwrap() < 0.0,
                "[{}, {}] {e:?}",
                st.t_start,
                st.t_end
            );
        }
    }
}

/// The committed design came from the committed certificate: it verifies against the
/// committed public key and the design records that file's SHA-256.
#[test]
fn ten_ibr_sei5_design_provenance() {
    let d = common::specs().join("scenarios").join("ten-ibr-sei5");
    let key = sei_cert::store::read_public_key(&d.join("example-manufacturer.pub")).unwrap();
    let t = sei_design::trust::verify_certificate(
        &d.join("ibr5.cert.json"),
        &[key],
        time::OffsetDateTime::now_utc(),
    )
    .unwrap();
    let design = sei_design::design_file::DesignFile::parse(
        &std::fs::read_to_string(d.join("ibr5.design.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(design.certificate.sha256, t.provenance.sha256);
    assert_eq!(design.gamma, t.gamma);
    assert!(
        sei_design::constraints::check(t.gamma, design.alpha, design.beta, design.kappa).feasible
    );
}

/// The same verdicts in the three-phase EMT mode, with the averaged and the switching
/// converter: without SEI the current envelope at IBR 1 grows after 0.4 s (the
/// inverters' clipping at ±v_dc/2 then bounds it); with the SEI at IBR 5 no envelope grows
/// in any stage after an event (growth rate ≤ 0.05/s: with switching the 50 ms windows'
/// peak-to-peak includes the constant carrier ripple, so a settled envelope fits a slope
/// near 0 rather than a negative one) and, averaged, every envelope decays.
#[test]
fn emt_modes_give_the_same_verdicts() {
    use grid_sim::emt::{simulate, Converter, EmtOptions};
    for converter in [Converter::Average, Converter::Switching] {
        for name in ["ten-ibr", "ten-ibr-sei5"] {
            let sys = load(name);
            let tr = simulate(
                &sys,
                &EmtOptions {
                    converter,
                    ..Default::default()
                },
                &mut grid_sim::sim::quiet,
            )
            .unwrap();
            assert!(
                tr.failure.is_none(),
                "{name} {converter:?}: {:?}",
                tr.failure
            );
            let mut tr = tr;
            let (s, _) = grid_sim::emt::summarise(&sys, &mut tr).unwrap();
            assert_eq!(s.stages.len(), 4);
            if name == "ten-ibr" {
                let g = s.stages[1].envelopes[0].growth_rate.unwrap();
                assert!(g > 1.0, "{converter:?}: IBR1 growth {g}");
            } else {
                for st in &s.stages[1..] {
                    for e in &st.envelopes {
                        let g = e.growth_rate.unwrap_or(f64::NEG_INFINITY);
                        assert!(
                            g <= 0.05,
                            "{converter:?} t = {}: {} grows at {g}",
                            st.t_start,
                            e.ibr
                        );
                        if converter == Converter::Average && e.growth_rate.is_some() {
                            assert!(g < 0.0, "t = {}: {} at {g}", st.t_start, e.ibr);
                        }
                    }
                }
            }
        }
    }
}
