//! Seeded sensor noise for the SEI's measurements.
//!
//! Each phase of each sensor carries white Gaussian noise of standard deviation
//! σ = RMS·10^(−SNR/20), RMS = |x̂|/√2 the steady-state RMS of the measured phase quantity
//! (x̂ the d-q reference, amplitude-invariant). Through the amplitude-invariant Park
//! transform that is σ·√(2/3) on each d-q component. Samples are drawn at `rate_hz` from a
//! ChaCha8 generator seeded by `seed` (the same seed gives the same run on every machine)
//! and linearly interpolated, so the integrator sees a continuous signal.
//!
//! The SEI law uses Δv = v + n_v − v̂: the noise enters as a time-varying shift of the
//! references, which is how the simulator applies it.

use crate::model::{Noise, SeiRef, System};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

/// Pre-drawn noise of one SEI: four d-q channels (v_d, v_q, i_d, i_q).
#[derive(Clone, Debug)]
pub struct NoiseTable {
    rate: f64,
    samples: Vec<[f64; 4]>,
}

impl NoiseTable {
    /// Draws the noise for [0, t_end] given the SEI's references (which set the signal level).
    pub fn new(n: &Noise, r: &SeiRef, t_end: f64) -> Self {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(n.seed);
        let ratio = 10f64.powf(-n.snr_db / 20.0) * (2.0f64 / 3.0).sqrt() / 2f64.sqrt();
        let sv = r.v_hat[0].hypot(r.v_hat[1]) * ratio;
        let si = r.i_hat[0].hypot(r.i_hat[1]) * ratio;
        let count = (t_end * n.rate_hz).ceil() as usize + 2;
        let samples = (0..count)
            .map(|_| {
                let z: [f64; 4] = std::array::from_fn(|_| StandardNormal.sample(&mut rng));
                [z[0] * sv, z[1] * sv, z[2] * si, z[3] * si]
            })
            .collect();
        Self {
            rate: n.rate_hz,
            samples,
        }
    }

    /// The noise at time t (linear interpolation; held at the ends).
    pub fn at(&self, t: f64) -> [f64; 4] {
        let u = (t.max(0.0)) * self.rate;
        let k = (u.floor() as usize).min(self.samples.len().saturating_sub(2));
        let f = (u - k as f64).clamp(0.0, 1.0);
        let (a, b) = (self.samples[k], self.samples[k + 1]);
        std::array::from_fn(|j| a[j] + f * (b[j] - a[j]))
    }

    /// The references the SEI law effectively uses at t: v̂ − n_v, î − n_i.
    pub fn shifted(&self, r: &SeiRef, t: f64) -> SeiRef {
        let n = self.at(t);
        SeiRef {
            v_hat: [r.v_hat[0] - n[0], r.v_hat[1] - n[1]],
            i_hat: [r.i_hat[0] - n[2], r.i_hat[1] - n[3]],
        }
    }
}

/// The sensor noise of every SEI of a system, drawn once per SEI from its seed (at the
/// references of the last stage, which set the signal level). Both the d-q and the EMT
/// mode apply it through [`SensorNoise::at`].
#[derive(Clone, Debug)]
pub struct SensorNoise(Vec<Option<NoiseTable>>);

impl SensorNoise {
    pub fn of(sys: &System) -> crate::Result<Self> {
        if !sys
            .ibrs
            .iter()
            .any(|i| i.sei.as_ref().is_some_and(|z| z.noise.is_some()))
        {
            return Ok(Self(vec![None; sys.ibrs.len()]));
        }
        if let Some((k, _)) = sys.ibrs.iter().enumerate().find(|(_, i)| {
            i.model.is_co_simulated_only() && i.sei.as_ref().is_some_and(|z| z.noise.is_some())
        }) {
            return Err(crate::Error::Input(format!(
                "ibrs[{k}].sei.noise: sensor noise takes its level from the d-q equilibrium's SEI references, which an inverter whose FMU has no d-q model (three-phase, or co-simulation only) does not have"
            )));
        }
        let refs_end = crate::analysis::sei_refs(sys, sys.t_end)?;
        Ok(Self(
            sys.ibrs
                .iter()
                .zip(refs_end)
                .map(|(ibr, r)| match (&ibr.sei, r) {
                    (Some(z), Some(r)) => {
                        z.noise.as_ref().map(|n| NoiseTable::new(n, &r, sys.t_end))
                    }
                    _ => None,
                })
                .collect(),
        ))
    }

    /// IBR `k`'s SEI references `r` as its noisy sensors see them at time t.
    pub fn at(&self, k: usize, r: Option<SeiRef>, t: f64) -> Option<SeiRef> {
        match (r, &self.0[k]) {
            (Some(r), Some(tab)) => Some(tab.shifted(&r, t)),
            (r, _) => r,
        }
    }
}
