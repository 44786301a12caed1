use super::*;

fn write(p: &Path, text: &str, mode: u32) {
    std::fs::write(p, text).unwrap();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(p, std::fs::Permissions::from_mode(mode)).unwrap();
    }
}

#[test]
fn an_existing_file_needs_force_and_a_secret_is_never_replaced() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("cert.json");
    write(&out, "{}", 0o644);
    let plan = Plan::new(false).output(&out, Kind::Public);
    assert!(matches!(plan.check(), Err(OutputError::Exists(_))));
    Plan::new(true)
        .output(&out, Kind::Public)
        .publish(&[b"new"])
        .unwrap();
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "new");

    for (name, text, mode) in [
        ("a.key", "x", 0o644),
        ("b.json", "{\"type\": \"sei-ed25519-secret-key\"}", 0o644),
        ("c.json", "{\"type\": \"sei-model-opening\"}", 0o644),
        (
            "m.json",
            "{\"a\": [[-1]], \"b\": [[1]], \"c\": [[1]]}",
            0o644,
        ),
        ("p.json", "{}", 0o600),
    ] {
        let p = d.path().join(name);
        write(&p, text, mode);
        let e = Plan::new(true)
            .output(&p, Kind::Public)
            .publish(&[b"x"])
            .unwrap_err();
        assert!(matches!(e, OutputError::Secret { .. }), "{name}: {e}");
        assert_eq!(std::fs::read_to_string(&p).unwrap(), text);
    }
}

#[test]
fn an_output_may_not_be_an_input_or_collide() {
    let d = tempfile::tempdir().unwrap();
    let input = d.path().join("in.json");
    write(&input, "{}", 0o644);
    let alias = d.path().join(".").join("in.json");
    let e = Plan::new(true)
        .input(&input)
        .output(&alias, Kind::Public)
        .check()
        .unwrap_err();
    assert!(matches!(e, OutputError::IsInput { .. }), "{e}");
    let o = d.path().join("o.json");
    let e = Plan::new(true)
        .output(&o, Kind::Public)
        .output(&d.path().join("./o.json"), Kind::Public)
        .check()
        .unwrap_err();
    assert!(matches!(e, OutputError::Collision(_)), "{e}");
}

#[test]
fn several_files_are_published_together_or_not_at_all() {
    let d = tempfile::tempdir().unwrap();
    let a = d.path().join("a.json");
    write(&a, "old", 0o644);
    // The second target's directory does not exist: the first is left as it was.
    let b = d.path().join("missing").join("b.json");
    let plan = Plan::new(true)
        .output(&a, Kind::Public)
        .output(&b, Kind::Secret);
    assert!(plan.publish(&[b"new", b"secret"]).is_err());
    assert_eq!(std::fs::read_to_string(&a).unwrap(), "old");
    let names: Vec<_> = std::fs::read_dir(d.path()).unwrap().collect();
    assert_eq!(names.len(), 1, "no temporary file left behind");
}

fn figures(n: &str) -> bool {
    n.ends_with(".svg")
}

#[test]
fn a_run_directory_is_new_or_replaces_only_the_tools_own_files() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("run");
    let s = StagedDir::new(&out, false, "summary.json", &figures, &[]).unwrap();
    std::fs::write(s.path().join("fig.svg"), "1").unwrap();
    std::fs::write(s.path().join("summary.json"), "{\"files\": [\"fig.svg\"]}").unwrap();
    assert!(!out.exists(), "nothing is visible before publication");
    s.publish().unwrap();
    assert!(out.join("fig.svg").exists());

    assert!(StagedDir::new(&out, false, "summary.json", &figures, &[]).is_err());
    let s = StagedDir::new(&out, true, "summary.json", &figures, &[]).unwrap();
    std::fs::write(s.path().join("summary.json"), "{\"files\": []}").unwrap();
    s.publish().unwrap();
    assert!(
        !out.join("fig.svg").exists(),
        "the previous run's figure is gone"
    );

    // A crafted list cannot make it delete a file of another kind.
    std::fs::write(out.join("scenario.json"), "{}").unwrap();
    std::fs::write(out.join("summary.json"), "{\"files\": [\"scenario.json\"]}").unwrap();
    let e = StagedDir::new(&out, true, "summary.json", &figures, &[])
        .err()
        .unwrap();
    assert!(matches!(e, OutputError::Foreign { .. }), "{e}");
    std::fs::remove_file(out.join("scenario.json")).unwrap();
    for bad in [".", "..", "run/."] {
        assert!(
            StagedDir::new(&d.path().join(bad), true, "summary.json", &figures, &[]).is_err(),
            "{bad}"
        );
    }
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let e = StagedDir::new(&out, true, "summary.json", &figures, &[])
        .err()
        .unwrap();
    assert!(matches!(e, OutputError::Foreign { .. }), "{e}");

    // Dropped unpublished: the staging directory disappears.
    let fresh = d.path().join("fresh");
    drop(StagedDir::new(&fresh, false, "summary.json", &figures, &[]).unwrap());
    let left: Vec<_> = std::fs::read_dir(d.path()).unwrap().collect();
    assert_eq!(left.len(), 1, "{left:?}");
}

#[test]
fn a_plan_refuses_contents_that_do_not_match_its_outputs() {
    let d = tempfile::tempdir().unwrap();
    let plan = Plan::new(false).output(&d.path().join("a.json"), Kind::Public);
    assert!(matches!(plan.publish(&[]), Err(OutputError::Io { .. })));
    assert!(!d.path().join("a.json").exists());
}
