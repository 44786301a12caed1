//! The named state layouts: every block of the state vector declares its states once,
//! here. Everything else (the equations, the equilibrium guess, the outputs, the
//! participation tables, the EMT mode, the tests) indexes a block by these names.
//!
//! A block's offset in the whole state vector comes from [`crate::model::System`]
//! (`ibr_offset`, `ig_index`, `line_state`, `rl_state`); a state is `x[offset + NAME]`.

/// Every inverter block starts with its angle δ (its frame against the common one).
pub const ANGLE: usize = 0;

/// A detailed grid-forming inverter (Appendix `app: GFM_IBR`): power angle and filtered
/// powers (eqs. `droop`, `inst_pq`), voltage and current PI integrators (eqs.
/// `v_controller`, `I_controller`), the LC filter (eq. `LC_filter`) and the coupling
/// inductor's current.
pub mod gfm {
    pub const DELTA: usize = 0;
    pub const P: usize = 1;
    pub const Q: usize = 2;
    pub const PHI_D: usize = 3;
    pub const PHI_Q: usize = 4;
    pub const GAMMA_D: usize = 5;
    pub const GAMMA_Q: usize = 6;
    /// First state of the LC filter ([`super::filter`]).
    pub const FILTER: usize = 7;
    pub const I_GD: usize = 11;
    pub const I_GQ: usize = 12;
    /// The names, in order.
    pub const NAMES: [&str; 13] = [
        "delta", "P", "Q", "phi_d", "phi_q", "gamma_d", "gamma_q", "i_ld", "i_lq", "v_od", "v_oq",
        "i_gD", "i_gQ",
    ];
    /// The states the EMT-time-scale port model freezes: δ, P, Q.
    pub const SLOW: usize = 3;
}

/// A detailed grid-following inverter (Appendix `app: GFL_IBR`): PLL (eq. `PLL`), current
/// PI integrators, LC filter and coupling inductor.
pub mod gfl {
    pub const DELTA: usize = 0;
    pub const ETA: usize = 1;
    pub const GAMMA_D: usize = 2;
    pub const GAMMA_Q: usize = 3;
    /// First state of the LC filter ([`super::filter`]).
    pub const FILTER: usize = 4;
    pub const I_GD: usize = 8;
    pub const I_GQ: usize = 9;
    /// The names, in order.
    pub const NAMES: [&str; 10] = [
        "delta", "eta", "gamma_d", "gamma_q", "i_ld", "i_lq", "v_od", "v_oq", "i_gD", "i_gQ",
    ];
    /// The states the EMT-time-scale port model freezes: the PLL's δ and η.
    pub const SLOW: usize = 2;
}

/// A droop-only grid-forming inverter: its power angle and filtered powers.
pub mod droop {
    pub const DELTA: usize = 0;
    pub const P: usize = 1;
    pub const Q: usize = 2;
    /// The names, in order.
    pub const NAMES: [&str; 3] = ["delta", "P", "Q"];
}

/// The LC filter block of a detailed inverter, from its `FILTER` offset.
pub mod filter {
    pub const I_LD: usize = 0;
    pub const I_LQ: usize = 1;
    pub const V_OD: usize = 2;
    pub const V_OQ: usize = 3;
    /// Its size.
    pub const LEN: usize = 4;
}

/// An RL branch's current (a line, a coupling inductor, an R + L load), d-q.
pub mod branch {
    pub const D: usize = 0;
    pub const Q: usize = 1;
}

/// The three-phase circuit of an inverter in the EMT mode, after its controller states:
/// filter current, capacitor voltage and coupling-inductor current, phases a, b, c each.
pub mod abc {
    pub const I_L: usize = 0;
    pub const V_O: usize = 3;
    pub const I_G: usize = 6;
    /// Its size.
    pub const LEN: usize = 9;
}
