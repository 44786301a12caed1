//! Grid-following inverter, with the PLL frozen (Appendix `app: GFL_IBR`).
//!
//! The set-point block, eq. `set_point_gen`, is used with the physically consistent sign:
//! the inverter *injects* $P^*$, and since $i_o$ points into the IBR, $P = \tfrac32 v_{od} i_{ld}$
//! at steady state, so $i^*_{ld} = \tfrac23 P^*/v_{od}$ and $i^*_{lq} = -\tfrac23 Q^*/v_{od}$.
//! (The printed sign makes the capacitor see a negative conductance and $A$ is not Hurwitz.)
//! Linearised at $v_{od} = V_0$, $v_{oq} = 0$:
//! $\Delta i^*_{ld} = -\tfrac23 P^*/V_0^2\,\Delta v_{od}$, $\Delta i^*_{lq} = \tfrac23 Q^*/V_0^2\,\Delta v_{od}$.
//! Current PI and LC filter as for the GFM inverter.

use crate::params::GflParams;
use crate::IbrError;
use sei_numerics::StateSpace;

/// State names, in order.
pub const STATES: [&str; 6] = ["gamma_d", "gamma_q", "i_ld", "i_lq", "v_od", "v_oq"];

const GAM_D: usize = 0;
const GAM_Q: usize = 1;
const IL_D: usize = 2;
const IL_Q: usize = 3;
const VO_D: usize = 4;
const VO_Q: usize = 5;
const IO_D: usize = 6;
const IO_Q: usize = 7;

/// The linear model Δi_odq → Δv_odq (6 states, 2 inputs, 2 outputs).
pub fn linear_model(p: &GflParams) -> Result<StateSpace, IbrError> {
    let w0 = p.omega_0;
    let z = || vec![0.0; 8];
    let g_p = 2.0 / 3.0 * p.p_ref / (p.v0 * p.v0);
    let g_q = 2.0 / 3.0 * p.q_ref / (p.v0 * p.v0);
    let mut ild_ref = z();
    ild_ref[VO_D] = -g_p;
    let mut ilq_ref = z();
    ilq_ref[VO_D] = g_q;
    let mut vid: Vec<f64> = ild_ref.iter().map(|x| p.kpc * x).collect();
    vid[IL_D] -= p.kpc;
    vid[IL_Q] -= w0 * p.lf;
    vid[GAM_D] += p.kic;
    let mut viq: Vec<f64> = ilq_ref.iter().map(|x| p.kpc * x).collect();
    viq[IL_Q] -= p.kpc;
    viq[IL_D] += w0 * p.lf;
    viq[GAM_Q] += p.kic;

    let mut rows = vec![z(); 6];
    rows[GAM_D] = ild_ref.clone();
    rows[GAM_D][IL_D] -= 1.0;
    rows[GAM_Q] = ilq_ref.clone();
    rows[GAM_Q][IL_Q] -= 1.0;
    rows[IL_D] = vid.iter().map(|x| x / p.lf).collect();
    rows[IL_D][IL_D] -= p.rf / p.lf;
    rows[IL_D][IL_Q] += w0;
    rows[IL_D][VO_D] -= 1.0 / p.lf;
    rows[IL_Q] = viq.iter().map(|x| x / p.lf).collect();
    rows[IL_Q][IL_Q] -= p.rf / p.lf;
    rows[IL_Q][IL_D] -= w0;
    rows[IL_Q][VO_Q] -= 1.0 / p.lf;
    rows[VO_D][VO_Q] = w0;
    rows[VO_D][IL_D] = 1.0 / p.cf;
    rows[VO_D][IO_D] = 1.0 / p.cf;
    rows[VO_Q][VO_D] = -w0;
    rows[VO_Q][IL_Q] = 1.0 / p.cf;
    rows[VO_Q][IO_Q] = 1.0 / p.cf;
    crate::from_rows(&rows, 6, &[VO_D, VO_Q])
}
