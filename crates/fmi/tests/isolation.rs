//! An FMU's native code runs in a worker process: its crash, hang, error status or memory
//! blow-up is a reported failure that names the FMU and the call, and this process goes on.
//! The subject is the toolkit's own faulty FMU (`sei-fmu-testkit/c/faulty.c`).

use sei_fmi::description::Interface;
use sei_fmi::{FmiError, Fmu, Options, Worker};
use std::time::{Duration, Instant};

fn worker() -> Worker {
    Worker::program(env!("CARGO_BIN_EXE_sei-fmu-worker").into())
}

/// Instantiate the faulty FMU with `fault`, initialise it and take one step of 0.1 s.
fn step_with(fault: f64, options: Options) -> (Result<f64, FmiError>, String) {
    let dir = tempfile::tempdir().expect("tempdir");
    let fmu = Fmu::open(&sei_fmu_testkit::faulty_fmu(dir.path())).expect("open");
    let mut inst = fmu
        .instantiate(Interface::CoSimulation, &worker(), options)
        .expect("instantiate");
    let fault_var = fmu.description.variable("fault").expect("fault").clone();
    let x = fmu.description.variable("x").expect("x").clone();
    let r = (|| {
        inst.set_variable(&fault_var, &[fault])?;
        inst.setup(0.0, Some(1.0), None)?;
        inst.enter_initialization()?;
        inst.exit_initialization()?;
        inst.do_step(0.0, 0.1)?;
        Ok(inst.get_real(&[x.vr], 1)?[0])
    })();
    // The FMU's writes reach the log through a pipe and a reader thread, independently of
    // the replies: give them up to 2 s to arrive.
    let t0 = Instant::now();
    let mut log = inst.log();
    while !log.contains("faulty: step") && t0.elapsed() < Duration::from_secs(2) {
        std::thread::sleep(Duration::from_millis(10));
        log = inst.log();
    }
    (r, log)
}

#[test]
fn a_well_behaved_step_is_not_confused_by_the_fmus_writes_to_standard_output() {
    let (r, log) = step_with(0.0, Options::default());
    // x' = -x by one Euler step of 0.1 from 1.
    assert_eq!(r.expect("step"), 0.9);
    // The FMU's printf went to the log, not into the protocol.
    assert!(log.contains("faulty: step"), "{log}");
}

#[test]
fn a_segmentation_fault_is_reported_as_a_crash_in_do_step() {
    let (r, _) = step_with(1.0, Options::default());
    let e = r.expect_err("must fail");
    let msg = e.to_string();
    assert!(matches!(e, FmiError::Crashed { .. }), "{msg}");
    assert!(
        msg.contains("faulty.fmu")
            && msg.contains("fmi2DoStep(t = 0, h = 0.1)")
            && msg.contains("SIGSEGV"),
        "{msg}"
    );
    assert_eq!(e.exit() as i32, 4);
}

#[test]
fn a_hang_is_killed_at_the_timeout_and_reported() {
    let options = Options {
        timeout: Duration::from_millis(500),
        ..Options::default()
    };
    let t0 = Instant::now();
    let (r, _) = step_with(2.0, options);
    let e = r.expect_err("must fail");
    let msg = e.to_string();
    assert!(matches!(e, FmiError::Timeout { .. }), "{msg}");
    assert!(msg.contains("fmi2DoStep") && msg.contains("0.5 s"), "{msg}");
    assert!(t0.elapsed() < Duration::from_secs(20));
}

#[test]
fn an_error_status_is_reported_with_the_fmus_log() {
    let (r, _) = step_with(3.0, Options::default());
    let e = r.expect_err("must fail");
    let msg = e.to_string();
    assert!(matches!(e, FmiError::Call { .. }), "{msg}");
    assert!(
        msg.contains("fmi2DoStep")
            && msg.contains("returned Error")
            && msg.contains("the solver diverged"),
        "{msg}"
    );
}

#[test]
fn a_memory_blow_up_stops_at_the_workers_limit() {
    let options = Options {
        memory_limit: Some(512 << 20),
        ..Options::default()
    };
    let (r, _) = step_with(4.0, options);
    let e = r.expect_err("must fail");
    let msg = e.to_string();
    // malloc fails at the limit and the FMU aborts: a crash in the call, not in this process.
    assert!(matches!(e, FmiError::Crashed { .. }), "{msg}");
    assert!(msg.contains("fmi2DoStep"), "{msg}");
    // The limit is named, as what such a death may be.
    assert!(msg.contains("address-space limit (512 MiB)"), "{msg}");
}

#[test]
fn an_fmu_without_this_platforms_binary_is_refused_with_the_reason() {
    let dir = tempfile::tempdir().expect("tempdir");
    let lib = dir.path().join("faulty.so");
    std::fs::write(&lib, b"not a library").expect("write");
    let xml = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fmu-testkit/c/faulty.xml");
    let fmu_path = dir.path().join("win-only.fmu");
    sei_fmu_testkit::pack(
        &fmu_path,
        &[
            ("modelDescription.xml".into(), xml),
            ("binaries/win64/faulty.dll".into(), lib),
        ],
    );
    let fmu = Fmu::open(&fmu_path).expect("open");
    let e = fmu
        .instantiate(Interface::CoSimulation, &worker(), Options::default())
        .err()
        .expect("refused");
    let msg = e.to_string();
    assert!(
        msg.contains("binaries/linux64/faulty.so is missing") && msg.contains("win64"),
        "{msg}"
    );
    assert_eq!(e.exit() as i32, 3);
    let e = fmu
        .instantiate(Interface::ModelExchange, &worker(), Options::default())
        .err()
        .expect("refused");
    assert!(
        e.to_string().contains("does not implement model exchange"),
        "{e}"
    );
}

#[test]
fn archives_that_escape_their_directory_or_are_not_zips_are_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let evil = dir.path().join("evil.fmu");
    let payload = dir.path().join("p");
    std::fs::write(&payload, b"x").expect("write");
    sei_fmu_testkit::pack(&evil, &[("../outside.txt".into(), payload)]);
    let e = Fmu::open(&evil).expect_err("refused");
    assert!(
        e.to_string().contains("leaves the archive's directory"),
        "{e}"
    );
    let not_zip = dir.path().join("plain.fmu");
    std::fs::write(&not_zip, b"<fmiModelDescription/>").expect("write");
    let e = Fmu::open(&not_zip).expect_err("refused");
    assert!(e.to_string().contains("not a zip archive"), "{e}");
}

#[test]
fn an_archive_with_two_entries_of_one_name_is_refused() {
    // Which of two modelDescription.xml an importer reads (or which binary it runs) would be
    // its own choice: the last, here, before this check.
    let dir = tempfile::tempdir().expect("tempdir");
    let two = dir.path().join("two.fmu");
    sei_fmu_testkit::pack_raw(
        &two,
        &[
            ("modelDescription.xml", b"<fmiModelDescription/>"),
            ("binaries/linux64/x.so", b"x"),
            ("modelDescription.xml", b"<other/>"),
        ],
    );
    let e = Fmu::open(&two).expect_err("refused");
    assert!(
        e.to_string()
            .contains("directory lists two entries of one name"),
        "{e}"
    );
    // The same archive with distinct names is read (the writer is sound).
    let one = dir.path().join("one.fmu");
    sei_fmu_testkit::pack_raw(&one, &[("binaries/linux64/x.so", b"x")]);
    let e = Fmu::open(&one).expect_err("no description");
    assert!(e.to_string().contains("every FMU has one"), "{e}");
}

#[test]
fn one_fmu_opened_twice_is_unpacked_and_parsed_once_while_in_use() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = sei_fmu_testkit::faulty_fmu(dir.path());
    let a = Fmu::open(&path).expect("open");
    let b = Fmu::open(&path).expect("open again");
    assert!(std::sync::Arc::ptr_eq(&a, &b));
    drop((a, b));
    // Changed bytes at the same path: opened anew.
    let c = Fmu::open(&path).expect("open");
    sei_fmu_testkit::pack(
        &path,
        &[(
            "modelDescription.xml".into(),
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fmu-testkit/c/faulty.xml"),
        )],
    );
    let d = Fmu::open(&path).expect("open changed");
    assert!(!std::sync::Arc::ptr_eq(&c, &d));
    assert_ne!(c.sha256(), d.sha256());
}

/// `resources/` is checked when the archive is opened and written out only when it is
/// first asked for (an instance's start): from the same bytes, so an archive changed on
/// disk in between is refused, unless its bytes were pinned in memory first
/// (`sei_io::pinned`), which then serve.
#[test]
fn resources_are_unpacked_when_first_needed_from_the_bytes_opened() {
    use sei_fmi::archive::{unpack, ArchiveLimits};
    let dir = tempfile::tempdir().expect("tempdir");
    let fmu = dir.path().join("r.fmu");
    let pack = |data: &[u8]| {
        sei_fmu_testkit::pack_raw(
            &fmu,
            &[
                ("modelDescription.xml", b"<fmiModelDescription/>"),
                ("resources/table.csv", data),
            ],
        )
    };
    pack(b"1,2,3\n");
    let u = unpack(&fmu, ArchiveLimits::default()).expect("unpack");
    let table = u.root().join("resources/table.csv");
    assert!(u.root().join("modelDescription.xml").is_file());
    assert!(!table.exists(), "resources/ is not written out at open");
    u.resources().expect("resources");
    assert_eq!(std::fs::read(&table).expect("table"), b"1,2,3\n");
    u.resources().expect("a second call does nothing");
    // Changed on disk between open and start: refused.
    let u = unpack(&fmu, ArchiveLimits::default()).expect("unpack");
    pack(b"9,9,9\n");
    let e = u.resources().expect_err("changed");
    assert!(
        e.to_string()
            .contains("changed on disk since it was opened"),
        "{e}"
    );
    // Pinned first: the pinned bytes serve, whatever the file holds now.
    let mut pins = sei_io::pinned::Pins::new();
    pins.pin(&fmu, 1 << 20).expect("pin");
    let u = unpack(&fmu, ArchiveLimits::default()).expect("unpack");
    pack(b"0,0,0\n");
    u.resources().expect("resources from the pinned bytes");
    assert_eq!(
        std::fs::read(u.root().join("resources/table.csv")).expect("table"),
        b"9,9,9\n"
    );
    drop(pins);
}
