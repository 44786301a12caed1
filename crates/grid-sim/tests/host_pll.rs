//! `grid_sim::host_pll`: the frequency of a sampled voltage, and the loop locking onto it.

use grid_sim::host_pll::{frequency, HostPll};
use std::f64::consts::TAU;

fn abc(v: f64, phi: f64) -> [f64; 3] {
    grid_sim::emt::inv_park(0.0, [v * phi.cos(), v * phi.sin()])
}

/// A 50.3 Hz sinusoid sampled at 10 µs over 20 ms: its frequency to rounding.
#[test]
fn the_frequency_of_a_sampled_sinusoid() {
    let w = TAU * 50.3;
    let s: Vec<(f64, [f64; 3])> = (0..=2000)
        .map(|k| {
            let t = k as f64 * 1e-5;
            (t, abc(325.0, w * t + 0.4))
        })
        .collect();
    let got = frequency(&s).expect("frequency");
    assert!((got - w).abs() <= 1e-9 * w, "{got} vs {w}");
    assert!(frequency(&s[..1]).is_none());
    assert!(frequency(&[(0.0, [0.0; 3]), (1.0, [0.0; 3])]).is_none());
}

/// The loop closed on a voltage turning 2 rad/s faster than ω_nom, with the frame angle
/// integrated as the host does (ω held over each 10 µs step): it locks, v_q → 0 and
/// ω → ω_nom + 2 to 1e-8 rad/s within 1 s (the loop's time constant is 1/(ζω_c) =
/// 22.5 ms: e^(−44) of the offset is left; what remains is the rounding of a frame angle
/// summed to 316 rad in 1e5 steps, ~1e-13 rad per step, times k_p: measured 1.9e-9).
#[test]
fn the_loop_locks_onto_a_frequency_offset() {
    let (w_nom, offset, h) = (314.159, 2.0, 1e-5);
    let mut pll = HostPll::new(w_nom);
    let mut theta = 0.0;
    let mut w = pll.omega();
    for k in 0..100_000 {
        let t = k as f64 * h;
        let v = grid_sim::emt::park(theta, &abc(325.0, (w_nom + offset) * t + 0.3));
        w = pll.update(t, v);
        theta += w * h;
    }
    let t = 100_000.0 * h;
    let v = grid_sim::emt::park(theta, &abc(325.0, (w_nom + offset) * t + 0.3));
    assert!((w - w_nom - offset).abs() < 1e-8, "{}", w - w_nom);
    assert!(v[1].abs() < 1e-6 * 325.0, "{}", v[1]);
    assert!(v[0] > 0.0);
}
