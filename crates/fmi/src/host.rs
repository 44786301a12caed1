//! The importer's side: an [`Fmu`] (an unpacked archive and its model description) and an
//! [`Instance`] of it running in a worker process. Every FMI call is a request to the
//! worker with a deadline; a worker that dies is reported as a crash in that call, one that
//! misses the deadline is killed and reported as a hang.

use crate::archive::{unpack, ArchiveLimits, Unpacked};
use crate::description::{parse, Description, Interface, Type, Variable, Version};
use crate::error::{FmiError, Result};
use crate::protocol::{from_bits, to_bits, Reply, Request};
use crate::worker::WORKER_FLAG;
use std::ffi::OsString;
use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// Longest reply line read from a worker (bytes): a co-simulation run of 10⁶ steps of two
/// outputs is about 45 MB.
pub const MAX_REPLY: u64 = 256 << 20;

/// Kill a worker and every process of its group.
fn kill_group(child: &mut Child) {
    // SAFETY: a signal to the worker's own process group (it is its leader).
    unsafe {
        libc::kill(-(child.id() as libc::pid_t), libc::SIGKILL);
    }
    let _ = child.kill();
    let _ = child.wait();
}

static DEFAULT_WORKER: std::sync::OnceLock<Worker> = std::sync::OnceLock::new();

/// How to start a worker process.
#[derive(Clone, Debug)]
pub struct Worker {
    program: PathBuf,
    args: Vec<OsString>,
}

impl Worker {
    /// This program, started again with [`WORKER_FLAG`] (the toolkit's tools call
    /// [`crate::worker::serve_if_asked`] first thing). The environment variable
    /// `SEI_FMU_WORKER`, if set, names a worker program to use instead.
    pub fn this_program() -> Result<Worker> {
        if let Some(p) = std::env::var_os("SEI_FMU_WORKER") {
            return Ok(Worker::program(PathBuf::from(p)));
        }
        if let Some(w) = DEFAULT_WORKER.get() {
            return Ok(w.clone());
        }
        let exe = std::env::current_exe().map_err(|e| FmiError::Worker {
            detail: format!("cannot locate this program to start a worker: {e}"),
        })?;
        Ok(Worker {
            program: exe,
            args: vec![WORKER_FLAG.into()],
        })
    }

    /// A dedicated worker program (`sei-fmu-worker`).
    pub fn program(path: PathBuf) -> Worker {
        Worker {
            program: path,
            args: Vec::new(),
        }
    }

    /// A worker program started through a wrapper: `program` run with `args`, to which the
    /// worker's own arguments are appended (the last of `args` names the worker).
    pub fn wrapped(program: PathBuf, args: Vec<OsString>) -> Worker {
        Worker { program, args }
    }

    /// One of the toolkit's tools (`grid-sim`, `gain-cert`), started with [`WORKER_FLAG`].
    pub fn tool(path: PathBuf) -> Worker {
        Worker {
            program: path,
            args: vec![WORKER_FLAG.into()],
        }
    }

    /// The worker [`Worker::this_program`] gives (after `SEI_FMU_WORKER`) in a process that
    /// is not one of the toolkit's tools and cannot serve [`WORKER_FLAG`] itself: the
    /// Python extension, whose program is the interpreter. The first call wins.
    pub fn set_default(w: Worker) {
        let _ = DEFAULT_WORKER.set(w);
    }

    /// A worker program on `PATH`: `sei-fmu-worker`, else `grid-sim`, else `gain-cert`
    /// (`None`: none there).
    pub fn on_path() -> Option<Worker> {
        let path = std::env::var_os("PATH")?;
        for (name, dedicated) in [
            ("sei-fmu-worker", true),
            ("grid-sim", false),
            ("gain-cert", false),
        ] {
            for dir in std::env::split_paths(&path) {
                let p = dir.join(name);
                if p.is_file() {
                    return Some(if dedicated {
                        Worker::program(p)
                    } else {
                        Worker::tool(p)
                    });
                }
            }
        }
        None
    }
}

/// Limits on one instance's worker process.
#[derive(Clone, Copy, Debug)]
pub struct Options {
    /// Longest any single FMI call may take.
    pub timeout: Duration,
    /// Largest address space of the worker process (bytes), `None` for no limit; a hard
    /// limit set before the worker's `exec`.
    pub memory_limit: Option<u64>,
    /// When every call to every FMU of this command must have returned, counted across
    /// calls (`--fmu-deadline`); `None` for none.
    pub deadline: Option<std::time::Instant>,
    /// Load the FMU although a layer of the worker's confinement could not be set up
    /// (`--allow-unconfined-fmu`).
    pub allow_unconfined: bool,
    /// Most continuous states the FMU may have (its description's, and what
    /// `fmi3GetNumberOfContinuousStates` answers), checked before anything of that size is
    /// allocated: the command's `--max-states`.
    pub max_states: usize,
}

/// What a command sets once for all its FMUs (the tools' `--fmu-deadline` and
/// `--allow-unconfined-fmu`): [`Options::default`] takes it.
#[derive(Clone, Copy, Debug)]
pub struct Policy {
    /// See [`Options::deadline`].
    pub deadline: Option<std::time::Instant>,
    /// See [`Options::allow_unconfined`].
    pub allow_unconfined: bool,
    /// See [`Options::max_states`].
    pub max_states: usize,
}

impl Policy {
    /// From the tools' flags: `--fmu-deadline SECONDS` (in (0, 10⁶]; default
    /// [`DEFAULT_DEADLINE_SECONDS`]) counted from now, and `--allow-unconfined-fmu`.
    pub fn from_flags(
        deadline_seconds: Option<f64>,
        allow_unconfined: bool,
    ) -> std::result::Result<Policy, DeadlineError> {
        let s = deadline_seconds.unwrap_or(DEFAULT_DEADLINE_SECONDS);
        if !(s > 0.0 && s <= 1e6) {
            return Err(DeadlineError(s));
        }
        Ok(Policy {
            deadline: std::time::Instant::now().checked_add(Duration::from_secs_f64(s)),
            allow_unconfined: allow_unconfined || unconfined_allowed_by_environment(),
            max_states: DEFAULT_MAX_STATES,
        })
    }
}

/// `--fmu-deadline` out of its range.
#[derive(Clone, Copy, Debug, thiserror::Error)]
#[error("--fmu-deadline: {0} must be in (0, 1000000] seconds")]
pub struct DeadlineError(pub f64);

static POLICY: std::sync::OnceLock<Policy> = std::sync::OnceLock::new();

/// The default of every FMU's deadline, from the command's start (seconds): one hour.
pub const DEFAULT_DEADLINE_SECONDS: f64 = 3600.0;

/// Set the command's policy (the first call wins; a command sets it once, on parsing its
/// flags).
pub fn set_policy(p: Policy) {
    let _ = POLICY.set(p);
}

/// The environment variable that, set to `1`, has the effect of `--allow-unconfined-fmu`
/// for every command of the process (a CI host without user namespaces; `.ci/run` sets it
/// only there, with a warning).
pub const ALLOW_UNCONFINED_ENV: &str = "SEI_ALLOW_UNCONFINED_FMU";

/// Whether [`ALLOW_UNCONFINED_ENV`] is `1`.
pub fn unconfined_allowed_by_environment() -> bool {
    std::env::var_os(ALLOW_UNCONFINED_ENV).is_some_and(|v| v == "1")
}

/// The command's policy: as set, else a deadline of [`DEFAULT_DEADLINE_SECONDS`] from the
/// first FMU started, and confinement required (unless [`ALLOW_UNCONFINED_ENV`] says
/// otherwise).
pub fn policy() -> Policy {
    *POLICY.get_or_init(|| Policy {
        deadline: std::time::Instant::now()
            .checked_add(Duration::from_secs_f64(DEFAULT_DEADLINE_SECONDS)),
        allow_unconfined: unconfined_allowed_by_environment(),
        max_states: DEFAULT_MAX_STATES,
    })
}

impl Default for Options {
    /// 30 s a call (an inverter model's call takes micro- to milliseconds), a 4 GiB
    /// address space, and the command's [`Policy`].
    fn default() -> Self {
        let p = policy();
        Options {
            timeout: Duration::from_secs(30),
            memory_limit: Some(4 << 30),
            deadline: p.deadline,
            allow_unconfined: p.allow_unconfined,
            max_states: p.max_states,
        }
    }
}

/// [`Options::max_states`] by default: far above an inverter model (15 to 50 states), far
/// below what would exhaust memory in the dense linearisation ((n + 2)² reals).
pub const DEFAULT_MAX_STATES: usize = 2000;

impl Options {
    /// Refuse `n` states above [`Options::max_states`] (exit 6, naming the flag).
    pub fn check_states(&self, fmu: &Path, n: usize, said_by: &str) -> Result<()> {
        if n > self.max_states {
            return Err(FmiError::Limit {
                fmu: fmu.to_path_buf(),
                detail: format!(
                    "{said_by} {n} continuous states, above the limit of {} for an FMU (--max-states of gain-cert model, --fmu-max-states of grid-sim raise it)",
                    self.max_states
                ),
            });
        }
        Ok(())
    }
}

/// Limits set on the worker between `fork` and `exec`: hard, so that it cannot raise them.
fn limits_before_exec(memory: Option<u64>) -> std::io::Result<()> {
    let set = |res, v: u64| {
        let l = libc::rlimit {
            rlim_cur: v as libc::rlim_t,
            rlim_max: v as libc::rlim_t,
        };
        // SAFETY: setrlimit on the (forked, not yet exec'd) child.
        if unsafe { libc::setrlimit(res, &l) } != 0 {
            Err(std::io::Error::last_os_error())
        } else {
            Ok(())
        }
    }; // Every descriptor the tool holds but the three standard ones is closed by `exec`
       // (the standard library's own error pipe among them, as it expects):
       // `close_range(CLOSE_RANGE_CLOEXEC)` (Linux 5.11), else each descriptor below the
       // open-file limit marked close-on-exec (the worker closes what is left, too).
       // SAFETY: close_range, getrlimit and fcntl on the child's own descriptors.
    unsafe {
        if libc::syscall(libc::SYS_close_range, 3u32, u32::MAX, 4u32) != 0 {
            let mut l = libc::rlimit {
                rlim_cur: 0,
                rlim_max: 0,
            };
            libc::getrlimit(libc::RLIMIT_NOFILE, &mut l);
            let top = l.rlim_cur.min(1 << 20) as libc::c_int;
            for fd in 3..top {
                libc::fcntl(fd, libc::F_SETFD, libc::FD_CLOEXEC);
            }
        }
    }
    if let Some(b) = memory {
        set(libc::RLIMIT_AS, b)?;
    }
    set(libc::RLIMIT_CORE, 0)?;
    set(libc::RLIMIT_NOFILE, 1024)?;
    Ok(())
}

/// An unpacked FMU with its model description.
#[derive(Debug)]
pub struct Fmu {
    /// The model description.
    pub description: Description,
    unpacked: Unpacked,
}

/// The FMUs open in this process, by path and SHA-256: one unpacked copy and one parse
/// each, however many inverters or instances name it, while any of them holds it.
static OPENED: Mutex<Vec<(PathBuf, String, std::sync::Weak<Fmu>)>> = Mutex::new(Vec::new());

impl Fmu {
    /// Open (unpack and parse) an FMU file (shared: every [`Instance`] holds it). The same
    /// file, by path and by the SHA-256 of its bytes, already open in this process is not
    /// unpacked again.
    pub fn open(path: &Path) -> Result<Arc<Fmu>> {
        let sha = crate::archive::sha256_file(path).map_err(|e| FmiError::Archive {
            fmu: path.to_path_buf(),
            detail: e.to_string(),
        })?;
        if let Ok(mut opened) = OPENED.lock() {
            opened.retain(|(_, _, w)| w.strong_count() > 0);
            if let Some(f) = opened
                .iter()
                .find(|(p, h, _)| p == path && *h == sha)
                .and_then(|(_, _, w)| w.upgrade())
            {
                return Ok(f);
            }
        }
        let unpacked = unpack(path, ArchiveLimits::default())?;
        let description = parse(path, &unpacked.model_description)?;
        let f = Arc::new(Fmu {
            description,
            unpacked,
        });
        if let Ok(mut opened) = OPENED.lock() {
            opened.push((
                path.to_path_buf(),
                f.sha256().to_string(),
                Arc::downgrade(&f),
            ));
        }
        Ok(f)
    }

    /// The FMU file.
    pub fn path(&self) -> &Path {
        &self.unpacked.path
    }

    /// SHA-256 of the FMU file's bytes (hex).
    pub fn sha256(&self) -> &str {
        &self.unpacked.sha256
    }

    fn unsupported(&self, detail: String) -> FmiError {
        FmiError::Unsupported {
            fmu: self.path().to_path_buf(),
            detail,
        }
    }

    /// The shared library for `interface` on this platform, or why there is none.
    pub fn library(&self, interface: Interface) -> Result<PathBuf> {
        let d = &self.description;
        let info = d.interface(interface).ok_or_else(|| {
            self.unsupported(format!(
                "the FMU does not implement {} (it declares no <{}>)",
                match interface {
                    Interface::ModelExchange => "model exchange",
                    Interface::CoSimulation => "co-simulation",
                },
                interface.element()
            ))
        })?;
        if info.needs_execution_tool {
            return Err(self.unsupported(
                "the FMU needs an execution tool (needsExecutionTool=\"true\"): it runs only inside the tool that exported it".into(),
            ));
        }
        let platform = d.platform();
        let ext = match std::env::consts::OS {
            "macos" => "dylib",
            "windows" => "dll",
            _ => "so",
        };
        let lib = self
            .unpacked
            .root()
            .join("binaries")
            .join(platform)
            .join(format!("{}.{ext}", info.model_identifier));
        if lib.is_file() {
            return Ok(lib);
        }
        let present: Vec<String> = std::fs::read_dir(self.unpacked.root().join("binaries"))
            .map(|rd| {
                rd.filter_map(|e| e.ok())
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .collect()
            })
            .unwrap_or_default();
        Err(self.unsupported(format!(
            "no binary for this platform: binaries/{platform}/{}.{ext} is missing (the FMU has binaries for: {})",
            sei_io::text::line(&info.model_identifier),
            if present.is_empty() {
                "none (a source-only FMU; build it for this platform first)".to_string()
            } else {
                sei_io::text::line(&present.join(", ")).into_owned()
            }
        )))
    }

    /// Start a worker process and instantiate the FMU in it.
    pub fn instantiate(
        self: &Arc<Self>,
        interface: Interface,
        worker: &Worker,
        options: Options,
    ) -> Result<Instance> {
        let library = self.library(interface)?;
        self.unpacked.resources()?;
        let root = self.unpacked.root();
        let library = library
            .strip_prefix(&root)
            .unwrap_or(&library)
            .to_path_buf();
        use std::os::unix::process::CommandExt;
        let mut cmd = Command::new(&worker.program);
        cmd.args(&worker.args)
            .arg(crate::worker::ROOT_FLAG)
            .arg(&root);
        if options.allow_unconfined {
            cmd.arg(crate::worker::ALLOW_UNCONFINED_FLAG);
        }
        let memory = options.memory_limit;
        // SAFETY: the closure makes only async-signal-safe calls (setrlimit, close_range).
        unsafe {
            cmd.pre_exec(move || limits_before_exec(memory));
        }
        let mut child = cmd
            .env_clear()
            // A neutral working directory: the FMU's is the one its confinement makes.
            .current_dir("/")
            // Its own process group: a process the FMU starts is killed with it.
            .process_group(0)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| FmiError::Worker {
                detail: format!(
                    "cannot start {}: {e}{}",
                    sei_io::text::path(&worker.program),
                    if e.kind() == std::io::ErrorKind::NotFound {
                        " (an FMU runs isolated in the toolkit's worker: put sei-fmu-worker or grid-sim on PATH, or name sei-fmu-worker in SEI_FMU_WORKER)"
                    } else {
                        ""
                    }
                ),
            })?;
        let (Some(stdin), Some(stdout), Some(stderr)) =
            (child.stdin.take(), child.stdout.take(), child.stderr.take())
        else {
            let _ = child.kill();
            return Err(FmiError::Worker {
                detail: "the worker's pipes could not be opened".into(),
            });
        };
        let log = Arc::new(Mutex::new(String::new()));
        let log_w = Arc::clone(&log);
        std::thread::spawn(move || {
            let mut r = BufReader::new(stderr);
            let mut buf = [0u8; 4096];
            while let Ok(k) = r.read(&mut buf) {
                if k == 0 {
                    break;
                }
                if let Ok(mut l) = log_w.lock() {
                    l.push_str(&String::from_utf8_lossy(&buf[..k]));
                    // Keep the last 64 KiB.
                    if l.len() > 1 << 16 {
                        let cut = l.len() - (1 << 15);
                        let cut = (cut..l.len())
                            .find(|i| l.is_char_boundary(*i))
                            .unwrap_or(l.len());
                        l.drain(..cut);
                    }
                }
            }
        });
        let mut inst = Instance {
            fmu: Arc::clone(self),
            child,
            stdin,
            stdout: BufReader::new(stdout),
            log,
            options,
            alive: true,
            confinement: crate::confine::Confinement::default(),
        };
        let resources = root.join("resources");
        if !resources.is_dir() {
            use std::os::unix::fs::DirBuilderExt;
            let _ = std::fs::DirBuilder::new().mode(0o755).create(&resources);
        }
        let load = Request::Load {
            library,
            resources: PathBuf::from("resources"),
            version: self.description.version,
            interface,
            token: self.description.token.clone(),
            instance: self.description.model_name.clone(),
        };
        let call = load.call(self.description.version);
        match inst.call(load)? {
            // The worker's own word, checked again here (a foreign worker program).
            Reply::Loaded { confinement } if confinement.complete() || options.allow_unconfined => {
                inst.confinement = confinement;
                Ok(inst)
            }
            Reply::Loaded { confinement } | Reply::Unconfined { confinement } => {
                Err(FmiError::Unconfined {
                    fmu: self.path().to_path_buf(),
                    missing: confinement.missing,
                })
            }
            other => Err(inst.out_of_protocol(call, other)),
        }
    }
}

/// The result of a discrete-state update.
#[derive(Clone, Copy, Debug)]
pub struct Discrete {
    /// Another event iteration is needed.
    pub again: bool,
    /// The FMU asks to end the simulation.
    pub terminate: bool,
    /// The continuous states changed.
    pub states_changed: bool,
    /// The next time event.
    pub next_time: Option<f64>,
}

/// A request written to a worker, its reply not yet read.
pub struct Sent {
    req: Request,
    call: String,
    /// Reals the reply must hold (a batch).
    reals: usize,
}

/// Why no reply line came.
enum ReplyError {
    /// The call's own time limit passed.
    Timeout,
    /// The command's deadline passed.
    Deadline,
    Closed,
}

/// One FMU instance, alive in its worker process.
pub struct Instance {
    fmu: Arc<Fmu>,
    child: Child,
    stdin: ChildStdin,
    /// The worker's replies, read here with a deadline (`poll(2)`), no relay thread.
    stdout: BufReader<ChildStdout>,
    log: Arc<Mutex<String>>,
    options: Options,
    alive: bool,
    confinement: crate::confine::Confinement,
}

impl Instance {
    /// The layers of confinement the FMU runs in (and those missing, when it was allowed
    /// to run without them).
    pub fn confinement(&self) -> &crate::confine::Confinement {
        &self.confinement
    }

    /// The FMU this instance runs.
    pub fn fmu(&self) -> &Fmu {
        &self.fmu
    }

    /// What the FMU (and its worker) wrote to standard error so far (last 32–64 KiB).
    pub fn log(&self) -> String {
        self.log.lock().map(|l| l.clone()).unwrap_or_default()
    }

    fn path(&self) -> PathBuf {
        self.fmu.path().to_path_buf()
    }

    /// The log after a failed call: the FMU writes its messages to standard error before
    /// the worker replies, but the thread that reads them may not have them yet.
    /// (At least 20 ms, then until it stops growing for 10 ms, at most 250 ms.)
    fn settled_log(&self) -> String {
        std::thread::sleep(Duration::from_millis(20));
        let t0 = std::time::Instant::now();
        let mut log = self.log();
        while t0.elapsed() < Duration::from_millis(230) {
            std::thread::sleep(Duration::from_millis(10));
            let now = self.log();
            if now.len() == log.len() {
                return now;
            }
            log = now;
        }
        log
    }

    fn died(&mut self, call: String) -> FmiError {
        self.alive = false;
        // Its reply stream ended: it has exited, or it spoke out of protocol and is killed.
        std::thread::sleep(Duration::from_millis(20));
        let how = match self.child.try_wait() {
            Ok(Some(s)) => describe_exit(s, self.options.memory_limit),
            _ => {
                kill_group(&mut self.child);
                "its reply stream ended out of protocol (the worker was killed)".to_string()
            }
        };
        FmiError::Crashed {
            fmu: self.path(),
            call,
            how,
            log: self.settled_log(),
        }
    }

    fn call(&mut self, req: Request) -> Result<Reply> {
        let sent = self.send(req)?;
        self.receive(sent)
    }

    /// Writes a request to the worker (one line, one write); [`Instance::receive`] waits
    /// for its reply. Between the two the worker runs: requests to several instances sent
    /// first and received after run in parallel.
    fn send(&mut self, req: Request) -> Result<Sent> {
        let call = req.call(self.fmu.description.version);
        if !self.alive {
            return Err(FmiError::Worker {
                detail: format!("{call}: the FMU's process is no longer running"),
            });
        }
        let mut text = serde_json::to_string(&req).map_err(|e| FmiError::Worker {
            detail: format!("{call}: {e}"),
        })?;
        text.push('\n');
        if self
            .stdin
            .write_all(text.as_bytes())
            .and_then(|_| self.stdin.flush())
            .is_err()
        {
            return Err(self.died(call));
        }
        Ok(Sent {
            req,
            call,
            reals: 0,
        })
    }

    /// The reply to a request [`Instance::send`] wrote, within the call's deadline.
    fn receive(&mut self, sent: Sent) -> Result<Reply> {
        let Sent { req, mut call, .. } = sent;
        let version = self.fmu.description.version;
        match self.read_reply() {
            Ok(line) => {
                let mut reply: Reply =
                    serde_json::from_str(&line).map_err(|e| FmiError::Worker {
                        detail: format!("{call}: unreadable reply: {e}"),
                    })?;
                // A batch's failure is the failure of the one call that made it.
                if let (Reply::BatchFailed { index, reply: r }, Request::Batch(calls)) =
                    (&reply, &req)
                {
                    if let Some(c) = calls.get(*index) {
                        call = c.call(version);
                        reply = (**r).clone();
                    }
                }
                match reply {
                    Reply::Failed { status } => Err(FmiError::Call {
                        fmu: self.path(),
                        call,
                        status,
                        log: self.settled_log(),
                    }),
                    Reply::Refused { detail } => Err(FmiError::Unsupported {
                        fmu: self.path(),
                        detail: format!(
                            "{call}: {detail}{}",
                            crate::error::log_tail(&self.settled_log())
                        ),
                    }),
                    other => Ok(other),
                }
            }
            Err(ReplyError::Timeout) => {
                kill_group(&mut self.child);
                self.alive = false;
                Err(FmiError::Timeout {
                    fmu: self.path(),
                    call,
                    seconds: self.options.timeout.as_secs_f64(),
                })
            }
            Err(ReplyError::Deadline) => {
                kill_group(&mut self.child);
                self.alive = false;
                Err(FmiError::Deadline {
                    fmu: self.path(),
                    call,
                })
            }
            Err(ReplyError::Closed) => Err(self.died(call)),
        }
    }

    /// [`Instance::batch`] in two halves: the calls are written now, and
    /// [`Instance::batch_receive`] reads their reals (`n`), so that several instances
    /// work at once.
    pub fn batch_send(&mut self, calls: Vec<Request>, n: usize) -> Result<Sent> {
        let mut sent = self.send(Request::Batch(calls))?;
        sent.reals = n;
        Ok(sent)
    }

    /// The reals of a batch [`Instance::batch_send`] wrote.
    pub fn batch_receive(&mut self, sent: Sent) -> Result<Vec<f64>> {
        let (call, n) = (sent.call.clone(), sent.reals);
        match self.receive(sent)? {
            Reply::Reals(v) if v.len() == n => Ok(from_bits(&v)),
            other => Err(self.out_of_protocol(call, other)),
        }
    }

    /// One reply line, within the call's deadline. A line is bounded ([`MAX_REPLY`]: the
    /// worker's memory limit does not hold in this process); a longer one, invalid UTF-8
    /// or the end of the stream is `Closed` (the worker is then killed).
    fn read_reply(&mut self) -> std::result::Result<String, ReplyError> {
        use std::os::fd::AsRawFd;
        let now = std::time::Instant::now();
        let call_end = now.checked_add(self.options.timeout);
        let (deadline, why) = match (call_end, self.options.deadline) {
            (Some(c), Some(d)) if d < c => (d, ReplyError::Deadline),
            (Some(c), _) => (c, ReplyError::Timeout),
            (None, Some(d)) => (d, ReplyError::Deadline),
            (None, None) => (now + Duration::from_secs(86_400 * 365), ReplyError::Timeout),
        };
        let mut line = Vec::new();
        loop {
            let avail = self.stdout.buffer();
            if let Some(i) = avail.iter().position(|&b| b == b'\n') {
                line.extend_from_slice(&avail[..=i]);
                self.stdout.consume(i + 1);
                return String::from_utf8(line).map_err(|_| ReplyError::Closed);
            }
            line.extend_from_slice(avail);
            let n = avail.len();
            self.stdout.consume(n);
            if line.len() as u64 > MAX_REPLY {
                return Err(ReplyError::Closed);
            }
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                return Err(why);
            }
            let mut fd = libc::pollfd {
                fd: self.stdout.get_ref().as_raw_fd(),
                events: libc::POLLIN,
                revents: 0,
            };
            let ms = left.as_millis().clamp(1, i32::MAX as u128) as i32;
            // SAFETY: one valid pollfd for the duration of the call.
            let r = unsafe { libc::poll(&mut fd, 1, ms) };
            if r < 0 {
                if std::io::Error::last_os_error().kind() == std::io::ErrorKind::Interrupted {
                    continue;
                }
                return Err(ReplyError::Closed);
            }
            if r == 0 {
                continue; // the deadline is checked above
            }
            match self.stdout.fill_buf() {
                Ok([]) | Err(_) => return Err(ReplyError::Closed),
                Ok(_) => {}
            }
        }
    }

    fn done(&mut self, req: Request) -> Result<()> {
        self.call(req).map(|_| ())
    }

    fn reals(&mut self, req: Request, n: usize) -> Result<Vec<f64>> {
        let call = req.call(self.fmu.description.version);
        match self.call(req)? {
            Reply::Reals(v) if v.len() == n => Ok(from_bits(&v)),
            other => Err(self.out_of_protocol(call, other)),
        }
    }

    fn out_of_protocol(&self, call: String, r: Reply) -> FmiError {
        FmiError::Worker {
            detail: format!("{call}: unexpected reply {r:?}"),
        }
    }

    /// Experiment start, stop and tolerance (before initialisation).
    pub fn setup(&mut self, start: f64, stop: Option<f64>, tolerance: Option<f64>) -> Result<()> {
        self.done(Request::Setup {
            start,
            stop,
            tolerance,
        })
    }
    /// Enter (`true`) or leave configuration mode (FMI 3.0; structural parameters).
    pub fn configuration(&mut self, enter: bool) -> Result<()> {
        self.done(if enter {
            Request::EnterConfiguration
        } else {
            Request::ExitConfiguration
        })
    }
    /// Enter initialisation mode.
    pub fn enter_initialization(&mut self) -> Result<()> {
        self.done(Request::EnterInitialization)
    }
    /// Exit initialisation mode.
    pub fn exit_initialization(&mut self) -> Result<()> {
        self.done(Request::ExitInitialization)
    }
    /// Set reals (all elements of array variables, in order).
    pub fn set_real(&mut self, vrs: &[u32], values: &[f64]) -> Result<()> {
        self.done(Request::SetReal {
            vrs: vrs.to_vec(),
            values: to_bits(values),
        })
    }
    /// Get `count` reals.
    pub fn get_real(&mut self, vrs: &[u32], count: usize) -> Result<Vec<f64>> {
        self.reals(
            Request::GetReal {
                vrs: vrs.to_vec(),
                count,
            },
            count,
        )
    }
    /// Get a real or integer variable's `count` elements as reals.
    pub fn get_variable(&mut self, v: &Variable, count: usize) -> Result<Vec<f64>> {
        match v.ty {
            Type::Real if v.type_name == "Float32" => self.reals(
                Request::GetFloat32 {
                    vrs: vec![v.vr],
                    count,
                },
                count,
            ),
            Type::Real => self.get_real(&[v.vr], count),
            Type::Integer => {
                let type_name = match self.fmu.description.version {
                    Version::Fmi2 => "Integer".to_string(),
                    // FMI 3.0 reads and writes enumerations as Int64 (§2.4.7.4).
                    Version::Fmi3 if v.type_name == "Enumeration" => "Int64".to_string(),
                    Version::Fmi3 => v.type_name.clone(),
                };
                let req = Request::GetInteger {
                    type_name,
                    vrs: vec![v.vr],
                    count,
                };
                let call = req.call(self.fmu.description.version);
                match self.call(req)? {
                    Reply::Integers(x) if x.len() == count => {
                        Ok(x.into_iter().map(|i| i as f64).collect())
                    }
                    other => Err(self.out_of_protocol(call, other)),
                }
            }
            _ => Err(FmiError::Value {
                fmu: self.path(),
                name: v.name.clone(),
                detail: format!(
                    "variables of type {} cannot be read as numbers",
                    v.type_name
                ),
            }),
        }
    }

    /// Set a variable from reals: a real, an integer (the values must be integral) or a
    /// boolean (0 or 1). `values` holds all its elements.
    pub fn set_variable(&mut self, v: &Variable, values: &[f64]) -> Result<()> {
        let bad = |detail: String| FmiError::Value {
            fmu: self.path(),
            name: v.name.clone(),
            detail,
        };
        match v.ty {
            Type::Real if v.type_name == "Float32" => self.done(Request::SetFloat32 {
                vrs: vec![v.vr],
                values: to_bits(values),
            }),
            Type::Real => self.set_real(&[v.vr], values),
            Type::Integer => {
                let ints = values
                    .iter()
                    .map(|x| {
                        (x.fract() == 0.0 && x.abs() < 1e18)
                            .then_some(*x as i128)
                            .ok_or_else(|| bad(format!("{x} is not an integer")))
                    })
                    .collect::<Result<Vec<_>>>()?;
                let type_name = match self.fmu.description.version {
                    Version::Fmi2 => "Integer".to_string(),
                    // FMI 3.0 reads and writes enumerations as Int64 (§2.4.7.4).
                    Version::Fmi3 if v.type_name == "Enumeration" => "Int64".to_string(),
                    Version::Fmi3 => v.type_name.clone(),
                };
                self.done(Request::SetInteger {
                    type_name,
                    vrs: vec![v.vr],
                    values: ints,
                })
            }
            Type::Boolean => {
                let b = values
                    .iter()
                    .map(|x| match *x {
                        0.0 => Ok(false),
                        1.0 => Ok(true),
                        _ => Err(bad(format!("{x} is not a boolean (0 or 1)"))),
                    })
                    .collect::<Result<Vec<_>>>()?;
                self.done(Request::SetBoolean {
                    vrs: vec![v.vr],
                    values: b,
                })
            }
            Type::Other => Err(bad(format!(
                "variables of type {} cannot be set",
                v.type_name
            ))),
        }
    }
    /// One co-simulation step from `t` to `t + h`; true if the FMU asks to end.
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<bool> {
        let req = Request::DoStep { t, h };
        let call = req.call(self.fmu.description.version);
        match self.call(req)? {
            Reply::Step { terminate } => Ok(terminate),
            other => Err(self.out_of_protocol(call, other)),
        }
    }
    /// A co-simulation run in one request (see [`Request::Run`]): `u` holds one row of
    /// `inputs.len()` values a step; returns the outputs of the steps from `record_from` on,
    /// rows concatenated.
    pub fn run(
        &mut self,
        inputs: &[u32],
        u: &[f64],
        t0: f64,
        h: f64,
        outputs: &[u32],
        record_from: usize,
    ) -> Result<Vec<f64>> {
        if inputs.is_empty() || u.len() % inputs.len() != 0 {
            return Err(FmiError::Worker {
                detail: "a run needs at least one input and whole rows of input values".into(),
            });
        }
        let steps = u.len() / inputs.len();
        let n = steps.saturating_sub(record_from) * outputs.len();
        self.reals(
            Request::Run {
                inputs: inputs.to_vec(),
                u: to_bits(u),
                t0,
                h,
                outputs: outputs.to_vec(),
                record_from,
            },
            n,
        )
    }
    /// Set the time (model exchange).
    pub fn set_time(&mut self, t: f64) -> Result<()> {
        self.done(Request::SetTime { t })
    }
    /// Set the continuous states.
    pub fn set_states(&mut self, x: &[f64]) -> Result<()> {
        self.done(Request::SetStates { x: to_bits(x) })
    }
    /// Get the `n` continuous states.
    pub fn get_states(&mut self, n: usize) -> Result<Vec<f64>> {
        self.reals(Request::GetStates { n }, n)
    }
    /// Get the `n` state derivatives.
    pub fn get_derivatives(&mut self, n: usize) -> Result<Vec<f64>> {
        self.reals(Request::GetDerivatives { n }, n)
    }
    /// Get the `n` event indicators.
    pub fn get_event_indicators(&mut self, n: usize) -> Result<Vec<f64>> {
        self.reals(Request::GetEventIndicators { n }, n)
    }
    /// The number of continuous states: FMI 3.0 asks the FMU, FMI 2.0 counts the model
    /// description's derivatives.
    ///
    /// Either count is checked against [`Options::max_states`] before it is returned.
    pub fn number_of_states(&mut self) -> Result<usize> {
        let path = self.path();
        match self.fmu.description.version {
            Version::Fmi2 => {
                let n = self.fmu.description.derivatives.len();
                self.options
                    .check_states(&path, n, "modelDescription.xml declares")?;
                Ok(n)
            }
            Version::Fmi3 => match self.call(Request::NumberOfStates)? {
                Reply::Count(n) => {
                    self.options.check_states(
                        &path,
                        n,
                        "fmi3GetNumberOfContinuousStates reports",
                    )?;
                    Ok(n)
                }
                other => Err(self.out_of_protocol("fmi3GetNumberOfContinuousStates".into(), other)),
            },
        }
    }
    /// Enter event mode.
    pub fn enter_event_mode(&mut self) -> Result<()> {
        self.done(Request::EnterEventMode)
    }
    /// One discrete-state update (event iteration).
    pub fn update_discrete_states(&mut self) -> Result<Discrete> {
        match self.call(Request::UpdateDiscreteStates)? {
            Reply::Discrete {
                again,
                terminate,
                states_changed,
                next_time,
            } => Ok(Discrete {
                again,
                terminate,
                states_changed,
                next_time,
            }),
            other => Err(self.out_of_protocol("UpdateDiscreteStates".into(), other)),
        }
    }
    /// Enter continuous-time mode.
    pub fn enter_continuous_time_mode(&mut self) -> Result<()> {
        self.done(Request::EnterContinuousTimeMode)
    }
    /// Report a completed integrator step: (enter event mode, terminate).
    pub fn completed_integrator_step(&mut self) -> Result<(bool, bool)> {
        match self.call(Request::CompletedIntegratorStep)? {
            Reply::Completed {
                enter_event,
                terminate,
            } => Ok((enter_event, terminate)),
            other => Err(self.out_of_protocol("CompletedIntegratorStep".into(), other)),
        }
    }
    /// Several calls in one exchange with the worker ([`Request::Batch`]): the reals of
    /// those that return some, concatenated (`n` in all). A failure names its call.
    pub fn batch(&mut self, calls: Vec<Request>, n: usize) -> Result<Vec<f64>> {
        self.reals(Request::Batch(calls), n)
    }
    /// Directional derivative of `unknowns` with respect to `knowns` along `seed`.
    pub fn directional_derivative(
        &mut self,
        unknowns: &[u32],
        knowns: &[u32],
        seed: &[f64],
    ) -> Result<Vec<f64>> {
        self.reals(
            Request::DirectionalDerivative {
                unknowns: unknowns.to_vec(),
                knowns: knowns.to_vec(),
                seed: to_bits(seed),
            },
            unknowns.len(),
        )
    }
    /// Terminate, free the instance and wait for the worker to exit.
    pub fn finish(mut self) -> Result<()> {
        self.done(Request::Terminate)?;
        self.done(Request::Free)?;
        // The FMU's unloading runs its destructors: bounded by the call deadline too.
        let t0 = std::time::Instant::now();
        while t0.elapsed() < self.options.timeout {
            if let Ok(Some(_)) = self.child.try_wait() {
                self.alive = false;
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        kill_group(&mut self.child);
        self.alive = false;
        Ok(())
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        if self.alive {
            kill_group(&mut self.child);
        }
    }
}

/// How the worker ended, for an error; `memory_limit`: its address-space limit, named for
/// the signals an allocation failing at that limit ends a process with (the tool cannot
/// tell that death from another of the same signal).
fn describe_exit(s: std::process::ExitStatus, memory_limit: Option<u64>) -> String {
    use std::os::unix::process::ExitStatusExt;
    if let Some(sig) = s.signal() {
        let limit = match (sig, memory_limit) {
            (libc::SIGSEGV | libc::SIGABRT | libc::SIGBUS | libc::SIGKILL, Some(l)) => format!(
                "; an FMU whose allocation fails at its address-space limit ({} MiB) ends so too",
                l >> 20
            ),
            _ => String::new(),
        };
        let name = match sig {
            libc::SIGSEGV => " (SIGSEGV, a segmentation fault)",
            libc::SIGABRT => " (SIGABRT, an abort)",
            libc::SIGBUS => " (SIGBUS, a bus error)",
            libc::SIGFPE => " (SIGFPE, an arithmetic fault)",
            libc::SIGILL => " (SIGILL, an illegal instruction)",
            libc::SIGKILL => " (SIGKILL: killed, as on running out of memory)",
            _ => "",
        };
        format!("killed by signal {sig}{name}{limit}")
    } else {
        match s.code() {
            Some(c) => format!("its process exited with status {c}"),
            None => "its process ended".into(),
        }
    }
}
