//! The square-reduced reduction itself (PVL form, orthogonality, eigenvalues), the
//! square-reduced level test against the general 2n×2n eigensolver (its cross-check),
//! on the AB13DD battery `tests/data/hinf_battery.json` and on the peer benchmark's kind of
//! system, and the refinement of tangent clusters.

use faer::linalg::solvers::Solve;
use sei_numerics::freq::sigma_max_real;
use sei_numerics::hamiltonian::{
    assemble, blocks, level_test_keep, AxisTest, HamiltonianBlocks, LevelMethod, LevelSolver,
};
use sei_numerics::model_file::model_from_value;
use sei_numerics::square_reduced::{square_reduce, square_reduce_with, Steps, PANEL};
use sei_numerics::{hinf_norm, HinfOptions, StateSpace};

fn battery() -> Vec<(String, StateSpace, f64)> {
    let path = format!(
        "{}/../../tests/data/hinf_battery.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let v: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    v.iter()
        .map(|s| {
            let m = model_from_value(s, usize::MAX).unwrap();
            let g = s["reference"]["gamma"].as_f64().unwrap();
            (s["name"].as_str().unwrap().to_string(), m.sys, g)
        })
        .collect()
}

/// Away from tangency (levels 0.5, 0.9, 1.1 and 2 times the norm) both solvers find the same
/// crossings, at frequencies that agree to the square-reduced error δμ/(2ω) (plus 1e-8,
/// the general solver's relative axis band).
#[test]
fn crossings_agree_with_the_general_solver() {
    let axis = AxisTest::default();
    let mut structured = 0;
    let mut compared = 0;
    for (name, sys, norm) in battery() {
        let sys = sei_numerics::balance::balance(&sys);
        let sigma_d = sigma_max_real(sys.d()).unwrap();
        for factor in [0.5, 0.9, 1.1, 2.0] {
            let level = norm * factor;
            if !(level > sigma_d * (1.0 + 1e-6)) {
                continue;
            }
            let (s, _) =
                level_test_keep(&sys, level, sigma_d, &axis, false, LevelSolver::Structured)
                    .unwrap();
            let (g, _) =
                level_test_keep(&sys, level, sigma_d, &axis, false, LevelSolver::General).unwrap();
            if g.method == LevelMethod::Pencil {
                continue;
            }
            assert_eq!(g.method, LevelMethod::Hamiltonian);
            structured += usize::from(s.method == LevelMethod::SquareReduced);
            compared += 1;
            assert_eq!(
                s.omegas.len(),
                g.omegas.len(),
                "{name} at {factor}·γ: {:?} vs {:?}",
                s.omegas,
                g.omegas
            );
            // ω = √(−μ) carries δμ/(2ω), δμ = 100 ε‖H²‖ (the test's own error model).
            let norm_n = square_reduce(&blocks(&sys, level), false).norm_n;
            for (a, b) in s.omegas.iter().zip(&g.omegas) {
                let tol = 1e-8 * b + 100.0 * f64::EPSILON * norm_n / (2.0 * b);
                assert!(
                    (a - b).abs() <= tol,
                    "{name} at {factor}·γ: crossing {a} vs {b} (tol {tol:e})"
                );
            }
        }
    }
    // The structured path decides most levels itself (the rest fall back, by design).
    assert!(compared >= 100, "{compared}");
    assert!(
        structured * 10 >= compared * 9,
        "{structured} of {compared}"
    );
}

/// The norm by the general 2n×2n solver only (the cross-check).
fn general_norm(sys: &StateSpace) -> sei_numerics::HinfNorm {
    let opts = HinfOptions {
        solver: LevelSolver::General,
        ..HinfOptions::default()
    };
    hinf_norm(sys, &opts).unwrap()
}

/// The upper bounds of two brackets agree to 1e-8 relative.
fn assert_same_bracket(a: &sei_numerics::HinfNorm, b: &sei_numerics::HinfNorm, label: &str) {
    let rel = (a.gamma_upper - b.gamma_upper).abs() / b.gamma_upper;
    assert!(
        rel <= 1e-8,
        "{label}: [{}, {}] vs [{}, {}]",
        a.gamma_lower,
        a.gamma_upper,
        b.gamma_lower,
        b.gamma_upper
    );
}

/// The default (square-reduced) and the general-only solver give the same certified
/// bracket (to 1e-8) on every battery member, each confirmed by its Riccati check.
#[test]
fn norms_agree_with_the_general_solver() {
    for (name, sys, _) in battery() {
        let s = hinf_norm(&sys, &HinfOptions::default()).unwrap();
        let g = general_norm(&sys);
        assert!(s.upper_check.as_ref().is_some_and(|c| c.ok), "{name}");
        assert!(g.upper_check.as_ref().is_some_and(|c| c.ok), "{name}");
        assert_ne!(g.method, LevelMethod::SquareReduced, "{name}");
        // Both brackets are 1e-9 wide around the norm; on the battery's ill-conditioned
        // members (ζ = 1e-6 resonances under a similarity, where float64 resolves σ_max to
        // ~1e-8, see ab13dd_battery.rs) they may sit apart by that much.
        assert_same_bracket(&s, &g, &name);
    }
}

/// A peak far below ‖H‖ (a 0.1 rad/s resonance beside a 1e4 rad/s one): at the final level
/// the pair of eigenvalues off the axis by ~1e-7 is beyond the square-reduced accuracy
/// (its W-eigenvalues come out as two real numbers, i.e. on the axis), so the cluster is
/// refined on H; the refined pair is off the axis, mirror-symmetric as a Hamiltonian's must
/// be, and the Riccati confirmation uses its vectors.
#[test]
fn tangent_clusters_are_refined_on_h() {
    use faer::Mat;
    use sei_numerics::hamiltonian::Decomposed;
    // Blocks: resonance (ω 0.1, ζ 0.01), resonance (ω 1e4, ζ 0.3), a real pole at −500.
    let (w1, z1, w2, z2) = (0.1f64, 0.01f64, 1e4f64, 0.3f64);
    let a = Mat::from_fn(5, 5, |i, j| match (i, j) {
        (0, 1) => 1.0,
        (1, 0) => -w1 * w1,
        (1, 1) => -2.0 * z1 * w1,
        (2, 3) => 1.0,
        (3, 2) => -w2 * w2,
        (3, 3) => -2.0 * z2 * w2,
        (4, 4) => -500.0,
        _ => 0.0,
    });
    let b = Mat::from_fn(5, 2, |i, j| {
        [[0.0, 0.0], [1.0, 0.3], [0.0, 0.0], [0.5, 1e3], [1.0, 2.0]][i][j]
    });
    let c = Mat::from_fn(2, 5, |i, j| {
        [[1.0, 0.2, 1e-3, 0.0, 1.0], [0.3, 0.0, 0.0, 1e-3, 2.0]][i][j]
    });
    let sys = StateSpace::strictly_proper(a, b, c).unwrap();
    let h = hinf_norm(&sys, &HinfOptions::default()).unwrap();
    let check = h.upper_check.as_ref().unwrap();
    assert!(check.ok, "{check:?}");
    assert_eq!(check.method, "riccati_square_reduced");
    assert!((h.peak_rad_s - 0.1).abs() < 0.01, "{}", h.peak_rad_s);
    let bal = sei_numerics::balance::balance(&sys);
    let (lvl, dec) = level_test_keep(
        &bal,
        h.gamma_upper,
        0.0,
        &AxisTest::default(),
        true,
        LevelSolver::Structured,
    )
    .unwrap();
    assert_eq!(lvl.method, LevelMethod::SquareReduced);
    assert!(lvl.omegas.is_empty(), "{:?}", lvl.omegas);
    let Some(Decomposed::SquareReduced { groups, .. }) = dec else {
        panic!("not square-reduced");
    };
    assert_eq!(groups.len(), 1);
    let v = &groups[0].refined.values;
    assert_eq!(v.len(), 2);
    // One on each side of the axis, well outside the axis test's band. A near-Jordan pair
    // moves ~1e-7 under a 1e-10 perturbation, so its mirror symmetry (exact for H) is only
    // checked to 1e-2 of x and 1e-5 of ω.
    let (p, q) = (v[0], v[1]);
    assert!(p.re * q.re < 0.0, "{v:?}");
    assert!(p.re.abs().min(q.re.abs()) > 10.0 * 1e-8 * p.norm(), "{v:?}");
    assert!((p.re + q.re).abs() <= 1e-2 * p.re.abs(), "{v:?}");
    assert!((p.im - q.im).abs() <= 1e-5 * p.im, "{v:?}");
}

// The reduction itself, on random Hamiltonian blocks.
fn lcg(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
}

fn random_blocks(n: usize, seed: u64) -> HamiltonianBlocks<'static> {
    let mut s = seed;
    let f = sei_numerics::dense::from_fn(n, n, |_, _| lcg(&mut s));
    let b = sei_numerics::dense::from_fn(n, 2, |_, _| lcg(&mut s));
    let c = sei_numerics::dense::from_fn(2, n, |_, _| lcg(&mut s));
    HamiltonianBlocks {
        f: std::borrow::Cow::Owned(f),
        g_factors: (b.clone(), b.transpose().to_owned()),
        q_factors: (c.transpose().to_owned(), c.clone()),
    }
}

/// $\mathcal Q^\top N \mathcal Q$ has the PVL form and $\mathcal Q$ is orthogonal, to a
/// few hundred roundoffs of $\lVert N\rVert$ (`label` names the case in a failure). The
/// (2,1) block and the part below $W$'s subdiagonal test the reduction; $W$ itself is
/// formed as $S^\top NS$ from the same factor, so its comparison checks the assembly.
fn check_pvl(hb: &HamiltonianBlocks, label: &str) {
    for steps in [Steps::Unblocked, Steps::Blocked] {
        check_pvl_with(hb, steps, &format!("{label} {steps:?}"));
    }
}

fn check_pvl_with(hb: &HamiltonianBlocks, steps: Steps, label: &str) {
    let n = hb.f.nrows();
    let h = assemble(hb);
    let nmat = &h * &h;
    let sr = square_reduce_with(hb, true, steps);
    let (q1, q2) = sr.q.as_ref().unwrap();
    let qs = sei_numerics::dense::from_fn(2 * n, 2 * n, |i, j| match (i < n, j < n) {
        (true, true) => q1[(i, j)],
        (true, false) => q2[(i, j - n)],
        (false, true) => -q2[(i - n, j)],
        (false, false) => q1[(i - n, j - n)],
    });
    let eye = faer::Mat::<f64>::identity(2 * n, 2 * n);
    let orth = sei_numerics::eig::fro(&(qs.transpose() * &qs - &eye));
    assert!(
        orth < 100.0 * f64::EPSILON * (2 * n) as f64,
        "{label}: {orth:e}"
    );
    let t = qs.transpose() * &nmat * &qs;
    let tol = 200.0 * f64::EPSILON * sr.norm_n * (n as f64).max(1.0);
    for i in 0..n {
        for j in 0..n {
            // (2,1) block zero, (1,1) block = W (zero below the subdiagonal), (2,2) = Wᵀ.
            assert!(
                t[(n + i, j)].abs() < tol,
                "{label} Y[{i},{j}] = {:e}",
                t[(n + i, j)]
            );
            assert!((t[(i, j)] - sr.w[(i, j)]).abs() < tol, "{label} W[{i},{j}]");
            assert!(
                (t[(n + i, n + j)] - sr.w[(j, i)]).abs() < tol,
                "{label} (2,2)[{i},{j}]"
            );
        }
    }
    assert!(sr.below * sr.norm_n < tol, "{label}: below {:e}", sr.below);
    let fro_n = sei_numerics::eig::fro(&nmat);
    assert!((fro_n - sr.norm_n).abs() <= 1e-12 * fro_n, "{label}: ‖N‖");
}

/// The PVL form from one reflector to several blocks of the accumulation and panels of the
/// blocked steps (33, 97: a panel boundary, three panels and a partial one) and the
/// two-thread path (300 ≥ `PARALLEL_MIN`), each with both organisations of the steps.
#[test]
fn pvl_form_and_orthogonality() {
    const { assert!(300 >= sei_numerics::parallel::PARALLEL_MIN) };
    const { assert!(33 == PANEL + 1 && 97 > 3 * PANEL) };
    for (n, seed) in [
        (1, 1),
        (2, 2),
        (5, 3),
        (12, 4),
        (31, 5),
        (33, 6),
        (97, 10),
        (300, 11),
    ] {
        check_pvl(&random_blocks(n, seed), &format!("n={n}"));
    }
}

/// The same with factors that are not each other's transposes and m ≠ p: G = (BM)(M⁻¹Bᵀ)
/// with B of n×3, Q = (CᵀK)(K⁻¹C) with C of 2×n (M, K diagonal, far from I), so a
/// reduction that took G_rᵀ for G_l or Q_l for Q_rᵀ (in N = H² or its skew blocks) fails.
#[test]
fn pvl_form_with_unbalanced_factors() {
    for (n, seed) in [(7, 21), (40, 22), (300, 23)] {
        let mut s = seed;
        let f = sei_numerics::dense::from_fn(n, n, |_, _| lcg(&mut s));
        let b = sei_numerics::dense::from_fn(n, 3, |_, _| lcg(&mut s));
        let c = sei_numerics::dense::from_fn(2, n, |_, _| lcg(&mut s));
        let (m, k) = ([4.0, 0.25, 2.0], [3.0, 0.5]);
        let hb = HamiltonianBlocks {
            f: std::borrow::Cow::Owned(f),
            g_factors: (
                sei_numerics::dense::from_fn(n, 3, |i, j| b[(i, j)] * m[j]),
                sei_numerics::dense::from_fn(3, n, |i, j| b[(j, i)] / m[i]),
            ),
            q_factors: (
                sei_numerics::dense::from_fn(n, 2, |i, j| c[(j, i)] * k[j]),
                sei_numerics::dense::from_fn(2, n, |i, j| c[(i, j)] / k[i]),
            ),
        };
        check_pvl(&hb, &format!("unbalanced n={n}"));
    }
}

/// A column that is already reduced takes no reflector, and the step after it computes its
/// product afresh: F = diag(F₁, F₂) with B and C on the first block only, so N is
/// block-diagonal and the steps at the block boundary are identities.
#[test]
fn identity_steps_are_skipped() {
    // (The block boundary inside the second panel of the blocked steps at 45.)
    for (k, n, seed) in [(4, 9, 21), (1, 6, 22), (40, 45, 23)] {
        let mut s = seed;
        let f =
            sei_numerics::dense::from_fn(
                n,
                n,
                |i, j| {
                    if (i < k) == (j < k) {
                        lcg(&mut s)
                    } else {
                        0.0
                    }
                },
            );
        let b = sei_numerics::dense::from_fn(n, 2, |i, _| if i < k { lcg(&mut s) } else { 0.0 });
        let c = sei_numerics::dense::from_fn(2, n, |_, j| if j < k { lcg(&mut s) } else { 0.0 });
        let hb = HamiltonianBlocks {
            f: std::borrow::Cow::Owned(f),
            g_factors: (b.clone(), b.transpose().to_owned()),
            q_factors: (c.transpose().to_owned(), c.clone()),
        };
        check_pvl(&hb, &format!("block {k} of {n}"));
        // And the square roots of W's eigenvalues are still H's.
        assert_square_roots(&hb, &format!("block {k} of {n}"));
    }
}

/// $G$ and $Q$ held as factors are the textbook blocks, $D \ne 0$ included:
/// $G = \gamma BR^{-1}B^\top$, $Q = \gamma^{-1}C^\top(I + DR^{-1}D^\top)C$, $R = \gamma^2I - D^\top D$,
/// and their norms from the factors are the norms of the products.
#[test]
fn factored_blocks_are_the_textbook_blocks() {
    let mut s = 31;
    let (n, m, p) = (7, 2, 3);
    let a = sei_numerics::dense::from_fn(n, n, |i, j| lcg(&mut s) - if i == j { 3.0 } else { 0.0 });
    let b = sei_numerics::dense::from_fn(n, m, |_, _| lcg(&mut s));
    let c = sei_numerics::dense::from_fn(p, n, |_, _| lcg(&mut s));
    let d = sei_numerics::dense::from_fn(p, m, |_, _| 0.3 * lcg(&mut s));
    let sys = StateSpace::new(a, b.clone(), c.clone(), d.clone()).unwrap();
    let gamma = 2.5;
    let hb = blocks(&sys, gamma);
    let r = faer::Scale(gamma * gamma) * faer::Mat::<f64>::identity(m, m) - d.transpose() * &d;
    let rinv = r.partial_piv_lu().solve(faer::Mat::<f64>::identity(m, m));
    let g = faer::Scale(gamma) * (&b * &rinv * b.transpose());
    let w = faer::Mat::<f64>::identity(p, p) + &d * &rinv * d.transpose();
    let q = faer::Scale(1.0 / gamma) * (c.transpose() * &w * &c);
    let fro = sei_numerics::eig::fro;
    assert!(fro(&(hb.g() - &g)) <= 1e-13 * fro(&g), "G");
    assert!(fro(&(hb.q() - &q)) <= 1e-13 * fro(&q), "Q");
    assert!((hb.norm_g() - fro(&g)).abs() <= 1e-13 * fro(&g), "‖G‖");
    assert!((hb.norm_q() - fro(&q)).abs() <= 1e-13 * fro(&q), "‖Q‖");
    check_pvl(&hb, "D ≠ 0");
}

/// $\pm\sqrt{\mu(W)}$ are $H$'s eigenvalues, to the square-root accuracy
/// $\varepsilon\lVert N\rVert/|\lambda|$ the module docs state.
#[test]
fn square_roots_are_the_hamiltonian_eigenvalues() {
    for (n, seed) in [(3, 7), (10, 8), (40, 9)] {
        assert_square_roots(&random_blocks(n, seed), &format!("n={n}"));
    }
}

/// Every $\pm\sqrt{\mu}$ for the eigenvalues $\mu$ of $W$ matches one eigenvalue of $H$ (each
/// used once) to $10^4\varepsilon(\lVert N\rVert/|\lambda| + \lVert H\rVert_F)$.
fn assert_square_roots(hb: &HamiltonianBlocks, label: &str) {
    let h = assemble(hb);
    let mut ev: Vec<faer::c64> = h.eigenvalues().unwrap();
    let sr = square_reduce(hb, false);
    let mu: Vec<faer::c64> = sr.w.eigenvalues().unwrap();
    for m in mu {
        let l = m.sqrt();
        for cand in [l, -l] {
            let (k, d) = ev
                .iter()
                .enumerate()
                .map(|(k, z)| (k, (z - cand).norm()))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            let tol = 1e4
                * f64::EPSILON
                * (sr.norm_n / l.norm().max(1e-300) + sei_numerics::eig::fro(&h));
            assert!(d < tol, "{label}: λ={cand} off by {d:e} (tol {tol:e})");
            ev.swap_remove(k);
        }
    }
    assert!(ev.is_empty());
}

/// The large-model paths (from `PARALLEL_MIN` states: the computation on a pool thread, the
/// refinement's two factorisations and the Riccati products on two threads, F borrowed from
/// A or owned, A balanced or borrowed) give the bracket the general-only solver gives: a
/// random stable 300-state system, with D = 0 and D ≠ 0, as built (balanced to within powers
/// of two already: A borrowed) and under a diagonal similarity by powers of two (the same
/// G, a balanced copy).
#[test]
fn large_models_agree_with_the_general_solver() {
    let n = 300;
    const { assert!(300 >= sei_numerics::parallel::PARALLEL_MIN) };
    let mut s = 7;
    // Entries uniform in ±1/2: the spectral radius is about √(n/12) = 5; the shift makes A
    // Hurwitz with room.
    let a = sei_numerics::dense::from_fn(n, n, |i, j| lcg(&mut s) - if i == j { 6.0 } else { 0.0 });
    let b = sei_numerics::dense::from_fn(n, 2, |_, _| lcg(&mut s));
    let c = sei_numerics::dense::from_fn(2, n, |_, _| lcg(&mut s));
    let d = sei_numerics::dense::from_fn(2, 2, |_, _| 0.1 * lcg(&mut s));
    let scale = |i: usize| 2f64.powi((i % 7) as i32 - 3);
    for d in [faer::Mat::<f64>::zeros(2, 2), d] {
        let plain = StateSpace::new(a.clone(), b.clone(), c.clone(), d.clone()).unwrap();
        let scaled = StateSpace::new(
            sei_numerics::dense::from_fn(n, n, |i, j| a[(i, j)] * scale(i) / scale(j)),
            sei_numerics::dense::from_fn(n, 2, |i, j| b[(i, j)] * scale(i)),
            sei_numerics::dense::from_fn(2, n, |i, j| c[(i, j)] / scale(j)),
            d.clone(),
        )
        .unwrap();
        use std::borrow::Cow;
        let balance = sei_numerics::balance::balance;
        assert!(matches!(balance(&plain), Cow::Borrowed(_)));
        assert!(matches!(balance(&scaled), Cow::Owned(_)));
        let general = general_norm(&plain);
        assert!(general.upper_check.as_ref().is_some_and(|c| c.ok));
        for (label, sys) in [("as built", &plain), ("scaled", &scaled)] {
            let h = hinf_norm(sys, &HinfOptions::default()).unwrap();
            // Confirmed by the square-reduced subspace itself (not by the general fallback,
            // which would hide a broken product pair in the check).
            let check = h.upper_check.as_ref().expect("checked");
            assert!(check.ok, "{label}");
            assert_eq!(check.method, "riccati_square_reduced", "{label}");
            assert_eq!(h.method, LevelMethod::SquareReduced, "{label}");
            assert_same_bracket(&h, &general, label);
            // The two-thread paths (the ranking's LUs side by side, the parallel products)
            // are deterministic: a second run gives the same bits.
            let again = hinf_norm(sys, &HinfOptions::default()).unwrap();
            assert_eq!(
                (
                    h.gamma_lower.to_bits(),
                    h.gamma_upper.to_bits(),
                    h.peak_rad_s.to_bits()
                ),
                (
                    again.gamma_lower.to_bits(),
                    again.gamma_upper.to_bits(),
                    again.peak_rad_s.to_bits()
                ),
                "{label}"
            );
        }
    }
}
