//! `grid-sim sweep`: the members a family draws, the eigenvalue-only verdict against the
//! full analysis, shards that merge to the whole, the worst member as a file that reruns,
//! and Theorem 1 at scale (every member stable with an SEI on every inverter).

mod common;

use grid_sim::sweep::{merge, owned, run, Family};
use std::path::Path;

fn none() {}

/// The verdict's largest real part equals `analyse`'s. The tolerance 1e-5 relative: the
/// Jacobians of identical inverters have eigenvalue clusters, whose computed values move
/// by a few 1e-6 relative when the eigenvalues are taken per island block rather than of
/// the whole matrix (measured: 2.4e-6 at worst on the cases below).
#[test]
fn the_verdict_is_the_analysis_max_real_part() {
    for name in [
        "two-ibr",
        "two-ibr-sei",
        "two-ibr-cpl-sei",
        "gfm-gfl",
        "ten-ibr",
        "ten-ibr-sei5",
    ] {
        let sys = common::load(name);
        for t in sys.stage_times() {
            let a = grid_sim::analysis::analyse(&sys, t).unwrap();
            let v = grid_sim::analysis::verdict(&sys, t).unwrap();
            let tol = 1e-5 * a.max_real_eig.abs().max(1.0);
            assert!(
                (a.max_real_eig - v.max_real_eig).abs() < tol,
                "{name} at {t}: analyse {} verdict {}",
                a.max_real_eig,
                v.max_real_eig
            );
            let refs = a.eigenvalues.iter().filter(|m| m.angle_reference).count();
            assert_eq!(v.angle_references, refs, "{name} at {t}");
        }
        // And the sweep's per-stage verdicts are these.
        let stages = grid_sim::sweep::stage_verdicts(&sys).unwrap();
        for (t, v) in stages {
            let w = grid_sim::analysis::verdict(&sys, t).unwrap();
            assert_eq!(v.max_real_eig, w.max_real_eig, "{name} at {t}");
        }
    }
}

fn buses_of(v: &serde_json::Value, line: &str) -> (String, String) {
    let l = v["lines"]
        .as_array()
        .unwrap()
        .iter()
        .find(|l| l["name"] == line)
        .unwrap();
    (
        l["from"].as_str().unwrap().into(),
        l["to"].as_str().unwrap().into(),
    )
}

#[test]
fn members_are_seeded_rewired_and_keep_the_microgrids() {
    let path = common::scenario("ten-ibr-sei5");
    let f = Family::load(&path).unwrap();
    let m3 = f.member(1, 3).unwrap();
    assert_eq!(m3, f.member(1, 3).unwrap(), "deterministic");
    assert_ne!(m3, f.member(1, 4).unwrap());
    assert_ne!(m3, f.member(2, 3).unwrap());
    let mg1 = ["1", "2", "3", "4"];
    let mg3 = ["6", "7", "8", "9", "10"];
    let mut orders = std::collections::BTreeSet::new();
    for i in 0..40 {
        let v = f.member(1, i).unwrap();
        // Every member builds, and at t = 0 it has the base's three microgrids.
        let text = serde_json::to_string(&v).unwrap();
        let sc = grid_sim::scenario::parse(&text).unwrap();
        let sys = grid_sim::model::System::build(&sc, Path::new("/")).unwrap();
        let isl = sys.islands(&sys.topology_at(0.0));
        let names = |b: &Vec<usize>| {
            let mut n: Vec<String> = b.iter().map(|&k| sys.buses[k].name.clone()).collect();
            n.sort();
            n
        };
        let mut got: Vec<Vec<String>> = isl.iter().map(names).collect();
        got.sort();
        let mut want: Vec<Vec<String>> = [&mg1[..], &["5"], &mg3[..]]
            .iter()
            .map(|m| {
                let mut m: Vec<String> = m.iter().map(|s| s.to_string()).collect();
                m.sort();
                m
            })
            .collect();
        want.sort();
        assert_eq!(got, want, "member {i}");
        // Each tie still joins the same two microgrids.
        let (a, b) = buses_of(&v, "tie 4-5");
        assert!(mg1.contains(&a.as_str()) && b == "5", "member {i}: {a}-{b}");
        let (a, b) = buses_of(&v, "tie 1-6");
        assert!(mg1.contains(&a.as_str()) && mg3.contains(&b.as_str()));
        // Line parameters drawn in the documented ranges.
        for l in v["lines"].as_array().unwrap() {
            if !l["name"].as_str().unwrap().starts_with("tie") {
                let r = l["r"].as_f64().unwrap();
                let (lo, hi) = grid_sim::generate::LINE_R;
                assert!((lo..hi).contains(&r));
            }
        }
        let order: Vec<String> = v["events"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["close"].as_str().unwrap().to_string())
            .collect();
        orders.insert(order);
    }
    assert_eq!(
        orders.len(),
        6,
        "all 3! switching sequences drawn in 40 members"
    );
}

#[test]
fn shards_merge_to_the_whole_sweep() {
    let path = common::scenario("ten-ibr-sei5");
    let f = Family::load(&path).unwrap();
    let whole = run(&f, "base", 7, 11, None, &none).unwrap();
    assert_eq!(whole.results.len(), 11);
    let n = 3;
    let shards: Vec<_> = (1..=n)
        .map(|k| {
            let p = grid_sim::partition::Partition::parse(&format!("{k}/{n}")).unwrap();
            assert_eq!(
                owned(11, Some(p)),
                (0..11).filter(|i| i % n == k - 1).collect::<Vec<_>>()
            );
            run(&f, "base", 7, 11, Some(p), &none).unwrap()
        })
        .collect();
    let names: Vec<String> = (1..=n).map(|k| format!("shard{k}")).collect();
    let merged = merge(&shards, &names).unwrap();
    assert_eq!(merged, whole);
    // Missing, duplicated or altered shards are refused.
    assert!(merge(&shards[..2], &names[..2]).is_err());
    let dup = vec![shards[0].clone(), shards[0].clone(), shards[2].clone()];
    assert!(merge(&dup, &names).is_err());
    let mut altered = shards.clone();
    altered[1].summary.without_seis.stable += 1;
    assert!(merge(&altered, &names).is_err());
    let mut other = shards.clone();
    other[2].seed = 8;
    assert!(merge(&other, &names).is_err());
    // A crafted size is refused when the report is read, before anything is sized by it.
    let mut huge = serde_json::to_value(&shards[0]).unwrap();
    huge["members"] = serde_json::json!(u64::MAX);
    let e = grid_sim::sweep::parse_report(&huge.to_string()).unwrap_err();
    assert!(e.to_string().contains("members"), "{e}");
    // With the one SEI at IBR 5 every member is stable; without it none is (the base
    // ten-IBR system is unstable after its ties: docs/reproduction.md).
    let w = whole.summary.with_seis.as_ref().unwrap();
    assert_eq!((w.stable, w.unstable, w.failed), (11, 0, 0));
    assert_eq!(whole.summary.without_seis.unstable, 11);
}

/// Theorem 1 at scale: with an SEI meeting Lemma 2 at every inverter (and passive lines and
/// loads) every topology is stable; without them most are not.
#[test]
fn every_member_is_stable_with_an_sei_at_every_inverter() {
    let dir = tempfile::tempdir().unwrap();
    let spec = grid_sim::generate::Spec {
        sei: grid_sim::generate::SeiChoice::All,
        ..grid_sim::generate::Spec::new(12, 3)
    };
    common::generated(&spec, dir.path());
    let f = Family::load(&dir.path().join("scenario.json")).unwrap();
    let r = run(&f, "generated", 1, 24, None, &none).unwrap();
    let w = r.summary.with_seis.as_ref().unwrap();
    assert_eq!((w.stable, w.failed), (24, 0), "{:?}", r.summary);
    assert!(w.worst_max_real_eig.unwrap() < -0.5);
    assert!(
        r.summary.without_seis.unstable > 12,
        "{:?}",
        r.summary.without_seis
    );
}

#[test]
fn the_cli_writes_the_sweep_and_the_worst_member_reruns() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    let base = common::scenario("ten-ibr-sei5");
    let o = common::cli(&[
        "sweep".as_ref(),
        base.as_os_str(),
        "--members".as_ref(),
        "6".as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
        "--require-stable".as_ref(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(out.join("sweep.json")).unwrap();
    let r = grid_sim::sweep::parse_report(&text).unwrap();
    for f in &r.files {
        assert!(out.join(f).is_file(), "{f}");
    }
    let csv = std::fs::read_to_string(out.join("members.csv")).unwrap();
    assert_eq!(csv.lines().count(), 7);
    // The worst member without SEIs, rerun from its file by `grid-sim eig`, has the
    // stages the sweep reported (its file names its inputs beside it).
    let t = &r.summary.without_seis;
    let i = t.worst_member.unwrap();
    let member = out.join(format!("member-{i}.json"));
    let sys = grid_sim::load(&member).unwrap();
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&member).unwrap()).unwrap();
    grid_sim::sweep::strip_seis(&mut v);
    let bare = dir.path().join("bare.json");
    std::fs::write(&bare, v.to_string()).unwrap();
    for f in std::fs::read_dir(&out).unwrap().flatten() {
        let n = f.file_name().to_string_lossy().into_owned();
        if n.starts_with("input-") {
            std::fs::copy(f.path(), dir.path().join(&n)).unwrap();
        }
    }
    let bare_sys = grid_sim::load(&bare).unwrap();
    let stages = &r
        .results
        .iter()
        .find(|m| m.index == i)
        .unwrap()
        .without_seis
        .stages;
    for (k, t) in sys.stage_times().into_iter().enumerate() {
        let a = grid_sim::analysis::analyse(&bare_sys, t).unwrap();
        assert!((a.max_real_eig - stages[k]).abs() < 1e-5 * stages[k].abs().max(1.0));
    }
    // `--member` writes the same file again; it refuses to replace it without --force.
    let again = dir.path().join("again");
    let args = |extra: &[&str]| {
        let mut a: Vec<std::ffi::OsString> = vec![
            "sweep".into(),
            base.clone().into(),
            "--members".into(),
            "6".into(),
            "--member".into(),
            i.to_string().into(),
            "--out".into(),
            again.clone().into(),
        ];
        a.extend(extra.iter().map(Into::into));
        a
    };
    assert!(common::cli(&args(&[])).status.success());
    assert_eq!(
        std::fs::read(again.join(format!("member-{i}.json"))).unwrap(),
        std::fs::read(&member).unwrap()
    );
    assert_eq!(common::cli(&args(&[])).status.code(), Some(5));
    assert!(common::cli(&args(&["--force"])).status.success());
    // The ten-IBR system without its SEI: --require-stable fails (exit 1).
    let o = common::cli(&[
        "sweep".as_ref(),
        common::scenario("ten-ibr").as_os_str(),
        "--members".as_ref(),
        "2".as_ref(),
        "--require-stable".as_ref(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    // Above the member limit: exit 6, nothing computed.
    let o = common::cli(&[
        "sweep".as_ref(),
        base.as_os_str(),
        "--members".as_ref(),
        "2000000".as_ref(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(6),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn cli_shards_merge_to_the_unsharded_sweep() {
    let dir = tempfile::tempdir().unwrap();
    let base = common::scenario("ten-ibr-sei5");
    let sweep = |extra: &[&str], out: &str| {
        let mut a: Vec<std::ffi::OsString> = vec![
            "sweep".into(),
            base.clone().into(),
            "--members".into(),
            "5".into(),
            "--out".into(),
            dir.path().join(out).into(),
        ];
        a.extend(extra.iter().map(Into::into));
        let o = common::cli(&a);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    sweep(&[], "whole");
    sweep(&["--partition", "1/2"], "s1");
    sweep(&["--partition", "2/2"], "s2");
    let o = common::cli(&[
        "merge".as_ref(),
        dir.path().join("s2/sweep.json").as_os_str(),
        dir.path().join("s1/sweep.json").as_os_str(),
        "--out".as_ref(),
        dir.path().join("merged").as_os_str(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let read = |p: &str| {
        grid_sim::sweep::parse_report(&std::fs::read_to_string(dir.path().join(p)).unwrap())
            .unwrap()
    };
    let (whole, merged) = (read("whole/sweep.json"), read("merged/sweep.json"));
    assert_eq!(merged.results, whole.results);
    assert_eq!(merged.summary, whole.summary);
    assert_eq!(
        std::fs::read(dir.path().join("merged/members.csv")).unwrap(),
        std::fs::read(dir.path().join("whole/members.csv")).unwrap()
    );
}

/// The figures docs/sweep.md quotes for the first 200 members of the ten-IBR family (seed
/// 1), pinned: the worst member and its largest real part (to 1e-9 relative: the
/// computation is deterministic, and 1e-9 leaves room for another platform's roundoff in
/// the eigenvalue iteration), and the worst member with SEIs simulated (its envelope fit to
/// 1e-6 relative: the BDF's tolerances are 1e-6).
#[test]
fn the_ten_ibr_family_figures_of_the_docs() {
    let f = Family::load(&common::scenario("ten-ibr-sei5")).unwrap();
    let r = run(&f, "ten-ibr-sei5", 1, 200, None, &none).unwrap();
    let w = r.summary.with_seis.as_ref().unwrap();
    let wo = &r.summary.without_seis;
    assert_eq!((w.stable, w.unstable, w.failed), (200, 0, 0));
    assert_eq!((wo.stable, wo.unstable, wo.failed), (0, 200, 0));
    let close = |a: f64, b: f64, tol: f64| (a - b).abs() < tol * b.abs();
    assert_eq!(w.worst_member, Some(30));
    assert!(
        close(w.worst_max_real_eig.unwrap(), -1.9112929254912734, 1e-9),
        "{w:?}"
    );
    assert_eq!(wo.worst_member, Some(6));
    assert!(
        close(wo.worst_max_real_eig.unwrap(), 10.134614935933325, 1e-9),
        "{wo:?}"
    );
    let td = f.simulate(1, 30, true).unwrap();
    assert!(td.stable && td.failure.is_none());
    assert!(
        close(td.max_growth_rate.unwrap(), -1.7771181883496292, 1e-6),
        "{td:?}"
    );
}

/// What an adversarial review found, each refused now: forged results, inputs inside the
/// output directory, `--member` writing into a foreign directory, vacuous and ignored flags,
/// an unquoted path in a printed command.
#[test]
fn refusals_found_by_review() {
    let f = Family::load(&common::scenario("ten-ibr-sei5")).unwrap();
    let p = |k: usize| grid_sim::partition::Partition::parse(&format!("{k}/2")).unwrap();
    let shards: Vec<_> = (1..=2)
        .map(|k| run(&f, "b", 1, 4, Some(p(k)), &none).unwrap())
        .collect();
    let names = vec!["s1".to_string(), "s2".to_string()];
    assert!(merge(&shards, &names).is_ok());
    type Forge = fn(&mut grid_sim::sweep::Outcome);
    let forgeries: [(Forge, &str); 4] = [
        (|o| o.max_real_eig = Some(5.0), "largest of its stages"),
        (|o| o.stable = Some(false), "stable does not follow"),
        (|o| o.damping = Some(7.0), "damping"),
        (|o| o.stages.push(-1.0), "stages"),
    ];
    for (forge, why) in forgeries {
        let mut s = shards.clone();
        forge(s[0].results[0].with_seis.as_mut().unwrap());
        s[0].summary = grid_sim::sweep::Summary::of(&s[0].results);
        let e = merge(&s, &names).unwrap_err().to_string();
        assert!(e.contains(why), "{e}");
    }

    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cli = |args: &[&std::ffi::OsStr]| common::cli(args).status.code();
    let os = |s: &str| std::ffi::OsString::from(s);
    // A base whose parameter file lies in the output directory: --force may not delete it.
    let out = d.join("out");
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("sweep.json"), "{\"files\": [\"input-x.json\"]}").unwrap();
    std::fs::copy(common::ibr("gfm-pogaku"), out.join("input-x.json")).unwrap();
    let base = d.join("base.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(common::scenario("two-ibr")).unwrap())
            .unwrap();
    for ibr in v["ibrs"].as_array_mut().unwrap() {
        ibr["params"] = serde_json::json!("out/input-x.json");
    }
    std::fs::write(&base, v.to_string()).unwrap();
    let sweep = [os("sweep"), base.clone().into(), os("--members"), os("2")];
    let with = |extra: &[std::ffi::OsString]| -> Vec<std::ffi::OsString> {
        sweep.iter().cloned().chain(extra.iter().cloned()).collect()
    };
    let refs = |a: &[std::ffi::OsString]| cli(&a.iter().map(|x| x.as_os_str()).collect::<Vec<_>>());
    assert_eq!(
        refs(&with(&[os("--out"), out.clone().into(), os("--force")])),
        Some(5)
    );
    assert!(out.join("input-x.json").is_file());
    // --member: never into a directory of foreign files, nor '.'.
    let foreign = d.join("foreign");
    std::fs::create_dir(&foreign).unwrap();
    std::fs::write(foreign.join("other.txt"), "x").unwrap();
    assert_eq!(
        refs(&with(&[
            os("--member"),
            os("1"),
            os("--out"),
            foreign.clone().into()
        ])),
        Some(5)
    );
    assert_eq!(std::fs::read_dir(&foreign).unwrap().count(), 1);
    assert_eq!(
        refs(&with(&[os("--member"), os("1"), os("--out"), os(".")])),
        Some(5)
    );
    let m = d.join("m");
    assert_eq!(
        refs(&with(&[
            os("--member"),
            os("1"),
            os("--out"),
            m.clone().into()
        ])),
        Some(0)
    );
    assert!(m.join("member.json").is_file() && m.join("member-1.json").is_file());
    assert_eq!(
        refs(&with(&[
            os("--member"),
            os("1"),
            os("--out"),
            m.clone().into(),
            os("--force")
        ])),
        Some(0)
    );
    // Vacuous or contradictory requests.
    let zero = [os("sweep"), base.clone().into(), os("--members"), os("0")];
    assert_eq!(refs(&zero), Some(2));
    assert_eq!(
        refs(&with(&[
            os("--member"),
            os("1"),
            os("--partition"),
            os("1/2"),
            os("--out"),
            d.join("z").into()
        ])),
        Some(2)
    );
    let emt = [
        os("run"),
        common::scenario("two-ibr").into(),
        os("--mode"),
        os("emt"),
        os("--jacobian"),
        os("sparse"),
        os("--out"),
        d.join("emt").into(),
    ];
    assert_eq!(refs(&emt), Some(2));
    assert!(!d.join("emt").exists());
    // A printed command quotes a path that the shell would split.
    let spaced = d.join("a b.json");
    std::fs::copy(common::scenario("ten-ibr-sei5"), &spaced).unwrap();
    for (from, to) in [
        ("../ibr", common::specs().join("ibr")),
        (
            "ten-ibr-sei5/",
            common::specs().join("scenarios/ten-ibr-sei5/"),
        ),
    ] {
        let t = std::fs::read_to_string(&spaced)
            .unwrap()
            .replace(from, &to.display().to_string());
        std::fs::write(&spaced, t).unwrap();
    }
    let o = common::cli(&[os("sweep"), spaced.clone().into(), os("--members"), os("2")]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains(&format!("grid-sim sweep '{}'", spaced.display())),
        "{text}"
    );
}

/// `sweep --member` copies a parameter file readable by its owner only as mode 0600, the
/// others as 0644.
#[cfg(unix)]
#[test]
fn a_members_copy_of_a_protected_file_stays_protected() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let (scen, ibr) = (dir.path().join("scenarios"), dir.path().join("ibr"));
    std::fs::create_dir_all(scen.join("ten-ibr-sei5")).unwrap();
    std::fs::create_dir_all(&ibr).unwrap();
    let base = scen.join("ten-ibr-sei5.json");
    std::fs::copy(common::scenario("ten-ibr-sei5"), &base).unwrap();
    std::fs::copy(
        common::specs().join("scenarios/ten-ibr-sei5/ibr5.design.json"),
        scen.join("ten-ibr-sei5/ibr5.design.json"),
    )
    .unwrap();
    for n in ["gfm-kiv10", "gfm-pogaku"] {
        let p = ibr.join(format!("{n}.json"));
        std::fs::copy(common::ibr(n), &p).unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o644)).unwrap();
    }
    std::fs::set_permissions(
        ibr.join("gfm-kiv10.json"),
        std::fs::Permissions::from_mode(0o600),
    )
    .unwrap();
    let out = dir.path().join("member");
    let o = common::cli(&[
        "sweep".as_ref(),
        base.as_os_str(),
        "--members".as_ref(),
        "2".as_ref(),
        "--member".as_ref(),
        "0".as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut seen = 0;
    for e in std::fs::read_dir(&out).unwrap().flatten() {
        let n = e.file_name().to_string_lossy().into_owned();
        let mode = e.metadata().unwrap().permissions().mode() & 0o777;
        let want = if n.ends_with("-gfm-kiv10.json") {
            seen += 1;
            0o600
        } else {
            0o644
        };
        assert_eq!(mode, want, "{n}: {mode:o}");
    }
    assert_eq!(seen, 1, "the protected file is copied once");
}
