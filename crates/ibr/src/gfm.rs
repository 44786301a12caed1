//! Grid-forming droop inverter, fast states only (Appendix `app: GFM_IBR`).
//!
//! With δ, P, Q frozen the set points $v^*_{od}, v^*_{oq}$ are constant, so in deviations:
//!
//! * voltage PI, eq. `v_controller`: $\dot\phi_d = -v_{od}$,
//!   $i^*_{ld} = -K_{pv} v_{od} - F i_{od} - \omega_0 C_f v_{oq} + K_{iv}\phi_d$ (q alike, $+\omega_0 C_f v_{od}$);
//! * current PI, eq. `I_controller`: $\dot\gamma_d = i^*_{ld} - i_{ld}$,
//!   $v_{id} = K_{pc}(i^*_{ld} - i_{ld}) - \omega_0 L_f i_{lq} + K_{ic}\gamma_d$ (q alike, $+\omega_0 L_f i_{ld}$);
//! * LC filter, eq. `LC_filter`, with $i_o$ into the IBR:
//!   $L_f \dot i_{ld} = -r_f i_{ld} + \omega_0 L_f i_{lq} + v_{id} - v_{od}$,
//!   $C_f \dot v_{od} = \omega_0 C_f v_{oq} + i_{ld} + i_{od}$.

use crate::params::GfmParams;
use crate::IbrError;
use sei_numerics::StateSpace;

/// State names, in order.
pub const STATES: [&str; 8] = [
    "phi_d", "phi_q", "gamma_d", "gamma_q", "i_ld", "i_lq", "v_od", "v_oq",
];

// Indices into the extended vector [x; u] = [φd, φq, γd, γq, ild, ilq, vod, voq, iod, ioq].
const PHI_D: usize = 0;
const PHI_Q: usize = 1;
const GAM_D: usize = 2;
const GAM_Q: usize = 3;
const IL_D: usize = 4;
const IL_Q: usize = 5;
const VO_D: usize = 6;
const VO_Q: usize = 7;
const IO_D: usize = 8;
const IO_Q: usize = 9;

/// The linear model Δi_odq → Δv_odq (8 states, 2 inputs, 2 outputs).
pub fn linear_model(p: &GfmParams) -> Result<StateSpace, IbrError> {
    let w0 = p.omega_0;
    let z = || vec![0.0; 10];
    // Current references as rows over [x; u].
    let mut ild_ref = z();
    ild_ref[PHI_D] = p.kiv;
    ild_ref[VO_D] = -p.kpv;
    ild_ref[VO_Q] = -w0 * p.cf;
    ild_ref[IO_D] = -p.f;
    let mut ilq_ref = z();
    ilq_ref[PHI_Q] = p.kiv;
    ilq_ref[VO_Q] = -p.kpv;
    ilq_ref[VO_D] = w0 * p.cf;
    ilq_ref[IO_Q] = -p.f;
    // Inverter voltages v_id = K_pc (i*_ld − i_ld) − ω0 L_f i_lq + K_ic γ_d.
    let mut vid: Vec<f64> = ild_ref.iter().map(|x| p.kpc * x).collect();
    vid[IL_D] -= p.kpc;
    vid[IL_Q] -= w0 * p.lf;
    vid[GAM_D] += p.kic;
    let mut viq: Vec<f64> = ilq_ref.iter().map(|x| p.kpc * x).collect();
    viq[IL_Q] -= p.kpc;
    viq[IL_D] += w0 * p.lf;
    viq[GAM_Q] += p.kic;

    let mut rows = vec![z(); 8];
    rows[PHI_D][VO_D] = -1.0;
    rows[PHI_Q][VO_Q] = -1.0;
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
    crate::from_rows(&rows, 8, &[VO_D, VO_Q])
}
