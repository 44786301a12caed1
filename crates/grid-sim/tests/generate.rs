//! `grid-sim generate`: deterministic synthetic networks that every other command reads,
//! and the seed's claim on them: with an SEI at every inverter, every topology stage is
//! stable; without, the same network is not.

mod common;

use common::generated as load;
use grid_sim::generate::{scenario, SeiChoice, Spec, Topology};

#[test]
fn same_seed_same_network_other_seed_other_network() {
    let a = Spec::new(30, 3);
    assert_eq!(scenario(&a).unwrap(), scenario(&a).unwrap());
    let b = Spec {
        seed: 2,
        ..a.clone()
    };
    assert_ne!(
        scenario(&a).unwrap()["lines"],
        scenario(&b).unwrap()["lines"]
    );
}

#[test]
fn counts_of_a_meshed_network() {
    let s = Spec {
        topology: Topology::Meshed,
        ..Spec::new(30, 3)
    };
    let sc = scenario(&s).unwrap();
    // Three trees of 10 buses (27 lines), ⌈10/5⌉ = 2 chords each, 2 ties.
    assert_eq!(sc["lines"].as_array().unwrap().len(), 27 + 6 + 2);
    assert_eq!(sc["events"].as_array().unwrap().len(), 2);
    let weak = sc["ibrs"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|i| i.get("overrides").is_some())
        .count();
    assert_eq!(weak, 7); // every 4th of 30
    for l in sc["lines"].as_array().unwrap() {
        let (r, x) = (
            l["r"].as_f64().unwrap(),
            l["l"].as_f64().unwrap() * 100.0 * std::f64::consts::PI,
        );
        if !l["name"].as_str().unwrap().starts_with("tie") {
            assert!(
                (0.1..=0.4).contains(&r) && (0.4..=1.8).contains(&(x / r)),
                "{l}"
            );
        }
    }
}

#[test]
fn seis_make_every_stage_stable_and_their_absence_does_not() {
    let dir = tempfile::tempdir().unwrap();
    let with = load(
        &Spec {
            sei: SeiChoice::All,
            ..Spec::new(20, 2)
        },
        dir.path(),
    );
    assert_eq!(with.nstates(), 20 * 13 + 2 * 19);
    for t in [0.0, 0.5] {
        let a = grid_sim::analysis::analyse(&with, t).unwrap();
        assert!(a.stable, "t = {t}: max Re {}", a.max_real_eig);
    }
    assert_eq!(
        grid_sim::analysis::analyse(&with, 0.0)
            .unwrap()
            .islands
            .len(),
        2
    );
    assert_eq!(
        grid_sim::analysis::analyse(&with, 0.5)
            .unwrap()
            .islands
            .len(),
        1
    );
    let without = load(&Spec::new(20, 2), dir.path());
    // Seed 1's network without SEIs: a mode grows at about 15.6 /s once tied.
    let a = grid_sim::analysis::analyse(&without, 0.5).unwrap();
    assert!(!a.stable && a.max_real_eig > 10.0, "{}", a.max_real_eig);
}

#[test]
fn mixed_inverters_and_loads_with_seis_are_stable() {
    let dir = tempfile::tempdir().unwrap();
    let s = Spec {
        topology: Topology::Meshed,
        gfl_every: 5,
        rl_every: 3,
        cpl_every: 7,
        sei: SeiChoice::All,
        seed: 7,
        ..Spec::new(30, 3)
    };
    let sys = load(&s, dir.path());
    for t in [0.0, 0.5] {
        let a = grid_sim::analysis::analyse(&sys, t).unwrap();
        assert!(a.stable, "t = {t}: max Re {}", a.max_real_eig);
    }
}

#[test]
fn bad_specs_are_usage_errors() {
    for s in [
        Spec::new(0, 1),
        Spec::new(5, 6),
        Spec::new(10_001, 1),
        Spec {
            gfl_every: 1,
            ..Spec::new(4, 1)
        },
        Spec {
            tie_at: 2.0,
            ..Spec::new(4, 2)
        },
        Spec {
            sigma: -1.0,
            sei: SeiChoice::All,
            ..Spec::new(4, 2)
        },
    ] {
        let e = scenario(&s).unwrap_err();
        assert_eq!(e.exit(), sei_io::Exit::Usage, "{e}");
    }
}

#[test]
fn cli_writes_three_files_and_never_replaces_them() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("g");
    let run = |extra: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_grid-sim"))
            .args(["generate", "--ibrs", "6", "--microgrids", "2", "--out"])
            .arg(&out)
            .args(extra)
            .output()
            .unwrap()
    };
    assert!(run(&[]).status.success());
    let first = std::fs::read(out.join("scenario.json")).unwrap();
    assert!(out.join("gfm.json").is_file() && out.join("gfl.json").is_file());
    let again = run(&["--seed", "5"]);
    assert_eq!(again.status.code(), Some(5));
    assert_eq!(std::fs::read(out.join("scenario.json")).unwrap(), first);
    assert!(run(&["--seed", "5", "--force"]).status.success());
    assert_ne!(std::fs::read(out.join("scenario.json")).unwrap(), first);
    let bad = dir.path().join("bad");
    assert_eq!(
        std::process::Command::new(env!("CARGO_BIN_EXE_grid-sim"))
            .args(["generate", "--ibrs", "0", "--out"])
            .arg(&bad)
            .output()
            .unwrap()
            .status
            .code(),
        Some(2)
    );
    assert!(!bad.exists());
}
