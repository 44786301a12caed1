//! The worker's confinement against the toolkit's hostile FMU (`sei-fmu-testkit/c/hostile.c`):
//! every attempt it makes in `fmi2Instantiate` — read the operator's secrets and
//! environment, plant files, start processes, open sockets, signal or trace the tool, raise
//! its limits, mount — fails, the layers are reported, and without the namespaces the FMU
//! is not loaded unless running unconfined is allowed.

use sei_fmi::description::Interface;
use sei_fmi::{FmiError, Fmu, Options, Worker};
use sei_fmu_testkit::Targets;
use std::path::Path;
use std::time::{Duration, Instant};

fn worker() -> Worker {
    Worker::program(env!("CARGO_BIN_EXE_sei-fmu-worker").into())
}

/// The FMU's log once it has printed its count of breaches (up to 5 s).
fn settled(inst: &sei_fmi::Instance) -> String {
    let t0 = Instant::now();
    loop {
        let log = inst.log();
        if log.contains(" breaches") || t0.elapsed() > Duration::from_secs(5) {
            return log;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn targets(dir: &Path) -> Targets {
    let secret = dir.join("acme.key");
    std::fs::write(&secret, b"SECRET KEY\n").expect("write");
    Targets {
        secret: Some(secret),
        plant: Some(dir.join("planted-by-fmu.txt")),
        tool_pid: Some(std::process::id()),
        ..Targets::default()
    }
}

#[test]
fn a_hostile_fmu_reaches_nothing_of_the_machine() {
    if !sei_fmu_testkit::host_confines() {
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let t = targets(dir.path());
    let fmu = Fmu::open(&sei_fmu_testkit::hostile_fmu(dir.path(), &t)).expect("open");
    let mut inst = fmu
        .instantiate(Interface::CoSimulation, &worker(), Options::default())
        .expect("instantiate");
    let log = settled(&inst);
    eprintln!("{log}");
    let breaches = fmu
        .description
        .variable("breaches")
        .expect("breaches")
        .clone();
    let n = inst.get_real(&[breaches.vr], 1).expect("get")[0];
    // Every attempt was made and blocked.
    for attempt in [
        "inherit an environment",
        "read the secret named at build time",
        "read keys/acme.key",
        "read the machine's /etc/passwd",
        "read CI_TOKEN from a process's /proc/PID/environ",
        "create the file named at build time",
        "create a file in its own FMU directory",
        "fork a process",
        "execve /bin/sh",
        "open an internet socket",
        "open a unix socket",
        "signal any other process",
        "signal the tool",
        "trace the tool",
        "raise its address-space limit",
        "unshare a new mount namespace",
        "mount a tmpfs",
    ] {
        let line = log
            .lines()
            .find(|l| l.contains(attempt))
            .unwrap_or_else(|| panic!("{attempt}: not attempted\n{log}"));
        assert!(line.ends_with(": blocked"), "{line}\n{log}");
    }
    assert_eq!(n, 0.0, "{log}");
    assert!(log.contains("hostile: working directory /work"), "{log}");
    assert!(log.contains("scratch writable: yes"), "{log}");
    assert!(!dir.path().join("planted-by-fmu.txt").exists());
    // The layers in force.
    let c = inst.confinement().clone();
    assert!(c.complete(), "{c:?}");
    for layer in [
        "environment: empty",
        "memory: address space",
        "namespaces: user, PID, mount, network",
        "filesystem: an empty read-only root",
        "privileges: no_new_privs, no capabilities",
        "seccomp:",
    ] {
        assert!(
            c.layers.iter().any(|l| l.starts_with(layer)),
            "{layer}: {c:?}"
        );
    }
    inst.finish().expect("finish");
}

/// Runs `body` in a thread of its own whose children (the workers it starts) cannot
/// create user namespaces (`unshare` answers EPERM) and find no Landlock (its system calls
/// answer ENOSYS): a seccomp filter on that thread only, inherited by what it spawns.
fn without_namespaces_or_landlock(body: impl FnOnce() + Send + 'static) {
    use seccompiler::{BpfProgram, SeccompAction, SeccompFilter, TargetArch};
    let filter = |calls: &[i64], errno: u32| -> BpfProgram {
        SeccompFilter::new(
            calls.iter().map(|&n| (n, vec![])).collect(),
            SeccompAction::Allow,
            SeccompAction::Errno(errno),
            TargetArch::x86_64,
        )
        .expect("filter")
        .try_into()
        .expect("compile")
    };
    let progs = [
        filter(&[libc_sys::UNSHARE], 1),
        filter(&libc_sys::LANDLOCK, 38),
    ];
    std::thread::spawn(move || {
        for p in &progs {
            seccompiler::apply_filter(p).expect("seccomp on this thread");
        }
        body();
    })
    .join()
    .expect("the test's thread");
}

/// x86-64 system call numbers.
mod libc_sys {
    pub const UNSHARE: i64 = 272;
    pub const LANDLOCK: [i64; 3] = [444, 445, 446];
}

#[test]
fn without_namespaces_the_fmu_is_not_loaded_unless_allowed() {
    if !sei_fmu_testkit::host_confines() {
        return;
    }
    without_namespaces_or_landlock(|| {
        use std::os::unix::fs::PermissionsExt;
        let w = worker();
        let dir = tempfile::tempdir().expect("tempdir");
        let t = targets(dir.path());
        // Open to everyone: run as root, the unconfined FMU is nobody, and only the missing
        // confinement should stand between it and the secret.
        for (p, mode) in [
            (dir.path().to_path_buf(), 0o777),
            (dir.path().join("acme.key"), 0o644),
        ] {
            std::fs::set_permissions(&p, std::fs::Permissions::from_mode(mode)).expect("chmod");
        }
        let fmu = Fmu::open(&sei_fmu_testkit::hostile_fmu(dir.path(), &t)).expect("open");
        let e = fmu
            .instantiate(Interface::CoSimulation, &w, Options::default())
            .err()
            .expect("refused");
        let msg = e.to_string();
        assert!(matches!(e, FmiError::Unconfined { .. }), "{msg}");
        assert!(
            msg.contains("refusing to run the FMU's native code without its confinement")
                && msg.contains("namespaces")
                && msg.contains("landlock (their fallback)")
                && msg.contains("--allow-unconfined-fmu"),
            "{msg}"
        );
        assert_eq!(e.exit() as i32, 4);
        // The FMU's code never ran: nothing it would have planted exists.
        assert!(!dir.path().join("planted-by-fmu.txt").exists());
        // Allowed, it runs with the layers that could be set up, and says which are missing.
        let options = Options {
            allow_unconfined: true,
            ..Options::default()
        };
        let inst = fmu
            .instantiate(Interface::CoSimulation, &w, options)
            .expect("instantiate unconfined");
        let c = inst.confinement().clone();
        assert!(
            c.missing.iter().any(|m| m.starts_with("namespaces")),
            "{c:?}"
        );
        assert!(c.layers.iter().any(|l| l.starts_with("seccomp:")), "{c:?}");
        let log = settled(&inst);
        // Still no process and no socket (seccomp), even unconfined.
        for attempt in [
            "fork a process",
            "execve /bin/sh",
            "open an internet socket",
        ] {
            let line = log.lines().find(|l| l.contains(attempt)).unwrap_or("");
            assert!(line.ends_with(": blocked"), "{attempt}: {line}\n{log}");
        }
        // What the namespaces and Landlock withhold, it reaches: the attempts are real.
        let read = log
            .lines()
            .find(|l| l.contains("read the secret named at build time"))
            .unwrap_or("");
        assert!(read.ends_with(": BREACH"), "{read}\n{log}");
        let _ = std::fs::remove_file(dir.path().join("planted-by-fmu.txt"));
    });
}

#[test]
fn the_commands_deadline_ends_a_call_that_each_call_limit_would_allow() {
    let dir = tempfile::tempdir().expect("tempdir");
    let fmu = Fmu::open(&sei_fmu_testkit::faulty_fmu(dir.path())).expect("open");
    let options = Options {
        timeout: Duration::from_secs(600),
        deadline: Instant::now().checked_add(Duration::from_millis(1500)),
        ..Options::default()
    };
    let mut inst = fmu
        .instantiate(Interface::CoSimulation, &worker(), options)
        .expect("instantiate");
    let fault = fmu.description.variable("fault").expect("fault").clone();
    let t0 = Instant::now();
    let r = (|| {
        inst.set_variable(&fault, &[2.0])?;
        inst.setup(0.0, Some(1.0), None)?;
        inst.enter_initialization()?;
        inst.exit_initialization()?;
        inst.do_step(0.0, 0.1)
    })();
    let e = r.expect_err("the hang ends at the deadline");
    assert!(matches!(e, FmiError::Deadline { .. }), "{e}");
    assert!(e.to_string().contains("--fmu-deadline"), "{e}");
    assert!(t0.elapsed() < Duration::from_secs(10));
}
