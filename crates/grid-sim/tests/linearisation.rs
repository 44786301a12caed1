//! One set of inverter equations: the model `gain-cert` certifies (`sei_ibr::linear_model`,
//! the seed's appendix equations written as matrices) equals, entry by entry, the forward-mode
//! AD linearisation of the simulator's own nonlinear inverter block
//! (`grid_sim::dynamics::fast_block`: `detailed` with δ, P, Q of a GFM or the PLL of a GFL
//! frozen, the EMT-time-scale model of the seed). Every parameter file of `specs/ibr/` and 50
//! random parameter sets of each kind; tolerance 1e-9 relative to max(|entry|, 1): AD is
//! exact, so the two differ by rounding only.

use grid_sim::dual::{jacobian, Dual, Scalar};
use grid_sim::model::IbrModel;
use rand::{Rng, SeedableRng};
use sei_ibr::IbrParams;

mod common;

/// A matrix as rows.
type Rows = Vec<Vec<f64>>;

/// (A, B, C) of the AD linearisation of `model` at its port, inputs i_odq into the IBR.
fn ad_model(model: &IbrModel) -> (Rows, Rows, Rows) {
    let nc = grid_sim::dynamics::n_control(model);
    let ns = grid_sim::dynamics::slow_states(model);
    let nx = nc + 4; // controllers and the LC filter (i_ld, i_lq, v_od, v_oq)
    let nf = nx - ns; // fast states
    let w0 = model.omega_0();
    // The operating point: v_o = (V0, 0), i_l at its reference, everything else 0 (the
    // equations are linear in the fast states but for the GFL set point's 1/v_od).
    let mut x0 = vec![0.0; nx];
    let (v0, il_ref) = match model {
        IbrModel::Gfm(p) => (p.v0, [0.0, 0.0]),
        IbrModel::Gfl(p) => (
            p.v0,
            [2.0 / 3.0 * p.p_ref / p.v0, -2.0 / 3.0 * p.q_ref / p.v0],
        ),
    };
    x0[nc] = il_ref[0];
    x0[nc + 1] = il_ref[1];
    x0[nc + 2] = v0;
    // u = [fast states; i_odq into the IBR].
    let mut u0: Vec<f64> = x0[ns..].to_vec();
    u0.extend([0.0, 0.0]); // the Jacobian does not depend on the current (linear in it)
    let f = |u: &[Dual]| -> Vec<Dual> {
        let mut x: Vec<Dual> = x0[..ns].iter().map(|&v| Dual::c(v)).collect();
        x.extend_from_slice(&u[..nf]);
        let i_out = [-u[nf], -u[nf + 1]];
        let mut d = vec![Dual::c(0.0); nx];
        grid_sim::dynamics::fast_block(model, grid_sim::model::DEFAULT_V_DC, &x, i_out, w0, &mut d);
        d[ns..].to_vec()
    };
    let j = jacobian(nf, &u0, &f);
    let a = j.iter().map(|r| r[..nf].to_vec()).collect();
    let b = j.iter().map(|r| r[nf..].to_vec()).collect();
    let c = (0..2)
        .map(|k| {
            (0..nf)
                .map(|s| if s == nf - 2 + k { 1.0 } else { 0.0 })
                .collect()
        })
        .collect();
    (a, b, c)
}

fn rows(m: &faer::Mat<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

/// Asserts that the two models are equal entry by entry; returns the largest difference.
fn compare(label: &str, p: &IbrParams) -> f64 {
    let model = match p {
        IbrParams::Gfm(g) => IbrModel::Gfm(g.clone()),
        IbrParams::Gfl(g) => IbrModel::Gfl(g.clone()),
    };
    let hand = sei_ibr::linear_model(p).unwrap();
    let (a, b, c) = ad_model(&model);
    let mut worst: f64 = 0.0;
    for (name, ad, h) in [
        ("A", a, rows(hand.a())),
        ("B", b, rows(hand.b())),
        ("C", c, rows(hand.c())),
    ] {
        assert_eq!(
            (ad.len(), ad[0].len()),
            (h.len(), h[0].len()),
            "{label}: {name} shape"
        );
        for (i, (ra, rh)) in ad.iter().zip(&h).enumerate() {
            for (j, (x, y)) in ra.iter().zip(rh).enumerate() {
                let e = (x - y).abs() / y.abs().max(1.0);
                worst = worst.max(e);
                assert!(
                    e <= 1e-9,
                    "{label}: {name}[{i}][{j}]: AD {x:e} vs hand {y:e}"
                );
            }
        }
    }
    worst
}

#[test]
fn the_certified_models_are_the_simulated_inverters_linearised() {
    for f in ["gfm-pogaku", "gfm-kiv78", "gfm-kiv10", "gfl-paper"] {
        let p = sei_ibr::parse_ibr(&std::fs::read_to_string(common::ibr(f)).unwrap()).unwrap();
        let w = compare(f, &p);
        assert!(w <= 1e-12, "{f}: {w:e}");
    }
}

#[test]
fn and_so_are_fifty_random_inverters_of_each_kind() {
    let base =
        |f: &str| sei_ibr::parse_ibr(&std::fs::read_to_string(common::ibr(f)).unwrap()).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x11ea);
    let mut scale = |x: f64| x * rng.random_range(0.5..2.0);
    for k in 0..50 {
        let IbrParams::Gfm(mut g) = base("gfm-pogaku") else {
            unreachable!()
        };
        for v in [
            &mut g.lf, &mut g.rf, &mut g.cf, &mut g.kpv, &mut g.kiv, &mut g.kpc, &mut g.kic,
            &mut g.f, &mut g.v0,
        ] {
            *v = scale(*v);
        }
        compare(&format!("random GFM {k}"), &IbrParams::Gfm(g));
        let IbrParams::Gfl(mut g) = base("gfl-paper") else {
            unreachable!()
        };
        for v in [
            &mut g.lf,
            &mut g.rf,
            &mut g.cf,
            &mut g.kpc,
            &mut g.kic,
            &mut g.p_ref,
            &mut g.v0,
        ] {
            *v = scale(*v);
        }
        g.q_ref = scale(1000.0) - 1500.0;
        compare(&format!("random GFL {k}"), &IbrParams::Gfl(g));
    }
}
