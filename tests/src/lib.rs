//! End-to-end tests live in `tests/tests/`; this library holds what they share: running the
//! workspace's binaries as a user would.

use std::path::{Path, PathBuf};
use std::process::Command;

/// A workspace binary: they sit next to the test executable's `deps/` directory.
pub fn exe(name: &str) -> PathBuf {
    let me = std::env::current_exe().unwrap();
    let dir = me.parent().and_then(Path::parent).unwrap();
    let p = dir.join(name);
    assert!(
        p.exists(),
        "{} not built: run `cargo test --workspace`, which builds every binary",
        p.display()
    );
    p
}

/// Runs a binary: (exit code, stdout, stderr).
pub fn run(bin: &str, args: &[&str]) -> (i32, String, String) {
    let o = Command::new(exe(bin)).args(args).output().unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into(),
        String::from_utf8_lossy(&o.stderr).into(),
    )
}

/// Runs a binary that must succeed; its stdout.
pub fn ok(bin: &str, args: &[&str]) -> String {
    let (code, out, err) = run(bin, args);
    assert_eq!(code, 0, "{bin} {args:?}: {err}");
    out
}

/// A path as &str.
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Runs a binary in `cwd` with a deadline: (exit code, stderr). A hang fails the test
/// instead of hanging it; a process killed by a signal has the code `None`.
pub fn run_within(
    bin: &str,
    args: &[&str],
    cwd: Option<&Path>,
    limit: std::time::Duration,
) -> (Option<i32>, String) {
    use std::io::Read;
    let mut cmd = Command::new(exe(bin));
    cmd.args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped());
    if let Some(d) = cwd {
        cmd.current_dir(d);
    }
    let mut child = cmd.spawn().unwrap();
    let t0 = std::time::Instant::now();
    let status = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break st;
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            panic!("{bin} {args:?} still running after {limit:?}");
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    };
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = e.read_to_string(&mut err);
    }
    (status.code(), err)
}
