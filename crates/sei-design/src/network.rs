//! The network passivity index of Theorem 1 (`thm:network`).
//!
//! The Kron-reduced network has the IBR terminal nodes 1…N and the neutral 0. Its RL branches
//! (set E₂: lines, and loads to the neutral) give the reduced incidence matrix
//! $C' = [C_0\;\; -I_N]$ of eq. `Cp`, $c'_{n,m} = +1$ if branch m leaves node n, −1 if it enters
//! it. With $C = \operatorname{diag}(C_0, C_0)$ (eq. `systme_H`), the network
//! $\Delta v_{oDQ} \to \Delta i_{sDQ}$ is OFP with index
//!
//! $$\frac{\lambda_{R\min}}{\lambda_{C\max}}, \qquad \lambda_{R\min} = \min_m r_m,\quad
//!   \lambda_{C\max} = \lambda_{\max}(C^\top C) = \sigma_{\max}(C_0)^2,$$
//!
//! provided $C^\top C$ has a positive eigenvalue.
//!
//! File (`specs/formats/network.md`):
//! `{"nodes": ["IBR1", "IBR2"], "branches": [{"name": "tie", "from": "IBR1", "to": "IBR2", "r": 0.23, "l": 3.18e-4}, ...]}`;
//! `"ground"` is the neutral.

use sei_io::json::JsonError;
use serde::{Deserialize, Serialize};

/// Name of the neutral node.
pub const GROUND: &str = "ground";

/// An RL branch.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Branch {
    /// Optional label.
    #[serde(default)]
    pub name: Option<String>,
    /// Start node (the reference direction points away from it).
    pub from: String,
    /// End node.
    pub to: String,
    /// Resistance r_m (Ω).
    pub r: f64,
    /// Inductance L_m (H).
    pub l: f64,
}

/// A network description.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Network {
    /// IBR terminal nodes (not `ground`).
    pub nodes: Vec<String>,
    /// RL branches between nodes or to `ground`.
    pub branches: Vec<Branch>,
}

/// Theorem 1's quantities.
#[derive(Clone, Debug, Serialize)]
pub struct NetworkIndex {
    /// λ_Rmin / λ_Cmax.
    pub passivity_index: f64,
    /// Smallest branch resistance.
    pub lambda_r_min: f64,
    /// Largest eigenvalue of CᵀC.
    pub lambda_c_max: f64,
    /// The branch with the smallest resistance.
    pub limiting_branch: String,
    /// Numbers of nodes and branches.
    pub nodes: usize,
    pub branches: usize,
}

/// Parses and validates a network; errors name the field.
pub fn parse(text: &str) -> Result<Network, JsonError> {
    let n: Network = sei_io::json::parse(text)?;
    let mut seen = std::collections::BTreeSet::new();
    for (i, name) in n.nodes.iter().enumerate() {
        if name == GROUND {
            return Err(JsonError::field(
                format!("nodes[{i}]"),
                format!("\"{GROUND}\" is the neutral and is not listed as a node"),
            ));
        }
        if !seen.insert(name.as_str()) {
            return Err(JsonError::field(
                format!("nodes[{i}]"),
                format!("duplicate node \"{name}\""),
            ));
        }
    }
    for (i, b) in n.branches.iter().enumerate() {
        for (field, node) in [("from", &b.from), ("to", &b.to)] {
            if node != GROUND && !seen.contains(node.as_str()) {
                return Err(JsonError::field(
                    format!("branches[{i}].{field}"),
                    format!("node \"{node}\" does not exist"),
                ));
            }
        }
        if b.from == b.to {
            return Err(JsonError::field(
                format!("branches[{i}]"),
                "from and to are the same node",
            ));
        }
        if !(b.r.is_finite() && b.r > 0.0) {
            return Err(JsonError::field(
                format!("branches[{i}].r"),
                format!(
                    "must be a finite positive resistance (Theorem 1 needs R ≻ 0), got {}",
                    b.r
                ),
            ));
        }
        if !(b.l.is_finite() && b.l > 0.0) {
            return Err(JsonError::field(
                format!("branches[{i}].l"),
                format!("must be a finite positive inductance, got {}", b.l),
            ));
        }
    }
    Ok(n)
}

/// Theorem 1's index.
pub fn passivity_index(net: &Network) -> Result<NetworkIndex, JsonError> {
    let nn = net.nodes.len();
    let mb = net.branches.len();
    let idx = |name: &str| net.nodes.iter().position(|x| x == name);
    let c0 = faer::Mat::<f64>::from_fn(nn, mb, |n, m| {
        let b = &net.branches[m];
        if idx(&b.from) == Some(n) {
            1.0
        } else if idx(&b.to) == Some(n) {
            -1.0
        } else {
            0.0
        }
    });
    let lambda_c_max = if nn == 0 || mb == 0 {
        0.0
    } else {
        let s = c0.singular_values().map_err(|_| {
            JsonError::field("branches", "SVD of the incidence matrix did not converge")
        })?;
        s.first().copied().unwrap_or(0.0).powi(2)
    };
    if !(lambda_c_max > 0.0) {
        return Err(JsonError::field(
            "branches",
            "CᵀC has no positive eigenvalue (no branch touches an IBR node), \
             so Theorem 1 gives no index",
        ));
    }
    let (k, b) = net
        .branches
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.r.total_cmp(&y.1.r))
        .ok_or_else(|| JsonError::field("branches", "empty"))?;
    Ok(NetworkIndex {
        passivity_index: b.r / lambda_c_max,
        lambda_r_min: b.r,
        lambda_c_max,
        limiting_branch: b.name.clone().unwrap_or_else(|| format!("branches[{k}]")),
        nodes: nn,
        branches: mb,
    })
}
