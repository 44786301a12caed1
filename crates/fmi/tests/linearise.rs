//! Linearising a model-exchange FMU's port: the Reference FMU `StateSpace` (FMI 3.0) with
//! matrices set through `--set`-style assignments must give back those matrices. It is
//! linear, so central differences are exact up to rounding: the tolerance 1e-9 relative to
//! the largest entry is rounding (ε/h ≈ 1e-11 with h = ε^{1/3}) with a margin of 100.
//!
//! The FMU keeps its default sizes m = n = r = 3 and the port takes u[1], u[2] → y[1], y[2]:
//! the third input and output are not part of the port (their columns and rows are set to
//! values that must not appear). Setting the structural parameters instead trips a bug of
//! this Reference FMU version (its `setUInt64` advances the value index before checking the
//! count, so a single value is always "too few").

use sei_fmi::port::{linear_port, parse_assignment, PortRequest};
use sei_fmi::{Options, Worker};

fn worker() -> Worker {
    Worker::program(env!("CARGO_BIN_EXE_sei-fmu-worker").into())
}

const A: [[f64; 3]; 3] = [[-1.0, 2.0, 0.0], [-3.0, -4.0, 1.5], [0.5, 0.0, -2.0]];
const B: [[f64; 2]; 3] = [[1.0, 0.0], [0.5, -1.0], [0.0, 2.0]];
const C: [[f64; 3]; 2] = [[1.0, 0.0, -1.0], [0.0, 3.0, 0.5]];

fn flat<const N: usize>(m: &[[f64; N]]) -> String {
    m.iter()
        .flatten()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join(" ")
}

fn request() -> PortRequest {
    // B with a third column and C with a third row outside the port.
    let b3: Vec<[f64; 3]> = B.iter().map(|r| [r[0], r[1], 7.0]).collect();
    let mut c3: Vec<[f64; 3]> = C.to_vec();
    c3.push([9.0, 9.0, 9.0]);
    let set = [
        format!("A={}", flat(&A)),
        format!("B={}", flat(&b3)),
        format!("C={}", flat(&c3)),
        "D=0 0 0 0 0 0 0 0 0".into(),
        "x0=0.1 -0.2 0.3".into(),
        // The input outside the port is held at 0 (its start is 3).
        "u=0 0 0".into(),
    ];
    PortRequest {
        set: set
            .iter()
            .map(|s| parse_assignment(s).expect("assignment"))
            .collect(),
        operating_point: vec![("u[1]".into(), 0.0), ("u[2]".into(), 0.0)],
        inputs: vec!["u[1]".into(), "u[2]".into()],
        outputs: vec!["y[1]".into(), "y[2]".into()],
    }
}

#[test]
#[allow(clippy::needless_range_loop)]
fn state_space_fmu_linearises_to_the_matrices_it_was_given() {
    let dir = tempfile::tempdir().expect("tempdir");
    let Some(fmu) = sei_fmu_testkit::reference_fmu("StateSpace", 3, dir.path()) else {
        eprintln!("SKIPPED: the Reference FMUs' sources are absent");
        return;
    };
    let pm = linear_port(&fmu, &request(), &worker(), Options::default()).expect("linearise");
    let l = &pm.lin;
    let mut worst: f64 = 0.0;
    for i in 0..3 {
        for j in 0..3 {
            worst = worst.max((l.a[i][j] - A[i][j]).abs());
        }
        for j in 0..2 {
            worst = worst.max((l.b[i][j] - B[i][j]).abs());
            worst = worst.max((l.c[j][i] - C[j][i]).abs());
        }
    }
    for row in &l.d {
        for x in row {
            worst = worst.max(x.abs());
        }
    }
    eprintln!(
        "StateSpace: largest entry error {worst:.1e}; agreement {:.1e}; residual {:.1e}",
        l.method.agreement, l.residual
    );
    assert!(worst < 1e-9 * 4.0, "{worst}");
    // The operating point with u = 0 is x = 0, found by Newton from x0.
    assert!(l.x0.iter().all(|x| x.abs() < 1e-12), "{:?}", l.x0);
    assert_eq!(pm.states, ["x[1]", "x[2]", "x[3]"]);
    assert_eq!(pm.fmi_version, "3.0");
    assert_eq!(pm.fmu_sha256.len(), 64);
}

#[test]
fn the_port_check_says_what_the_fmu_lacks() {
    let dir = tempfile::tempdir().expect("tempdir");
    let Some(fmu) = sei_fmu_testkit::reference_fmu("StateSpace", 3, dir.path()) else {
        eprintln!("SKIPPED: the Reference FMUs' sources are absent");
        return;
    };
    // The default d-q names: StateSpace has none of them.
    let e = linear_port(&fmu, &PortRequest::default(), &worker(), Options::default())
        .expect_err("lacks");
    let msg = e.to_string();
    for n in ["i_od", "i_oq", "v_od", "v_oq"] {
        assert!(msg.contains(&format!("no variable \"{n}\"")), "{msg}");
    }
    assert_eq!(e.exit() as i32, 3);
    // An output used as an input.
    let mut r = request();
    r.inputs = vec!["y[1]".into(), "u[2]".into()];
    let msg = linear_port(&fmu, &r, &worker(), Options::default())
        .expect_err("lacks")
        .to_string();
    assert!(
        msg.contains("\"y[1]\" has causality \"output\", not \"input\""),
        "{msg}"
    );
    // A wrong number of values.
    let mut r = request();
    r.set[0] = parse_assignment("A=1 2").expect("assignment");
    let msg = linear_port(&fmu, &r, &worker(), Options::default())
        .expect_err("count")
        .to_string();
    assert!(msg.contains("A: has 9 elements, 2 values given"), "{msg}");
}

/// A frame angle the FMU integrates and nothing reads (dδ/dt = 1e-3 v_od + 5, never 0)
/// made Newton's method meet a singular Jacobian; it is removed as a free integrator, and
/// the port's model is the one of the same FMU without it, to the bit.
#[test]
fn a_free_integrator_is_removed_and_the_port_model_is_unchanged() {
    let dir = tempfile::tempdir().expect("tempdir");
    let plain = sei_fmu_testkit::block_fmu(dir.path());
    let angle = sei_fmu_testkit::block_angle_fmu(dir.path());
    let req = PortRequest::default();
    let a = linear_port(&plain, &req, &worker(), Options::default()).expect("plain");
    let b = linear_port(&angle, &req, &worker(), Options::default()).expect("with an angle");
    assert!(a.lin.free_integrators.is_empty());
    assert_eq!(b.lin.free_integrators, vec![2]);
    assert_eq!(b.all_states, vec!["v_d", "v_q", "delta"]);
    assert_eq!(b.states, a.states);
    assert_eq!(
        (&b.lin.a, &b.lin.b, &b.lin.c, &b.lin.d),
        (&a.lin.a, &a.lin.b, &a.lin.c, &a.lin.d)
    );
    // A = -1e4 I: the block's own equations (differences of a linear f: rounding only).
    for (i, row) in a.lin.a.iter().enumerate() {
        for (k, x) in row.iter().enumerate() {
            let want = if i == k { -1e4 } else { 0.0 };
            assert!((x - want).abs() <= 1e-9 * 1e4, "A[{i}][{k}] = {x}");
        }
    }
    // The operating point's residual is the other states'; δ's derivative is not 0.
    assert!(b.lin.residual <= 1e-6, "{}", b.lin.residual);
}
