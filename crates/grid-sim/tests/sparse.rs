//! The sparse eigenanalysis (`grid-sim eig --sparse`) against the dense one on generated
//! networks: the same rightmost eigenvalues, the same verdict.

use grid_sim::analysis::{analyse, analyse_sparse};
mod common;

use common::generated as load;
use grid_sim::generate::{SeiChoice, Spec, Topology};

/// The generated 20-inverter network with SEIs (its 298 states).
fn spec_is_twenty_with_seis(sys: &grid_sim::model::System) -> bool {
    sys.ibrs.len() == 20 && sys.ibrs.iter().all(|i| i.sei.is_some())
}

/// The sparse path against the dense one: every eigenvalue it reports is a dense
/// eigenvalue, and every dense eigenvalue inside a shift's disk (the region where the sparse
/// path claims completeness) is reported; the verdicts agree, to `tol` relative (to |λ|,
/// at least 1): 1e-8 on the generated chains with SEIs (issue 13's model; measured 9.5e-11
/// on 50 inverters, 1.5e-9 on 20), 1e-7 on the unstable one and on the meshed network of
/// GFMs, GFLs and constant-power loads (measured 1.1e-8 and 1.0e-8). These networks have clusters of nearly identical,
/// ill-conditioned slow modes (many equal inverters) and entries from 1e-3 to 1e7: before
/// the dense path balanced the Jacobian (`sei_numerics::balance::matrix_scales`) its
/// backward error ε‖J‖ moved those slow modes by up to 3.6e-5 relative
/// (`grid-sim eig gen/n50/scenario.json --at 0.5 [--sparse]`).
fn agree(spec: Spec, t: f64, count: usize, tol: f64) {
    let dir = tempfile::tempdir().unwrap();
    let sys = load(&spec, dir.path());
    let dense = analyse(&sys, t).unwrap();
    let (sparse, info) = analyse_sparse(&sys, t, count).unwrap();
    assert!(info.max_residual <= 1e-10, "{}", info.max_residual);
    // The colouring's figure quoted in docs/scenario.md: 20 inverters, seed 1.
    if spec_is_twenty_with_seis(&sys) {
        assert_eq!(info.colours, 31);
    }
    assert_eq!(sparse.stable, dense.stable);
    let worst = sparse
        .eigenvalues
        .iter()
        .map(|e| {
            dense
                .eigenvalues
                .iter()
                .map(|d| (d.re - e.re).hypot(d.im - e.im) / e.re.hypot(e.im).max(1.0))
                .fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max);
    eprintln!(
        "sparse vs dense: {} eigenvalues, largest relative difference {worst:.2e}; max Re λ {} / {}",
        sparse.eigenvalues.len(),
        sparse.max_real_eig,
        dense.max_real_eig
    );
    assert!(
        (sparse.max_real_eig - dense.max_real_eig).abs() <= tol * dense.max_real_eig.abs().max(1.0)
    );
    let near = |a: (f64, f64), b: (f64, f64)| {
        let scale = a.0.hypot(a.1).max(1.0);
        (a.0 - b.0).hypot(a.1 - b.1) <= tol * scale
    };
    for s in &sparse.eigenvalues {
        assert!(
            dense
                .eigenvalues
                .iter()
                .any(|d| near((d.re, d.im), (s.re, s.im))),
            "sparse {} {} is no dense eigenvalue",
            s.re,
            s.im
        );
    }
    let mut inside = 0;
    for d in &dense.eigenvalues {
        let covered = info
            .shifts
            .iter()
            .any(|r| (d.re - r.shift_re).hypot(d.im.abs() - r.shift_im) < r.radius * (1.0 - 1e-6));
        if covered {
            inside += 1;
            assert!(
                sparse
                    .eigenvalues
                    .iter()
                    .any(|s| near((d.re, d.im), (s.re, s.im))),
                "dense {} {} inside a shift's disk was not found",
                d.re,
                d.im
            );
        }
    }
    assert!(inside >= count, "{inside}");
    // The rightmost found is the dense rightmost, and names the same state.
    let (s1, d1) = (&sparse.eigenvalues[1], &dense.eigenvalues[1]);
    assert!(near((d1.re, d1.im.abs()), (s1.re, s1.im.abs())));
}

#[test]
fn twenty_inverters_with_seis() {
    agree(
        Spec {
            sei: SeiChoice::All,
            ..Spec::new(20, 2)
        },
        0.5,
        20,
        1e-8,
    );
}

/// Issue 13's comparison: the 50-inverter chain with SEIs, the 20 rightmost to 1e-8.
#[test]
fn fifty_inverters_with_seis() {
    agree(
        Spec {
            sei: SeiChoice::All,
            ..Spec::new(50, 2)
        },
        0.5,
        20,
        1e-8,
    );
}

#[test]
fn twenty_inverters_without_seis_unstable() {
    agree(Spec::new(20, 2), 0.5, 10, 1e-7);
}

#[test]
fn fifty_inverters_meshed_mixed() {
    agree(
        Spec {
            topology: Topology::Meshed,
            gfl_every: 5,
            rl_every: 3,
            cpl_every: 7,
            sei: SeiChoice::All,
            seed: 7,
            ..Spec::new(50, 3)
        },
        0.0,
        20,
        1e-7,
    );
}

#[test]
fn droop_model_is_refused() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../specs/scenarios/two-ibr-simplified.json");
    let sys = grid_sim::load(&path).unwrap();
    let e = analyse_sparse(&sys, 0.5, 5).unwrap_err();
    assert_eq!(e.exit(), sei_io::Exit::Usage, "{e}");
}

#[test]
fn sparse_and_dense_newton_find_the_same_operating_point() {
    let dir = tempfile::tempdir().unwrap();
    let sys = load(
        &Spec {
            sei: SeiChoice::All,
            gfl_every: 5,
            cpl_every: 7,
            ..Spec::new(50, 2)
        },
        dir.path(),
    );
    for t in [0.0, 0.5] {
        let topo = sys.topology_at(t);
        let refs = grid_sim::analysis::sei_refs(&sys, t).unwrap();
        let s = grid_sim::equilibrium::solve_with(&sys, &topo, &refs, 0).unwrap();
        let d = grid_sim::equilibrium::solve_with(&sys, &topo, &refs, usize::MAX).unwrap();
        for (a, b) in s.x.iter().zip(&d.x) {
            assert!((a - b).abs() <= 1e-9 * b.abs().max(1.0), "{a} vs {b}");
        }
        for (a, b) in s.island_omega.iter().zip(&d.island_omega) {
            assert!((a - b).abs() <= 1e-12 * b.abs(), "{a} vs {b}");
        }
    }
}

/// The d-q run with the sparse BDF (faer's sparse LU, the declared pattern) against the
/// dense BDF on the same generated network: every sampled state within `tol` of its range
/// over the run. The two share the integrator and the Jacobian's values; they differ in
/// the LU's roundoff only, so their steps coincide and the trajectories agree far below
/// the integration tolerance (1e-6): measured 5.3e-11 (20 inverters) and 4.2e-9 (50, a
/// growing mode amplifies the roundoff); `tol` is 20× those (docs/scenario.md quotes them).
fn same_trajectories(spec: Spec, t_end: f64, tol: f64) {
    let dir = tempfile::tempdir().unwrap();
    let mut sys = load(&spec, dir.path());
    sys.t_end = t_end;
    let base = grid_sim::sim::SimOptions::for_system(&sys);
    let run = |sparse_min: usize| {
        let o = grid_sim::sim::SimOptions {
            output_step: 1e-3,
            sparse_min,
            ..base
        };
        grid_sim::sim::simulate(&sys, &o, &mut grid_sim::sim::quiet).unwrap()
    };
    let (dense, sparse) = (run(usize::MAX), run(0));
    assert!(dense.failure.is_none() && sparse.failure.is_none());
    assert_eq!(dense.t, sparse.t);
    let n = sys.nstates();
    let mut worst = 0.0f64;
    for i in 0..n {
        let (lo, hi) = dense
            .x
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(x[i]), b.max(x[i]))
            });
        let range = (hi - lo).max(1e-3 * hi.abs().max(lo.abs())).max(1e-9);
        for (a, b) in dense.x.iter().zip(&sparse.x) {
            worst = worst.max((a[i] - b[i]).abs() / range);
        }
    }
    assert!(
        worst < tol,
        "largest difference {worst:e} of a state's range"
    );
}

#[test]
fn sparse_bdf_runs_the_dense_trajectories_twenty() {
    same_trajectories(
        Spec {
            sei: SeiChoice::All,
            ..Spec::new(20, 2)
        },
        0.6,
        1e-9,
    );
}

#[test]
fn sparse_bdf_runs_the_dense_trajectories_fifty_unstable() {
    same_trajectories(Spec::new(50, 2), 0.5, 1e-7);
}
