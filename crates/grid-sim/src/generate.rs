//! Synthetic networked microgrids (`grid-sim generate`): N inverters in K microgrids that
//! tie together during the run, seeded and deterministic, as scenario files that every
//! other command reads.
//!
//! ## What is drawn
//! Microgrid k holds inverters ⌊kN/K⌋ … ⌊(k+1)N/K⌋ − 1, one per bus. Its buses form a
//! random recursive tree (bus i of a microgrid connects to a uniformly drawn earlier bus);
//! `meshed` adds ⌈n/5⌉ chords between distinct unconnected buses of the microgrid. Each line
//! draws r uniformly in [`LINE_R`] Ω and X/R in [`LINE_XR`] at ω₀: the interval spans the
//! seed's two line types (0.23 Ω with X/R 0.43, 0.35 Ω with X/R 1.66, `specs/scenarios/ten-ibr.json`).
//! Loads: every bus a resistive load drawn in [`LOAD_R`] Ω (the seed's 20 and 25 Ω); with
//! `--rl-every M` every M-th bus an R + L load instead (power factor drawn in [0.85, 0.95],
//! with the 1000 Ω neutral resistor an R + L bus needs); with `--cpl-every M` every M-th bus
//! a constant-power load drawn in [`CPL_P`] W instead. Inverters: the seed's Pogaku GFM,
//! every `--weak-every`-th with K_iv = 78 (the seed's weakly damped variant), every
//! `--gfl-every`-th the seed's GFL (never the first of a microgrid, which must form its
//! voltage). Microgrid k is tied to microgrid k + 1 by the seed's tie line (0.23 Ω,
//! 0.318 mH) between their first buses, open at t = 0 and closed at `--tie-at`.
//!
//! ## SEIs
//! With `--sei all` (or `weak`), each such inverter gets an SEI designed by `sei-design`'s
//! algorithm for `--sigma` (objective `paper`, margin 5 %) from the γ that `gain-cert`
//! would certify for its parameters (the H∞ upper bound × (1 + 10⁻⁶)); the gains are written
//! inline. A synthetic network has no certificates: in a real one the γ comes from them.

use crate::layout;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};

/// The seed's grid-forming inverter (written into the output as `gfm.json`).
pub const GFM_PARAMS: &str = include_str!("../../../specs/ibr/gfm-pogaku.json");
/// The seed's grid-following inverter (`gfl.json`).
pub const GFL_PARAMS: &str = include_str!("../../../specs/ibr/gfl-paper.json");

/// Line resistance range (Ω).
pub const LINE_R: (f64, f64) = (0.1, 0.4);
/// Line X/R range at ω₀.
pub const LINE_XR: (f64, f64) = (0.4, 1.8);
/// Resistive load range (Ω per phase).
pub const LOAD_R: (f64, f64) = (20.0, 25.0);
/// Constant-power load range (W).
pub const CPL_P: (f64, f64) = (1000.0, 3000.0);
/// Defaults of `grid-sim generate`.
pub const DEFAULT_SEED: u64 = 1;
pub const DEFAULT_WEAK_EVERY: usize = 4;
pub const DEFAULT_SIGMA: f64 = 0.3;
pub const DEFAULT_TIE_AT: f64 = 0.4;
pub const DEFAULT_T_END: f64 = 1.0;

/// Most inverters a generated network may have (about 13 states each).
pub const MAX_IBRS: usize = 10_000;

/// Which inverters get an SEI.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SeiChoice {
    None,
    /// The K_iv = 78 inverters only.
    Weak,
    All,
}

/// Radial (trees) or meshed microgrids.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Topology {
    Radial,
    Meshed,
}

/// What to generate: the options of `grid-sim generate` (its `--help` is these comments).
#[derive(Clone, Debug, clap::Args)]
pub struct Spec {
    /// Number of inverters N (one per bus), at most 10 000.
    #[arg(long)]
    pub ibrs: usize,
    /// Number of microgrids K; microgrid k is tied to k + 1 at --tie-at.
    #[arg(long, default_value_t = 1)]
    pub microgrids: usize,
    /// Radial microgrids (random trees) or meshed (trees plus ⌈n/5⌉ chords).
    #[arg(long, value_enum, default_value_t = Topology::Radial)]
    pub topology: Topology,
    /// Seed of the ChaCha8 generator.
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
    /// Every n-th inverter is the weakly damped GFM (K_iv = 78); 0: none.
    #[arg(long, default_value_t = DEFAULT_WEAK_EVERY)]
    pub weak_every: usize,
    /// Every n-th inverter is grid-following (never a microgrid's first); 0: none.
    #[arg(long, default_value_t = 0)]
    pub gfl_every: usize,
    /// Every n-th bus has an R + L load; 0: none.
    #[arg(long, default_value_t = 0)]
    pub rl_every: usize,
    /// Every n-th bus has a constant-power load; 0: none.
    #[arg(long, default_value_t = 0)]
    pub cpl_every: usize,
    /// Which inverters get an SEI designed for --sigma.
    #[arg(long, value_enum, default_value_t = SeiChoice::None)]
    pub sei: SeiChoice,
    /// Target OFP index of the SEI designs (S).
    #[arg(long, default_value_t = DEFAULT_SIGMA)]
    pub sigma: f64,
    /// When the ties between microgrids close (s).
    #[arg(long, default_value_t = DEFAULT_TIE_AT)]
    pub tie_at: f64,
    /// Simulated time (s).
    #[arg(long, default_value_t = DEFAULT_T_END)]
    pub t_end: f64,
}

impl Spec {
    /// The defaults of `grid-sim generate` (the `Default*` constants, which its command
    /// line shares) for `ibrs` inverters in `microgrids`.
    pub fn new(ibrs: usize, microgrids: usize) -> Spec {
        Spec {
            ibrs,
            microgrids,
            topology: Topology::Radial,
            seed: DEFAULT_SEED,
            weak_every: DEFAULT_WEAK_EVERY,
            gfl_every: 0,
            rl_every: 0,
            cpl_every: 0,
            sei: SeiChoice::None,
            sigma: DEFAULT_SIGMA,
            tie_at: DEFAULT_TIE_AT,
            t_end: DEFAULT_T_END,
        }
    }

    fn check(&self) -> crate::Result<()> {
        let usage = |m: String| Err(crate::Error::Usage(m));
        if !(1..=MAX_IBRS).contains(&self.ibrs) {
            return usage(format!("--ibrs: {} is not in 1..={MAX_IBRS}", self.ibrs));
        }
        if !(1..=self.ibrs).contains(&self.microgrids) {
            return usage(format!(
                "--microgrids: {} is not in 1..=--ibrs ({})",
                self.microgrids, self.ibrs
            ));
        }
        if self.gfl_every == 1 {
            return usage("--gfl-every: 1 would leave no grid-forming inverter".into());
        }
        if !(self.sigma.is_finite() && self.sigma > 0.0) {
            return usage(format!(
                "--sigma: {} is not a positive OFP index",
                self.sigma
            ));
        }
        if !(self.t_end.is_finite() && self.t_end > 0.0) {
            return usage(format!("--t-end: {} is not a positive time", self.t_end));
        }
        if !(self.tie_at.is_finite() && self.tie_at >= 0.0 && self.tie_at <= self.t_end) {
            return usage(format!("--tie-at: {} is not in [0, --t-end]", self.tie_at));
        }
        Ok(())
    }
}

/// The kind of inverter `n` (global index) at position `i` of its microgrid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Gfm,
    Weak,
    Gfl,
}

fn every(n: usize, k: usize) -> bool {
    n > 0 && (k + 1) % n == 0
}

fn kind(s: &Spec, n: usize, i: usize) -> Kind {
    if i > 0 && every(s.gfl_every, n) {
        Kind::Gfl
    } else if every(s.weak_every, n) {
        Kind::Weak
    } else {
        Kind::Gfm
    }
}

/// SEI gains (α, β, κ) for a parameter set, as `gain-cert` + `sei-design` would make them.
fn sei_for(params: &str, overrides: Option<(&str, f64)>, sigma: f64) -> crate::Result<Value> {
    let mut v =
        sei_io::json::value(params).map_err(|e| crate::Error::Computation(e.to_string()))?;
    if let (Some((k, x)), Some(o)) = (overrides, v.as_object_mut()) {
        o.insert(k.into(), x.into());
    }
    let p = sei_ibr::ibr_from_value(v).map_err(|e| crate::Error::Computation(e.to_string()))?;
    let sys = sei_ibr::linear_model(&p).map_err(|e| crate::Error::Computation(e.to_string()))?;
    let h = sei_numerics::hinf_norm(&sys, &Default::default())
        .map_err(|e| crate::Error::Computation(format!("gamma: {e}")))?;
    let gamma = h.gamma_upper * (1.0 + 1e-6);
    let d = sei_design::design::design(
        gamma,
        sigma,
        sei_design::design_file::Objective::Paper,
        sei_design::design::DEFAULT_MARGIN,
    )
    .map_err(|e| crate::Error::Usage(format!("--sigma: {e}")))?;
    Ok(json!({"alpha": d.alpha, "beta": d.beta, "kappa": d.kappa}))
}

/// A uniform draw in `r`.
fn draw(rng: &mut ChaCha8Rng, r: (f64, f64)) -> f64 {
    r.0 + (r.1 - r.0) * rng.random::<f64>()
}

/// The scenario file's JSON for `s`; the parameter files it names are `gfm.json` and
/// `gfl.json` beside it ([`GFM_PARAMS`], [`GFL_PARAMS`]).
pub fn scenario(s: &Spec) -> crate::Result<Value> {
    s.check()?;
    let omega_0 = 2.0 * std::f64::consts::PI * 50.0;
    let mut rng = ChaCha8Rng::seed_from_u64(s.seed);
    let seis = match s.sei {
        SeiChoice::None => (None, None),
        SeiChoice::Weak => (
            None,
            Some(sei_for(GFM_PARAMS, Some(("kiv", 78.0)), s.sigma)?),
        ),
        SeiChoice::All => (
            Some(sei_for(GFM_PARAMS, None, s.sigma)?),
            Some(sei_for(GFM_PARAMS, Some(("kiv", 78.0)), s.sigma)?),
        ),
    };
    let gfl_sei = match s.sei {
        SeiChoice::All => Some(sei_for(GFL_PARAMS, None, s.sigma)?),
        _ => None,
    };
    let (mut buses, mut ibrs, mut lines, mut events) = (vec![], vec![], vec![], vec![]);
    let line = |from: usize, to: usize, rng: &mut ChaCha8Rng, lines: &mut Vec<Value>| {
        let r = draw(rng, LINE_R);
        let xr = draw(rng, LINE_XR);
        lines.push(json!({
            "name": format!("{}-{}", from + 1, to + 1),
            "from": (from + 1).to_string(),
            "to": (to + 1).to_string(),
            "r": r,
            "l": r * xr / omega_0,
        }));
    };
    let mut firsts = Vec::new();
    for k in 0..s.microgrids {
        let (a, b) = (k * s.ibrs / s.microgrids, (k + 1) * s.ibrs / s.microgrids);
        firsts.push(a);
        let mut edges = std::collections::BTreeSet::new();
        for n in a..b {
            let i = n - a;
            let load = if every(s.cpl_every, n) {
                json!({"p": draw(&mut rng, CPL_P)})
            } else if every(s.rl_every, n) {
                let r = draw(&mut rng, LOAD_R);
                let pf: f64 = draw(&mut rng, (0.85, 0.95));
                json!({"r": r, "l": r * (1.0 / (pf * pf) - 1.0).sqrt() / omega_0})
            } else {
                json!({"r": draw(&mut rng, LOAD_R)})
            };
            let mut bus = json!({"name": (n + 1).to_string(), "load": load});
            if every(s.rl_every, n) && !every(s.cpl_every, n) {
                bus["r_n"] = json!(1000.0);
            }
            buses.push(bus);
            let kd = kind(s, n, i);
            let mut ibr = json!({
                "name": format!("IBR{}", n + 1),
                "params": if kd == Kind::Gfl { "gfl.json" } else { "gfm.json" },
                "bus": (n + 1).to_string(),
            });
            if kd == Kind::Weak {
                ibr["overrides"] = json!({"kiv": 78.0});
            }
            let sei = match kd {
                Kind::Gfm => &seis.0,
                Kind::Weak => &seis.1,
                Kind::Gfl => &gfl_sei,
            };
            if let Some(z) = sei {
                ibr["sei"] = z.clone();
            }
            ibrs.push(ibr);
            if i > 0 {
                let j = a + rng.random_range(0..i);
                edges.insert((j, n));
                line(j, n, &mut rng, &mut lines);
            }
        }
        if s.topology == Topology::Meshed && b - a >= 3 {
            let n = b - a;
            let chords = n.div_ceil(5);
            let mut made = 0;
            // Bounded: a microgrid of n ≥ 3 buses has room for at least one chord.
            for _ in 0..100 * chords {
                if made == chords {
                    break;
                }
                let (x, y) = (a + rng.random_range(0..n), a + rng.random_range(0..n));
                let e = (x.min(y), x.max(y));
                if x != y && edges.insert(e) {
                    line(e.0, e.1, &mut rng, &mut lines);
                    made += 1;
                }
            }
        }
    }
    for w in firsts.windows(2) {
        let name = format!("tie {}-{}", w[0] + 1, w[1] + 1);
        lines.push(json!({
            "name": name,
            "from": (w[0] + 1).to_string(),
            "to": (w[1] + 1).to_string(),
            "r": 0.23,
            "l": 0.1 / omega_0,
            "closed": false,
        }));
        events.push(json!({"t": s.tie_at, "close": name}));
    }
    let states = ibrs.len() * layout::gfm::NAMES.len() + 2 * lines.len();
    Ok(json!({
        "name": format!("generated-{}x{}-{}", s.ibrs, s.microgrids, s.seed),
        "description": format!(
            "grid-sim generate --ibrs {} --microgrids {} --topology {:?} --seed {} --weak-every {} --gfl-every {} --rl-every {} --cpl-every {} --sei {:?} --sigma {} --tie-at {} --t-end {} (about {} states)",
            s.ibrs, s.microgrids, s.topology, s.seed, s.weak_every, s.gfl_every, s.rl_every,
            s.cpl_every, s.sei, s.sigma, s.tie_at, s.t_end, states
        ).to_lowercase(),
        "omega_0": omega_0,
        "buses": buses,
        "ibrs": ibrs,
        "lines": lines,
        "events": events,
        "simulation": {"t_end": s.t_end},
    }))
}
