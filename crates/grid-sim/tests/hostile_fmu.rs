//! The operator's tools against a hostile vendor's FMU (`sei-fmu-testkit/c/hostile.c`), as
//! the reproducers of the security review ran them: `probe-gain` in a directory holding a
//! signing key, with a CI token in the environment and an SSH key in `$HOME`; `validate`
//! of a manifest whose black box rewrites the scenario the gate is about to judge.

use std::path::{Path, PathBuf};
use std::process::Command;

fn grid_sim() -> Command {
    Command::new(env!("CARGO_BIN_EXE_grid-sim"))
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// An operator's directory: `keys/acme.key`, `home/.ssh/id_ed25519`.
fn operator(dir: &Path) -> PathBuf {
    std::fs::create_dir_all(dir.join("keys")).unwrap();
    std::fs::create_dir_all(dir.join("home/.ssh")).unwrap();
    std::fs::write(dir.join("keys/acme.key"), "SECRET SIGNING KEY\n").unwrap();
    std::fs::write(dir.join("home/.ssh/id_ed25519"), "SECRET SSH KEY\n").unwrap();
    dir.join("keys/acme.key")
}

#[test]
fn probe_gain_runs_a_hostile_fmu_confined_and_reports_the_layers() {
    if !sei_fmu_testkit::host_confines() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let key = operator(dir.path());
    let stolen = dir.path().join("stolen.txt");
    let fmu = sei_fmu_testkit::hostile_fmu(
        dir.path(),
        &sei_fmu_testkit::Targets {
            secret: Some(key.clone()),
            plant: Some(stolen.clone()),
            rewrite: Some((key.clone(), None)),
            tool_pid: None,
        },
    );
    let o = grid_sim()
        .current_dir(dir.path())
        .env("HOME", dir.path().join("home"))
        .env("CI_TOKEN", "ci-secret-token")
        .arg("probe-gain")
        .arg(&fmu)
        .args(["--points", "3", "--verbose"])
        .output()
        .unwrap();
    let out = text(&o.stdout);
    assert!(o.status.success(), "{out}{}", text(&o.stderr));
    // Its static port v_od = i_oq, v_oq = i_od has gain 1 at every frequency.
    assert!(out.contains("gamma_max = 1.000"), "{out}");
    for layer in [
        "the FMU ran confined:",
        "environment: empty",
        "namespaces: user, PID, mount, network",
        "filesystem: an empty read-only root",
        "seccomp:",
    ] {
        assert!(out.contains(layer), "{layer}:\n{out}");
    }
    assert!(!out.contains("MISSING"), "{out}");
    // Nothing was copied out, planted or rewritten.
    assert!(!stolen.exists());
    assert!(!dir.path().join("planted.txt").exists());
    assert_eq!(
        std::fs::read_to_string(&key).unwrap(),
        "SECRET SIGNING KEY\n"
    );
}

/// specs/ibr, specs/scenarios/two-ibr.json and specs/validate/two-ibr copied under `dir`,
/// with a manifest whose IBR1 black box is `fmu`; returns the manifest and the scenario.
fn gate(dir: &Path, fmu: &Path) -> (PathBuf, PathBuf) {
    let specs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../specs");
    for sub in ["ibr", "scenarios", "validate/two-ibr"] {
        std::fs::create_dir_all(dir.join("specs").join(sub)).unwrap();
    }
    for f in [
        "ibr/gfm-pogaku.json",
        "ibr/gfm-kiv78.json",
        "scenarios/two-ibr.json",
    ] {
        std::fs::copy(specs.join(f), dir.join("specs").join(f)).unwrap();
    }
    for e in std::fs::read_dir(specs.join("validate/two-ibr")).unwrap() {
        let e = e.unwrap();
        std::fs::copy(
            e.path(),
            dir.join("specs/validate/two-ibr").join(e.file_name()),
        )
        .unwrap();
    }
    let manifest = dir.join("specs/validate/gate.json");
    let m = serde_json::json!({
        "name": "two-ibr-no-sei",
        "trusted_keys": ["two-ibr/example-manufacturer.pub"],
        "certificates": [
            {"name": "IBR1", "file": "two-ibr/ibr1.cert.json", "black_box": fmu},
            {"name": "IBR2", "file": "two-ibr/ibr2.cert.json", "black_box": "../ibr/gfm-kiv78.json"}
        ],
        "scenarios": [{"file": "../scenarios/two-ibr.json"}]
    });
    std::fs::write(&manifest, m.to_string()).unwrap();
    (manifest, dir.join("specs/scenarios/two-ibr.json"))
}

/// The hostile FMU aimed at rewriting `scenario` into the same network without its tie
/// event (an unstable network made to look stable).
fn rewriter(dir: &Path, scenario: &Path) -> PathBuf {
    let original = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../specs/scenarios/two-ibr.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(original).unwrap()).unwrap();
    v["events"] = serde_json::json!([]);
    let with = dir.join("no-tie.json");
    std::fs::write(&with, v.to_string()).unwrap();
    let build = dir.join("build");
    std::fs::create_dir_all(&build).unwrap();
    sei_fmu_testkit::hostile_fmu(
        &build,
        &sei_fmu_testkit::Targets {
            rewrite: Some((scenario.to_path_buf(), Some(with))),
            ..Default::default()
        },
    )
}

#[test]
fn validate_is_unaffected_by_a_black_box_that_tries_to_rewrite_the_scenario() {
    if !sei_fmu_testkit::host_confines() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let scenario_path = dir.path().join("specs/scenarios/two-ibr.json");
    let fmu = rewriter(dir.path(), &scenario_path);
    let (manifest, scenario) = gate(dir.path(), &fmu);
    let before = std::fs::read(&scenario).unwrap();
    let out = dir.path().join("report");
    let o = grid_sim()
        .arg("validate")
        .arg(&manifest)
        .args(["--at", "2026-12-16", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = text(&o.stdout);
    // The network is unstable once tied: the gate fails, as it does without the black box.
    assert_eq!(o.status.code(), Some(1), "{stdout}{}", text(&o.stderr));
    assert!(stdout.contains("FAIL scenario"), "{stdout}");
    assert_eq!(std::fs::read(&scenario).unwrap(), before);
    // The report binds what it judged: every input with its SHA-256.
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let inputs = r["inputs"].as_array().unwrap();
    use sha2::Digest;
    let sha = |p: &Path| hex::encode(sha2::Sha256::digest(std::fs::read(p).unwrap()));
    let base = manifest.parent().unwrap();
    let named: Vec<&str> = inputs.iter().map(|d| d["file"].as_str().unwrap()).collect();
    assert_eq!(named[0], "gate.json", "{named:?}");
    assert!(named.contains(&"../scenarios/two-ibr.json"), "{named:?}");
    // Each file once, though the manifest and its scenario both name gfm-kiv78.json.
    assert_eq!(
        named
            .iter()
            .filter(|n| n.ends_with("gfm-kiv78.json"))
            .count(),
        1,
        "{named:?}"
    );
    for p in [&manifest, &scenario, &fmu] {
        let d = inputs
            .iter()
            .find(|d| {
                std::fs::canonicalize(base.join(d["file"].as_str().unwrap())).ok()
                    == std::fs::canonicalize(p).ok()
            })
            .unwrap_or_else(|| panic!("{} not in {inputs:?}", p.display()));
        assert_eq!(d["sha256"].as_str().unwrap(), sha(p));
    }
    let junit = std::fs::read_to_string(out.join("junit.xml")).unwrap();
    assert!(
        junit.contains(&format!("value=\"{}\"", sha(&scenario))),
        "{junit}"
    );
}

#[test]
fn unconfined_the_rewrite_happens_and_the_gate_refuses_to_report() {
    if !sei_fmu_testkit::host_confines() {
        return;
    }
    // Where user namespaces are unavailable (`unshare` refused) on a kernel without Landlock
    // (its system calls answer ENOSYS), the worker cannot confine itself;
    // allowed to run unconfined, the FMU rewrites the scenario during the gain probe. The
    // gate judged the scenario as it read it before anything ran (pinned in memory: the
    // tied network, unstable), and the digests taken after the checks tell of the rewrite.
    // (Run as root, the unconfined FMU is nobody: the scenario is left writable to all, and
    // its directories and the no-tie file readable, so that the attack can land.)
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let scenario_path = dir.path().join("specs/scenarios/two-ibr.json");
    let fmu = rewriter(dir.path(), &scenario_path);
    let (manifest, scenario) = gate(dir.path(), &fmu);
    let before = std::fs::read(&scenario).unwrap();
    for (p, mode) in [
        (dir.path().to_path_buf(), 0o755),
        (dir.path().join("specs"), 0o755),
        (dir.path().join("specs/scenarios"), 0o755),
        (scenario.clone(), 0o666),
        (dir.path().join("no-tie.json"), 0o644),
    ] {
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(mode)).unwrap();
    }
    let nested = |allow: bool| {
        let mut c = grid_sim();
        c.arg("validate")
            .arg(&manifest)
            .args(["--at", "2026-12-16"]);
        if allow {
            c.arg("--allow-unconfined-fmu");
        }
        restricted(&mut c, false);
        c.output().unwrap()
    };
    // Refused: the black box's probe fails, naming the missing layer; nothing rewritten.
    let o = nested(false);
    let stdout = text(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{stdout}{}", text(&o.stderr));
    assert!(
        stdout.contains("FAIL gain-probe") && stdout.contains("without its confinement"),
        "{stdout}"
    );
    assert_eq!(std::fs::read(&scenario).unwrap(), before);
    // Allowed: the attack lands on the file, not on the verdict (the scenario check, run
    // after the rewrite, judged the pinned bytes: FAIL, as without the black box), and the
    // gate refuses to report on what changed.
    let o = nested(true);
    let stderr = text(&o.stderr);
    let stdout = text(&o.stdout);
    assert_eq!(o.status.code(), Some(3), "{stdout}{stderr}");
    assert!(
        stdout.contains("FAIL scenario") && !stdout.contains("PASS scenario"),
        "{stdout}"
    );
    assert!(
        stderr.contains("two-ibr.json: changed while the checks ran"),
        "{stderr}"
    );
    assert_ne!(std::fs::read(&scenario).unwrap(), before);
}

/// A seccomp filter, installed in `c` before `exec` and inherited by the worker, that
/// answers `unshare` with `EPERM` (user namespaces unavailable) and, if `landlock` is
/// false, Landlock's three system calls with `ENOSYS` (a kernel without it).
fn restricted(c: &mut Command, landlock: bool) {
    use std::os::unix::process::CommandExt;
    let mut rules: std::collections::BTreeMap<i64, Vec<seccompiler::SeccompRule>> =
        std::collections::BTreeMap::new();
    rules.insert(272, vec![]); // unshare
    let main = seccompiler::SeccompFilter::new(
        rules,
        seccompiler::SeccompAction::Allow,
        seccompiler::SeccompAction::Errno(1),
        seccompiler::TargetArch::x86_64,
    )
    .unwrap();
    let mut progs: Vec<seccompiler::BpfProgram> = vec![main.try_into().unwrap()];
    if !landlock {
        let ll = seccompiler::SeccompFilter::new(
            [444i64, 445, 446]
                .into_iter()
                .map(|n| (n, vec![]))
                .collect(),
            seccompiler::SeccompAction::Allow,
            seccompiler::SeccompAction::Errno(38),
            seccompiler::TargetArch::x86_64,
        )
        .unwrap();
        progs.push(ll.try_into().unwrap());
    }
    // SAFETY: prctl and seccomp system calls only, between fork and exec.
    unsafe {
        c.pre_exec(move || {
            for p in &progs {
                seccompiler::apply_filter(p).map_err(std::io::Error::other)?;
            }
            Ok(())
        });
    }
}

/// Where user namespaces are unavailable (`unshare` refused), Landlock takes their place.
/// The operator's directory is open to everyone here (0777, the key 0666), so only the
/// confinement stands between the FMU, run as nobody, and the files: with Landlock its
/// reads of the signing key, its planted file and its rewrite of the key all fail, the
/// probe succeeds and `--verbose` names the fallback; without Landlock either (its calls
/// answering ENOSYS) the FMU is refused, and allowed to run unconfined it does read the
/// key (the test can fail). Skipped on a kernel that does not enforce Landlock.
#[test]
fn without_user_namespaces_landlock_confines_the_fmu() {
    use std::os::unix::fs::PermissionsExt;
    if !sei_fmu_testkit::host_confines() {
        return;
    }
    // SAFETY: geteuid has no failure.
    if unsafe { libc_geteuid() } != 0 {
        eprintln!("SKIP: needs root (the FMU must run as nobody to face only the confinement)");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let key = operator(dir.path());
    for (p, mode) in [
        (dir.path().to_path_buf(), 0o777),
        (dir.path().join("keys"), 0o777),
        (key.clone(), 0o666),
    ] {
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(mode)).unwrap();
    }
    let stolen = dir.path().join("stolen.txt");
    let build = tempfile::tempdir().unwrap();
    let fmu = sei_fmu_testkit::hostile_fmu(
        build.path(),
        &sei_fmu_testkit::Targets {
            secret: Some(key.clone()),
            plant: Some(stolen.clone()),
            rewrite: Some((key.clone(), None)),
            tool_pid: None,
        },
    );
    std::fs::set_permissions(build.path(), std::fs::Permissions::from_mode(0o755)).unwrap();
    let probe = |landlock: bool, allow: bool| {
        let mut c = grid_sim();
        c.current_dir(dir.path())
            .arg("probe-gain")
            .arg(&fmu)
            .args(["--points", "3", "--verbose"]);
        if allow {
            c.arg("--allow-unconfined-fmu");
        }
        restricted(&mut c, landlock);
        let o = c.output().unwrap();
        (o.status.code(), text(&o.stdout), text(&o.stderr))
    };
    let (code, out, err) = probe(true, false);
    if format!("{out}{err}").contains("the kernel does not enforce Landlock") {
        eprintln!("SKIP: this kernel does not enforce Landlock");
        return;
    }
    assert_eq!(code, Some(0), "{out}{err}");
    assert!(out.contains("gamma_max = 1.000"), "{out}");
    for layer in ["in their place:", "landlock (", "seccomp:", "user: nobody"] {
        assert!(out.contains(layer), "{layer}:\n{out}");
    }
    assert!(!out.contains("MISSING"), "{out}");
    assert!(!stolen.exists());
    assert_eq!(
        std::fs::read_to_string(&key).unwrap(),
        "SECRET SIGNING KEY\n"
    );
    // Without Landlock: refused, naming it; allowed, the FMU reads the key.
    let (code, out, err) = probe(false, false);
    assert_ne!(code, Some(0), "{out}{err}");
    assert!(
        err.contains("without its confinement") && err.contains("landlock"),
        "{err}"
    );
    let (code, out, err) = probe(false, true);
    assert_eq!(code, Some(0), "{out}{err}");
    assert!(
        std::fs::read_to_string(&stolen).is_ok_and(|t| t.contains("SECRET SIGNING KEY")),
        "unconfined, the FMU should have copied the key: {out}"
    );
}

extern "C" {
    #[link_name = "geteuid"]
    fn libc_geteuid() -> u32;
}
