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

/// The names in `dir` that are staging leftovers.
fn leftovers(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(".sei-"))
        .collect()
}

/// Runs `f` as on a file system without `renameat2` flags too.
fn both_ways(f: impl Fn(&str)) {
    f("renameat2");
    rename::UNSUPPORTED.with(|u| u.set(true));
    f("fallback");
    rename::UNSUPPORTED.with(|u| u.set(false));
}

#[test]
fn a_directory_that_appears_at_the_target_during_the_run_is_never_replaced() {
    both_ways(|how| {
        let d = tempfile::tempdir().unwrap();
        let out = d.path().join("run");
        let s = StagedDir::new(&out, false, "summary.json", &figures, &[]).unwrap();
        std::fs::write(s.path().join("fig.svg"), "ours").unwrap();
        // Someone creates the directory while the run is under way.
        std::fs::create_dir(&out).unwrap();
        std::fs::write(out.join("mine.txt"), "user's").unwrap();
        let e = s.publish().unwrap_err();
        assert!(matches!(e, OutputError::Exists(_)), "{how}: {e}");
        assert_eq!(
            std::fs::read_to_string(out.join("mine.txt")).unwrap(),
            "user's",
            "{how}"
        );
        assert!(!out.join("fig.svg").exists(), "{how}");
        assert_eq!(leftovers(d.path()), Vec::<String>::new(), "{how}");
    });
    // An empty directory that appears is not replaced either (renameat2).
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("run");
    let s = StagedDir::new(&out, false, "summary.json", &figures, &[]).unwrap();
    std::fs::create_dir(&out).unwrap();
    let e = s.publish().unwrap_err();
    assert!(matches!(e, OutputError::Exists(_)), "{e}");
    assert_eq!(leftovers(d.path()), Vec::<String>::new());
}

/// A previous run's directory at `out`.
fn previous_run(out: &Path) {
    let s = StagedDir::new(out, false, "summary.json", &figures, &[]).unwrap();
    std::fs::write(s.path().join("fig.svg"), "old").unwrap();
    std::fs::write(s.path().join("summary.json"), "{\"files\": [\"fig.svg\"]}").unwrap();
    s.publish().unwrap();
}

#[test]
fn with_force_only_the_directory_that_was_checked_is_replaced() {
    both_ways(|how| {
        let d = tempfile::tempdir().unwrap();
        let out = d.path().join("run");
        previous_run(&out);
        // Checked, then swapped for another directory while the run is under way.
        let s = StagedDir::new(&out, true, "summary.json", &figures, &[]).unwrap();
        std::fs::write(s.path().join("summary.json"), "{\"files\": []}").unwrap();
        let moved = d.path().join("moved");
        std::fs::rename(&out, &moved).unwrap();
        std::fs::create_dir(&out).unwrap();
        std::fs::write(out.join("mine.txt"), "user's").unwrap();
        let e = s.publish().unwrap_err();
        assert!(matches!(e, OutputError::Exists(_)), "{how}: {e}");
        assert_eq!(
            std::fs::read_to_string(out.join("mine.txt")).unwrap(),
            "user's",
            "{how}"
        );
        assert!(moved.join("fig.svg").exists(), "{how}");
        assert_eq!(leftovers(d.path()), Vec::<String>::new(), "{how}");

        // The checked directory, a file added to it during the run: it stays, with it.
        std::fs::remove_dir_all(&out).unwrap();
        std::fs::rename(&moved, &out).unwrap();
        let s = StagedDir::new(&out, true, "summary.json", &figures, &[]).unwrap();
        std::fs::write(s.path().join("summary.json"), "{\"files\": []}").unwrap();
        std::fs::write(out.join("notes.txt"), "user's").unwrap();
        let e = s.publish().unwrap_err();
        assert!(matches!(e, OutputError::Foreign { .. }), "{how}: {e}");
        assert_eq!(
            std::fs::read_to_string(out.join("notes.txt")).unwrap(),
            "user's",
            "{how}"
        );
        assert_eq!(
            std::fs::read_to_string(out.join("fig.svg")).unwrap(),
            "old",
            "{how}"
        );
        assert_eq!(leftovers(d.path()), Vec::<String>::new(), "{how}");

        // Unchanged: replaced, and nothing left beside it.
        std::fs::remove_file(out.join("notes.txt")).unwrap();
        let s = StagedDir::new(&out, true, "summary.json", &figures, &[]).unwrap();
        std::fs::write(s.path().join("summary.json"), "{\"files\": []}").unwrap();
        s.publish().unwrap();
        assert!(!out.join("fig.svg").exists(), "{how}");
        assert!(out.join("summary.json").exists(), "{how}");
        assert_eq!(leftovers(d.path()), Vec::<String>::new(), "{how}");
    });
}

#[test]
fn a_file_that_appears_after_the_check_is_never_replaced() {
    both_ways(|how| {
        let d = tempfile::tempdir().unwrap();
        let (cert, opening) = (d.path().join("c.json"), d.path().join("c.opening.json"));
        for force in [false, true] {
            let plan = Plan::new(force)
                .output(&cert, Kind::Public)
                .output(&opening, Kind::Secret);
            plan.check().unwrap();
            write(&opening, "theirs", 0o644);
            let e = plan.publish(&[b"ours", b"ours"]).unwrap_err();
            assert!(matches!(e, OutputError::Exists(_)), "{how}: {e}");
            assert!(!cert.exists(), "{how}: the certificate is undone");
            assert_eq!(std::fs::read_to_string(&opening).unwrap(), "theirs");
            assert_eq!(leftovers(d.path()), Vec::<String>::new(), "{how}");
            std::fs::remove_file(&opening).unwrap();
        }
    });
}

#[test]
fn with_force_only_the_file_that_was_checked_is_replaced() {
    both_ways(|how| {
        let d = tempfile::tempdir().unwrap();
        let out = d.path().join("cert.json");
        write(&out, "checked", 0o644);
        let plan = Plan::new(true).output(&out, Kind::Public);
        plan.check().unwrap();
        // Replaced by another file (another inode) after the check.
        let other = d.path().join("other");
        write(&other, "theirs", 0o644);
        std::fs::rename(&other, &out).unwrap();
        let e = plan.publish(&[b"ours"]).unwrap_err();
        assert!(matches!(e, OutputError::Exists(_)), "{how}: {e}");
        assert_eq!(std::fs::read_to_string(&out).unwrap(), "theirs", "{how}");
        assert_eq!(leftovers(d.path()), Vec::<String>::new(), "{how}");
        // The checked file itself is replaced.
        let plan = Plan::new(true).output(&out, Kind::Public);
        plan.check().unwrap();
        plan.publish(&[b"ours"]).unwrap();
        assert_eq!(std::fs::read_to_string(&out).unwrap(), "ours", "{how}");
        assert_eq!(leftovers(d.path()), Vec::<String>::new(), "{how}");
        // A failed second output puts the checked file back.
        let missing = d.path().join("missing").join("o.json");
        let plan = Plan::new(true)
            .output(&out, Kind::Public)
            .output(&missing, Kind::Secret);
        assert!(plan.publish(&[b"new", b"x"]).is_err());
        assert_eq!(std::fs::read_to_string(&out).unwrap(), "ours", "{how}");
        assert_eq!(leftovers(d.path()), Vec::<String>::new(), "{how}");
    });
}

#[test]
fn of_two_publications_racing_for_one_pair_of_files_exactly_one_wins() {
    for force in [false, true] {
        for round in 0..30 {
            let d = tempfile::tempdir().unwrap();
            let (cert, opening) = (d.path().join("c.json"), d.path().join("c.opening.json"));
            let barrier = std::sync::Barrier::new(2);
            let results: Vec<Result<(), OutputError>> = std::thread::scope(|s| {
                let hs: Vec<_> = ["A", "B"]
                    .into_iter()
                    .map(|who| {
                        let (cert, opening, barrier) = (&cert, &opening, &barrier);
                        s.spawn(move || {
                            let plan = Plan::new(force)
                                .output(cert, Kind::Public)
                                .output(opening, Kind::Secret);
                            plan.check()?;
                            barrier.wait();
                            plan.publish(&[who.as_bytes(), who.as_bytes()])
                        })
                    })
                    .collect();
                hs.into_iter().map(|h| h.join().unwrap()).collect()
            });
            let won = results.iter().filter(|r| r.is_ok()).count();
            assert_eq!(won, 1, "round {round}, force {force}: {results:?}");
            let lost = results.iter().find_map(|r| r.as_ref().err()).unwrap();
            assert!(matches!(lost, OutputError::Exists(_)), "{lost}");
            assert_eq!(
                std::fs::read_to_string(&cert).unwrap(),
                std::fs::read_to_string(&opening).unwrap(),
                "round {round}: the certificate and the opening are one run's"
            );
            assert_eq!(leftovers(d.path()), Vec::<String>::new());
        }
    }
}

#[test]
fn a_long_target_name_is_staged_beside_it() {
    let d = tempfile::tempdir().unwrap();
    let name = "x".repeat(245) + ".json";
    assert_eq!(name.len(), 250);
    let f = d.path().join(&name);
    Plan::new(false)
        .output(&f, Kind::Public)
        .publish(&[b"1"])
        .unwrap();
    assert_eq!(std::fs::read_to_string(&f).unwrap(), "1");
    Plan::new(true)
        .output(&f, Kind::Public)
        .publish(&[b"2"])
        .unwrap();
    assert_eq!(std::fs::read_to_string(&f).unwrap(), "2");
    let dir = d.path().join("r".repeat(250));
    let s = StagedDir::new(&dir, false, "summary.json", &figures, &[]).unwrap();
    std::fs::write(s.path().join("summary.json"), "{\"files\": []}").unwrap();
    s.publish().unwrap();
    assert!(dir.join("summary.json").exists());
    let s = StagedDir::new(&dir, true, "summary.json", &figures, &[]).unwrap();
    s.publish().unwrap();
    assert_eq!(leftovers(d.path()), Vec::<String>::new());
}

#[test]
fn the_fallback_renames_replace_nothing() {
    rename::UNSUPPORTED.with(|u| u.set(true));
    let d = tempfile::tempdir().unwrap();
    let (a, b) = (d.path().join("a"), d.path().join("b"));
    write(&a, "a", 0o644);
    write(&b, "b", 0o644);
    let e = rename::file_noreplace(&a, &b).unwrap_err();
    assert_eq!(e.kind(), std::io::ErrorKind::AlreadyExists);
    assert_eq!(std::fs::read_to_string(&b).unwrap(), "b");
    assert!(a.exists());
    let (da, db) = (d.path().join("da"), d.path().join("db"));
    std::fs::create_dir(&da).unwrap();
    std::fs::create_dir(&db).unwrap();
    let e = rename::dir_noreplace(&da, &db).unwrap_err();
    assert_eq!(e.kind(), std::io::ErrorKind::AlreadyExists);
    rename::UNSUPPORTED.with(|u| u.set(false));
}

#[test]
fn undo_removes_or_restores_only_what_this_process_placed() {
    both_ways(|how| {
        let d = tempfile::tempdir().unwrap();
        // Placed new, then replaced by someone else: undo leaves their file.
        let a = d.path().join("a.json");
        let p = place(stage_file(&a, Kind::Public, b"ours", Seen::Absent).unwrap()).unwrap();
        let other = d.path().join("other");
        write(&other, "theirs", 0o644);
        std::fs::rename(&other, &a).unwrap();
        undo(vec![p]);
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "theirs", "{how}");
        // Placed new and still ours: removed.
        let b = d.path().join("b.json");
        let p = place(stage_file(&b, Kind::Public, b"ours", Seen::Absent).unwrap()).unwrap();
        undo(vec![p]);
        assert!(!b.exists(), "{how}");
        // Replaced the checked file: undo puts that file back.
        let c = d.path().join("c.json");
        write(&c, "old", 0o644);
        let seen = Seen::Node(Node::at(&c).unwrap());
        let p = place(stage_file(&c, Kind::Public, b"new", seen).unwrap()).unwrap();
        assert_eq!(std::fs::read_to_string(&c).unwrap(), "new", "{how}");
        undo(vec![p]);
        assert_eq!(std::fs::read_to_string(&c).unwrap(), "old", "{how}");
        assert_eq!(leftovers(d.path()), Vec::<String>::new(), "{how}");
    });
}
