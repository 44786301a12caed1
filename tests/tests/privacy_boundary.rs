//! The privacy boundary, enforced in the build (`docs/architecture.md`).
//!
//! * The operator's side (`sei-design`, and what it shares: `sei-protocol`, `sei-cert`,
//!   `sei-io`) never reaches model code: not `sei-ibr` (the inverter equations), not
//!   `sei-numerics` (the model file and the H∞ norm), not `gain-cert`.
//! * The manufacturer's tool (`gain-cert`) never depends on the operator's crates
//!   (`sei-design`, `grid-sim`): what it reads from the operator is the protocol.
//!
//! The graph is read from `cargo metadata` (normal and build dependencies; dev-dependencies
//! of tests are not shipped and are not counted).

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

fn graph() -> BTreeMap<String, Vec<String>> {
    let o = Command::new(env!("CARGO"))
        .args(["metadata", "--format-version", "1", "--no-deps"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let members: BTreeSet<&str> = v["workspace_members"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|m| m.as_str())
        .collect();
    let mut g = BTreeMap::new();
    for p in v["packages"].as_array().unwrap() {
        if !members.contains(p["id"].as_str().unwrap()) {
            continue;
        }
        let deps = p["dependencies"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|d| d["kind"].as_str() != Some("dev"))
            .map(|d| d["name"].as_str().unwrap().to_string())
            .collect();
        g.insert(p["name"].as_str().unwrap().to_string(), deps);
    }
    g
}

/// Every workspace crate `from` reaches through normal dependencies.
fn reach(g: &BTreeMap<String, Vec<String>>, from: &str) -> BTreeSet<String> {
    let mut seen = BTreeSet::new();
    let mut stack = vec![from.to_string()];
    while let Some(c) = stack.pop() {
        for d in g.get(&c).into_iter().flatten() {
            if g.contains_key(d) && seen.insert(d.clone()) {
                stack.push(d.clone());
            }
        }
    }
    seen
}

/// The violations of the boundary rules in a dependency graph.
fn violations(g: &BTreeMap<String, Vec<String>>) -> Vec<String> {
    let mut bad = Vec::new();
    for operator in ["sei-design", "sei-protocol", "sei-cert", "sei-io"] {
        let r = reach(g, operator);
        for model in ["sei-ibr", "sei-numerics", "gain-cert"] {
            if r.contains(model) {
                bad.push(format!("{operator} reaches {model}"));
            }
        }
    }
    let r = reach(g, "gain-cert");
    for op in ["sei-design", "grid-sim"] {
        if r.contains(op) {
            bad.push(format!("gain-cert reaches {op}"));
        }
    }
    bad
}

#[test]
fn no_operator_crate_reaches_model_code_and_the_manufacturer_tool_not_the_operators() {
    let g = graph();
    for c in ["sei-design", "sei-protocol", "gain-cert", "grid-sim"] {
        assert!(g.contains_key(c), "{c} is a workspace member");
    }
    assert_eq!(violations(&g), Vec::<String>::new());
}

#[test]
fn the_check_fails_on_a_forbidden_edge() {
    // The same check on the real graph with one forbidden dependency added.
    for (from, to) in [
        ("sei-design", "sei-numerics"),
        ("sei-protocol", "sei-ibr"),
        ("gain-cert", "sei-design"),
    ] {
        let mut g = graph();
        g.get_mut(from).unwrap().push(to.into());
        assert!(!violations(&g).is_empty(), "{from} -> {to} is caught");
    }
}
