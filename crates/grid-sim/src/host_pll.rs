//! The host's frequency estimate for a three-phase FMU without an `omega` output (as many
//! EMT tools export an inverter: v_abc out, nothing about its control frame).
//!
//! The EMT mode holds each FMU's voltage in a rotating frame between communication points
//! and runs the SEI law in it ([`crate::emt`]); a three-phase FMU with `omega` names that
//! frame's frequency itself. Without it the host locks a frame onto the FMU's voltage with
//! a synchronous-reference-frame PLL whose angle is the host's own δ of the inverter
//! (θ = ω₀t + δ, δ̇ = ω − ω₀, integrated by the host with ω held between points). At each
//! communication point t_n, with v_dq = Park(θ(t_n), v_abc(t_n)):
//!
//! $$e_n = \frac{v_q}{|v_{dq}|},\qquad
//!   \eta_n = \eta_{n-1} + k_i\, e_n\,(t_n - t_{n-1}),\qquad
//!   \omega_n = \omega_{\mathrm{nom}} + k_p\, e_n + \eta_n,$$
//!
//! a type-2 loop (no steady-state phase error at a constant frequency offset) with
//! k_p = 2ζω_c, k_i = ω_c² ([`ZETA`], [`CROSSOVER`]). ω_nom is the FMU's no-load frequency,
//! measured from its voltage when it is opened ([`frequency`]). In steady state the frame
//! is aligned with the voltage (v_q = 0), not with the FMU's hidden control frame: the SEI
//! law is the same law in any synchronously turning frame, its references measured in
//! this one when it arms.

use std::f64::consts::{FRAC_1_SQRT_2, TAU};

/// Damping ratio of the loop.
pub const ZETA: f64 = FRAC_1_SQRT_2;

/// Natural frequency of the loop (rad/s): 2π·10 Hz, twice the droop's power filter (31.4
/// rad/s in the seed's inverters), so that the frame turns about as slowly as a droop
/// controller's own, and far below the communication rate (2π/H = 6.3e5 rad/s at the
/// default H = 10 µs). A faster loop follows the voltage's transient angle more closely and
/// moves the SEI's frame further from the inverter's control frame: on `two-ibr-sei` through
/// its tie, the phase currents differ from the run with `omega` by 0.41 A at 10 Hz, 0.88 A
/// at 30 Hz and 1.31 A at 100 Hz, of a 21.6 A peak (`tests/tests/fmu_scenarios.rs`).
pub const CROSSOVER: f64 = TAU * 10.0;

/// Proportional gain (rad/s per unit of v_q/|v|).
pub const K_P: f64 = 2.0 * ZETA * CROSSOVER;

/// Integral gain (rad/s² per unit of v_q/|v|).
pub const K_I: f64 = CROSSOVER * CROSSOVER;

/// The span of the no-load frequency measurement (s) and its sampling step.
pub const MEASURE_SPAN: f64 = 0.02;
/// See [`MEASURE_SPAN`].
pub const MEASURE_STEP: f64 = 1e-5;

/// One FMU's loop.
#[derive(Clone, Debug)]
pub struct HostPll {
    omega_nom: f64,
    eta: f64,
    last: Option<f64>,
    omega: f64,
}

impl HostPll {
    /// The loop at rest at ω_nom.
    pub fn new(omega_nom: f64) -> HostPll {
        HostPll {
            omega_nom,
            eta: 0.0,
            last: None,
            omega: omega_nom,
        }
    }

    /// The frequency estimate now (rad/s).
    pub fn omega(&self) -> f64 {
        self.omega
    }

    /// The update at communication point `t` with the voltage `v_dq` in the host's frame;
    /// the new estimate. A zero voltage leaves the estimate where it is.
    pub fn update(&mut self, t: f64, v_dq: [f64; 2]) -> f64 {
        let mag = v_dq[0].hypot(v_dq[1]);
        let e = if mag > 0.0 { v_dq[1] / mag } else { 0.0 };
        let dt = self.last.map_or(0.0, |s| (t - s).max(0.0));
        self.last = Some(t);
        self.eta += K_I * e * dt;
        self.omega = self.omega_nom + K_P * e + self.eta;
        self.omega
    }
}

/// The frequency (rad/s) of a balanced three-phase voltage sampled at `samples` (time,
/// v_abc): the unwrapped advance of its space vector's angle from the first sample to the
/// last over the time between them. `None` with fewer than two samples, a zero voltage or
/// a non-finite result.
pub fn frequency(samples: &[(f64, [f64; 3])]) -> Option<f64> {
    let angle = |v: &[f64; 3]| {
        let dq = crate::emt::park(0.0, v);
        (dq[0].hypot(dq[1]) > 0.0).then(|| dq[1].atan2(dq[0]))
    };
    let (first, last) = (samples.first()?, samples.last()?);
    let mut prev = angle(&first.1)?;
    let mut total = 0.0;
    for (_, v) in &samples[1..] {
        let a = angle(v)?;
        let mut d = a - prev;
        d -= TAU * (d / TAU).round();
        total += d;
        prev = a;
    }
    let w = total / (last.0 - first.0);
    w.is_finite().then_some(w)
}
