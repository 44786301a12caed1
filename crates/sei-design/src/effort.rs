//! SEI effort: how far the SEI's sources must move per unit deviation at the terminal.
//!
//! The control law, eq. `source_control_law`, maps the terminal deviations to the sources:
//!
//! $$\begin{bmatrix}\Delta v''\\ \Delta i''\end{bmatrix} =
//!   \begin{bmatrix}(1-\kappa) I & -\beta I\\ -\alpha I & 0\end{bmatrix}
//!   \begin{bmatrix}\Delta v\\ \Delta i\end{bmatrix}.$$
//!
//! Voltages and currents are made commensurable with the IBR's own impedance scale, the
//! certified gain γ (Ω): $\tilde v = v/\sqrt\gamma$, $\tilde i = i\sqrt\gamma$, so a unit
//! deviation of either kind carries the same power. The effort is the spectral norm of the
//! scaled law,
//!
//! $$e(\alpha,\beta,\kappa;\gamma) = \sigma_{\max}\begin{bmatrix}1-\kappa & -\beta/\gamma\\ -\alpha\gamma & 0\end{bmatrix},$$
//!
//! the largest source output (in the same scaled units) per unit of terminal deviation. It is
//! dimensionless, zero for a passive-through interface (κ = 1, α = β = 0), and near 1 when
//! the series source has to cancel the whole terminal voltage deviation (κ → 0).

/// The effort e(α, β, κ; γ).
pub fn effort(gamma: f64, alpha: f64, beta: f64, kappa: f64) -> f64 {
    let (a, b, c) = (1.0 - kappa, -beta / gamma, -alpha * gamma);
    // σ_max of [[a, b], [c, 0]] from the 2×2 Gram matrix.
    let g00 = a * a + c * c;
    let g11 = b * b;
    let g01 = a * b;
    (0.5 * (g00 + g11) + (0.25 * (g00 - g11) * (g00 - g11) + g01 * g01).sqrt()).sqrt()
}

#[cfg(test)]
mod tests {
    use super::effort;

    #[test]
    fn effort_is_the_spectral_norm() {
        assert_eq!(effort(2.0, 0.0, 0.0, 1.0), 0.0);
        // [[1, 0], [0, 0]] -> 1
        assert!((effort(3.0, 0.0, 0.0, 0.0) - 1.0).abs() < 1e-15);
        // [[0, -1], [0, 0]] -> 1
        assert!((effort(2.0, 0.0, 2.0, 1.0) - 1.0).abs() < 1e-15);
        // diag-free check against the Frobenius bound
        let e = effort(4.43, 0.00045, 1.67, 0.36);
        let fro =
            ((1.0f64 - 0.36).powi(2) + (1.67f64 / 4.43).powi(2) + (0.00045f64 * 4.43).powi(2))
                .sqrt();
        assert!(e <= fro && e >= fro / 2f64.sqrt());
    }
}
