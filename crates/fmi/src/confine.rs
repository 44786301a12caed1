//! The worker's confinement: what an FMU's native code can reach, set up by the worker
//! itself before the FMU's library is loaded (its initialisers run at `dlopen`).
//!
//! The layers, in the order they are set up (Linux):
//!
//! 1. **Set by the tool before `exec`** ([`crate::host`]): a cleared environment, every
//!    descriptor but 0, 1 and 2 closed on `exec`, its own process group, and resource limits
//!    (address space, core dumps, open files) as hard limits, which a process without
//!    `CAP_SYS_RESOURCE` in the first user namespace cannot raise.
//! 2. **A user of its own**: a new user namespace. Run by an ordinary user, it maps that
//!    one uid (root inside, no capability outside). Run as root, it maps root and `nobody`
//!    (65534), written by a helper that stays outside: root builds the confinement, and the
//!    server that loads the FMU is `nobody`, inside and outside.
//! 3. **Namespaces** (PID, mount, network, IPC, UTS, cgroup): in the new PID namespace the
//!    tool and every other process of the machine are invisible, so they cannot be
//!    signalled, traced or read through `/proc`; its first process is a reaper, and when it
//!    dies the kernel kills every process of the namespace, so nothing the FMU starts
//!    outlives the worker. The network namespace has no interface but a down loopback.
//! 4. **A root of its own**: an empty tmpfs, read-only once built, holding the unpacked FMU
//!    read-only at `/work/fmu`, a 64 MiB scratch tmpfs at `/work/scratch` (not executable;
//!    also `/tmp`, the working directory is `/work`), the system's libraries read-only (`/usr`, `/lib*`,
//!    `/etc/ld.so.cache`) and `/dev/{null,zero,full,random,urandom}`. The machine's other
//!    files — the user's keys, home, the tool's inputs — are not in it.
//! 5. **No privilege**: `no_new_privs`, every capability dropped, and a seccomp filter that
//!    refuses (`EPERM`) `execve`, new processes (`fork`, `vfork`, `clone` without
//!    `CLONE_THREAD`; `clone3` answers `ENOSYS` so that threads fall back to `clone`),
//!    sockets, `ptrace` and cross-process memory access, mounts and namespaces, keyrings,
//!    BPF, `perf_event_open`, `io_uring`, `userfaultfd` and module loading.
//!
//!    The filter also refuses signals to any other process (`kill`, `tgkill`,
//!    `rt_sigqueueinfo` and `rt_tgsigqueueinfo` to a pid not its own, `tkill`).
//!
//! Where user namespaces are unavailable (a kernel or a container that forbids them),
//! layers 2–4 are replaced by **Landlock**: the server (root becomes `nobody` first)
//! restricts its own file-system access to reading and mapping the unpacked FMU and the
//! system's libraries and to the five `/dev` nodes, and, where the kernel has Landlock's
//! scopes (ABI 6), to signalling and abstract sockets within itself; with layer 5 it
//! cannot start a process, open a socket or signal another. What this fallback lacks
//! against the namespaces: the machine's processes stay visible (though `/proc` is not
//! readable), and System V IPC objects open to everyone stay reachable.
//!
//! Where a layer cannot be set up (no user namespaces and no Landlock, say), the worker
//! says which and why, and refuses to load the FMU unless the tool was told
//! `--allow-unconfined-fmu`; then the FMU runs with the layers that could be set up (1 and
//! 5 at least).

#![allow(unsafe_code)]

use std::ffi::CString;
use std::path::{Path, PathBuf};

/// Where the unpacked FMU is inside the confined worker.
pub const FMU_DIR: &str = "/work/fmu";

/// Size of the scratch tmpfs (bytes).
pub const SCRATCH_BYTES: u64 = 64 << 20;

/// What the confinement achieved: the layers in force and those that could not be set up
/// (each with the reason).
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Confinement {
    /// Layers in force, one line each.
    pub layers: Vec<String>,
    /// Layers that could not be set up, with the reason.
    pub missing: Vec<String>,
}

impl Confinement {
    /// Every layer is in force.
    pub fn complete(&self) -> bool {
        self.missing.is_empty()
    }
}

fn os_error(what: &str) -> String {
    format!("{what}: {}", std::io::Error::last_os_error())
}

fn cstr(p: &Path) -> Result<CString, String> {
    use std::os::unix::ffi::OsStrExt;
    CString::new(p.as_os_str().as_bytes()).map_err(|_| format!("{}: has NUL", p.display()))
}

fn write_file(path: &str, text: &str) -> Result<(), String> {
    std::fs::write(path, text).map_err(|e| format!("{path}: {e}"))
}

/// The process's resource limit `res` (soft, hard), for the report.
fn limit(res: libc::__rlimit_resource_t) -> (u64, u64) {
    let mut l = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit into a local.
    unsafe { libc::getrlimit(res, &mut l) };
    (l.rlim_cur, l.rlim_max)
}

/// Set up every layer this process can; the FMU's directory is `root` (outside the
/// confinement). Returns the confinement and the FMU's directory as the worker now sees it.
///
/// Must be called while the process has one thread (a new user namespace requires it), and
/// forks: the calling process becomes a waiter that exits as the server exits, and the
/// function returns in the server process.
pub fn confine(root: &Path) -> (Confinement, PathBuf) {
    let mut c = Confinement::default();
    report_inherited(&mut c);
    match namespaces(root) {
        Ok(lines) => {
            c.layers.extend(lines);
            privileges(&mut c);
            (c, PathBuf::from(FMU_DIR))
        }
        Err(why) => {
            let namespaces = format!(
                "namespaces (a user, PID, mount and network namespace of its own, an empty root): {why}"
            );
            // Unconfined, root still does not run the FMU: it becomes nobody.
            // SAFETY: credential queries and changes of this process.
            unsafe {
                if libc::geteuid() == 0 {
                    if libc::setgroups(0, std::ptr::null()) == 0
                        && libc::setresgid(NOBODY, NOBODY, NOBODY) == 0
                        && libc::setresuid(NOBODY, NOBODY, NOBODY) == 0
                    {
                        c.layers
                            .push(format!("user: nobody ({NOBODY}), not the tool's root"));
                    } else {
                        c.missing.push(os_error("as root, becoming nobody"));
                    }
                }
            }
            match landlock(root) {
                Ok(line) => {
                    c.layers.push(format!("{namespaces}; in their place:"));
                    c.layers.push(line);
                }
                Err(e) => {
                    c.missing.push(namespaces);
                    c.missing.push(format!("landlock (their fallback): {e}"));
                }
            }
            privileges(&mut c);
            (c, root.to_path_buf())
        }
    }
}

/// The namespaces' fallback: Landlock restricts this process's file-system access to
/// reading (and mapping) the FMU at `root` and the system's libraries, and the `/dev`
/// nodes; with its scopes, signals and abstract sockets to this process's own domain.
/// Refused unless the kernel enforces the file-system rules.
fn landlock(root: &Path) -> Result<String, String> {
    use landlock::{
        path_beneath_rules, Access, AccessFs, Ruleset, RulesetAttr, RulesetCreatedAttr,
        RulesetStatus, Scope, ABI,
    };
    let abi = ABI::V6;
    let existing = |paths: &[&str]| -> Vec<PathBuf> {
        paths
            .iter()
            .map(PathBuf::from)
            .filter(|p| p.exists())
            .collect()
    };
    let libs = existing(&["/usr", "/lib", "/lib64", "/lib32", "/etc/ld.so.cache"]);
    let dev = existing(&[
        "/dev/null",
        "/dev/zero",
        "/dev/full",
        "/dev/random",
        "/dev/urandom",
    ]);
    let e = |e: landlock::RulesetError| e.to_string();
    let status = Ruleset::default()
        .handle_access(AccessFs::from_all(abi))
        .map_err(e)?
        .scope(Scope::Signal | Scope::AbstractUnixSocket)
        .map_err(e)?
        .create()
        .map_err(e)?
        .add_rules(path_beneath_rules(&libs, AccessFs::from_read(abi)))
        .map_err(e)?
        .add_rules(path_beneath_rules([root], AccessFs::from_read(abi)))
        .map_err(e)?
        .add_rules(path_beneath_rules(
            &dev,
            AccessFs::ReadFile | AccessFs::WriteFile,
        ))
        .map_err(e)?
        .restrict_self()
        .map_err(e)?;
    let how = match status.ruleset {
        RulesetStatus::FullyEnforced => "fully enforced",
        RulesetStatus::PartiallyEnforced => {
            "partly enforced (an older Landlock ABI: file-system rules, not every scope)"
        }
        RulesetStatus::NotEnforced => return Err("the kernel does not enforce Landlock".into()),
    };
    Ok(format!(
        "landlock ({how}): reads only the FMU and the system's libraries, writes only /dev/null and its kin; signals and abstract sockets scoped to itself"
    ))
}

/// Layer 1, as this process received it.
fn report_inherited(c: &mut Confinement) {
    let env = std::env::vars_os().count();
    if env == 0 {
        c.layers.push("environment: empty".into());
    } else {
        c.missing.push(format!(
            "environment: {env} variables inherited (not cleared)"
        ));
    }
    let (soft, hard) = limit(libc::RLIMIT_AS);
    if hard != libc::RLIM_INFINITY {
        c.layers.push(format!(
            "memory: address space at most {soft} bytes (hard limit {hard}, set before exec)"
        ));
    }
    let (_, core) = limit(libc::RLIMIT_CORE);
    if core == 0 {
        c.layers.push("core dumps: none".into());
    }
}

/// The uid and gid the server runs as inside its user namespace, and what they are outside.
const NOBODY: u32 = 65534;

/// Layers 2–4. On success the process is the server inside the namespaces.
fn namespaces(root: &Path) -> Result<Vec<String>, String> {
    let mut lines = Vec::new();
    // SAFETY: credential queries of this process.
    let (uid, gid, as_root) = unsafe { (libc::geteuid(), libc::getegid(), libc::geteuid() == 0) };
    let flags = libc::CLONE_NEWUSER
        | libc::CLONE_NEWNS
        | libc::CLONE_NEWPID
        | libc::CLONE_NEWNET
        | libc::CLONE_NEWIPC
        | libc::CLONE_NEWUTS
        | libc::CLONE_NEWCGROUP;
    if as_root {
        // Root maps two users: root (to build the confinement, reaching the tool's private
        // directories) and nobody, whom the server becomes. Only a process that keeps its
        // privilege outside may write such a map: a helper forked before the unshare.
        // SAFETY: dropping supplementary groups of this process.
        if unsafe { libc::setgroups(0, std::ptr::null()) } != 0 {
            return Err(os_error("dropping supplementary groups"));
        }
        unshare_mapped_by_helper(flags)?;
        lines.push(format!(
            "user: nobody ({NOBODY}) outside, in a user namespace of its own (not the tool's root)"
        ));
    } else {
        // SAFETY: unshare of this (single-threaded) process.
        if unsafe { libc::unshare(flags) } != 0 {
            return Err(os_error(
                "unshare(user, PID, mount, network, IPC, UTS, cgroup)",
            ));
        }
        write_file("/proc/self/setgroups", "deny")?;
        write_file("/proc/self/uid_map", &format!("0 {uid} 1"))?;
        write_file("/proc/self/gid_map", &format!("0 {gid} 1"))?;
        lines.push(format!(
            "user: the tool's uid {uid} outside, in a user namespace of its own"
        ));
    }
    lines.push(
        "namespaces: user, PID, mount, network (no interface), IPC, UTS, cgroup of its own".into(),
    ); // The reaper: the namespace's first process. The server is its child, in the reaper's
       // own session: a signal to its process group reaches nothing outside the namespace.
    reaper_fork()?;
    // SAFETY: setsid of this process (the reaper, not a group leader).
    if unsafe { libc::setsid() } < 0 {
        return Err(os_error("setsid"));
    }
    // Here in the reaper (PID 1); build the root, then fork the server.
    lines.push(build_root(root)?);
    server_fork()?;
    if as_root {
        // SAFETY: credential changes of this process, inside its user namespace.
        unsafe {
            if libc::setresgid(NOBODY, NOBODY, NOBODY) != 0
                || libc::setresuid(NOBODY, NOBODY, NOBODY) != 0
            {
                return Err(os_error("becoming nobody"));
            }
        }
    }
    lines.push(
        "processes: the tool and the machine's processes are invisible; every process the FMU starts dies with the worker"
            .into(),
    );
    Ok(lines)
}

/// `unshare(flags)`, the new user namespace's maps (root and nobody, each to itself)
/// written by a helper process that stays outside.
fn unshare_mapped_by_helper(flags: libc::c_int) -> Result<(), String> {
    let sync = pipe()?;
    // SAFETY: getpid, fork of a single-threaded process; the helper makes plain writes and
    // exits with _exit.
    unsafe {
        let me = libc::getpid();
        let helper = libc::fork();
        if helper < 0 {
            return Err(os_error("fork"));
        }
        if helper == 0 {
            libc::close(sync[1]);
            let mut b = 0u8;
            if libc::read(sync[0], (&mut b as *mut u8).cast(), 1) != 1 {
                libc::_exit(1);
            }
            let map = format!("0 0 1\n{NOBODY} {NOBODY} 1\n");
            let ok = std::fs::write(format!("/proc/{me}/uid_map"), &map).is_ok()
                && std::fs::write(format!("/proc/{me}/gid_map"), &map).is_ok();
            libc::_exit(if ok { 0 } else { 1 });
        }
        libc::close(sync[0]);
        let unshared = libc::unshare(flags) == 0;
        let err = std::io::Error::last_os_error();
        if unshared {
            libc::write(sync[1], b"x".as_ptr().cast(), 1);
        }
        libc::close(sync[1]);
        let mut status = 0;
        libc::waitpid(helper, &mut status, 0);
        if !unshared {
            return Err(format!(
                "unshare(user, PID, mount, network, IPC, UTS, cgroup): {err}"
            ));
        }
        if !(libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0) {
            return Err("the user namespace's uid and gid maps could not be written".into());
        }
    }
    Ok(())
}

/// Wait for `pid` and end this process as it ended: the same exit status, or the same
/// signal.
fn exit_as(pid: libc::pid_t, status_pipe: Option<libc::c_int>) -> ! {
    let mut status = 0;
    // SAFETY: waitpid on our own child, retried on EINTR.
    loop {
        let r = unsafe { libc::waitpid(pid, &mut status, 0) };
        if r == pid
            || (r < 0 && std::io::Error::last_os_error().raw_os_error() != Some(libc::EINTR))
        {
            break;
        }
    }
    // The server's own status, when the reaper passed it on.
    if let Some(fd) = status_pipe {
        let mut buf = [0u8; 4];
        // SAFETY: read into a local buffer.
        if unsafe { libc::read(fd, buf.as_mut_ptr().cast(), 4) } == 4 {
            status = i32::from_ne_bytes(buf);
        }
    }
    if libc::WIFSIGNALED(status) {
        let sig = libc::WTERMSIG(status);
        // SAFETY: restore the default action and raise the signal on this process.
        unsafe {
            libc::signal(sig, libc::SIG_DFL);
            let mut set: libc::sigset_t = std::mem::zeroed();
            libc::sigemptyset(&mut set);
            libc::sigaddset(&mut set, sig);
            libc::sigprocmask(libc::SIG_UNBLOCK, &set, std::ptr::null_mut());
            libc::raise(sig);
        }
        std::process::exit(128 + sig);
    }
    std::process::exit(if libc::WIFEXITED(status) {
        libc::WEXITSTATUS(status)
    } else {
        70
    })
}

/// Die with the parent; `life` is the read end of a pipe whose write end the parent holds
/// (it reads end-of-file once the parent is gone, closing the race with `prctl`).
fn die_with_parent(life: libc::c_int) {
    // SAFETY: prctl and a zero-timeout poll on this process's descriptor.
    unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
        let mut p = libc::pollfd {
            fd: life,
            events: libc::POLLIN,
            revents: 0,
        };
        if libc::poll(&mut p, 1, 0) > 0 {
            libc::_exit(70);
        }
        libc::close(life);
    }
}

/// Pipe, both ends close-on-exec.
fn pipe() -> Result<[libc::c_int; 2], String> {
    let mut fds = [0; 2];
    // SAFETY: pipe2 into a local array.
    if unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) } != 0 {
        return Err(os_error("pipe"));
    }
    Ok(fds)
}

/// Fork the namespace's reaper; the calling process (outside the PID namespace) waits for
/// it and exits as the server did. Returns in the reaper.
fn reaper_fork() -> Result<(), String> {
    let life = pipe()?;
    let status = pipe()?;
    // SAFETY: fork of a single-threaded process.
    let pid = unsafe { libc::fork() };
    if pid < 0 {
        return Err(os_error("fork"));
    }
    if pid > 0 {
        // The outer waiter: it holds only the write end of `life` and the read end of
        // `status`.
        // SAFETY: closing our own descriptors.
        unsafe {
            libc::close(life[0]);
            libc::close(status[1]);
        }
        let keep = [life[1], status[0]];
        close_except(&keep);
        exit_as(pid, Some(status[0]));
    }
    // SAFETY: closing our own descriptors.
    unsafe {
        libc::close(life[1]);
        libc::close(status[0]);
    }
    die_with_parent(life[0]);
    STATUS_PIPE.store(status[1], std::sync::atomic::Ordering::Relaxed);
    Ok(())
}

static STATUS_PIPE: std::sync::atomic::AtomicI32 = std::sync::atomic::AtomicI32::new(-1);

/// Close every descriptor from 3 on but `keep`.
fn close_except(keep: &[libc::c_int]) {
    let mut keep: Vec<u32> = keep.iter().map(|&k| k as u32).collect();
    keep.sort_unstable();
    let mut from = 3u32;
    for k in keep {
        if k >= from {
            if k > from {
                // SAFETY: closing a range of our own descriptors.
                unsafe { libc::syscall(libc::SYS_close_range, from, k - 1, 0u32) };
            }
            from = k + 1;
        }
    } // SAFETY: as above.
    unsafe { libc::syscall(libc::SYS_close_range, from, u32::MAX, 0u32) };
}

/// Close every descriptor from 3 on: `close_range` (Linux 5.9), else each one listed in
/// `/proc/self/fd`. Whether none is left open.
pub fn close_from_3() -> bool {
    // SAFETY: closing our own descriptors.
    if unsafe { libc::syscall(libc::SYS_close_range, 3u32, u32::MAX, 0u32) } == 0 {
        return true;
    }
    let Ok(rd) = std::fs::read_dir("/proc/self/fd") else {
        return false;
    };
    let fds: Vec<i32> = rd
        .filter_map(|e| e.ok()?.file_name().to_str()?.parse().ok())
        .filter(|&fd| fd > 2)
        .collect();
    for fd in fds {
        // SAFETY: as above (the directory's own descriptor may already be closed).
        unsafe { libc::close(fd) };
    }
    true
}

/// Fork the server from the reaper; the reaper waits, passes the server's wait status to
/// the outer waiter and exits. Returns in the server.
fn server_fork() -> Result<(), String> {
    let life = pipe()?;
    // SAFETY: fork of a single-threaded process.
    let pid = unsafe { libc::fork() };
    if pid < 0 {
        return Err(os_error("fork"));
    }
    let status_fd = STATUS_PIPE.load(std::sync::atomic::Ordering::Relaxed);
    if pid > 0 {
        // SAFETY: closing our own descriptor.
        unsafe { libc::close(life[0]) };
        close_except(&[life[1], status_fd]);
        let mut status = 0;
        // SAFETY: waitpid on our child; as PID 1 also reap any other process.
        unsafe {
            loop {
                let r = libc::waitpid(-1, &mut status, 0);
                if r == pid {
                    break;
                }
                if r < 0 && std::io::Error::last_os_error().raw_os_error() != Some(libc::EINTR) {
                    libc::_exit(70);
                }
            }
            let bytes = status.to_ne_bytes();
            libc::write(status_fd, bytes.as_ptr().cast(), 4);
            libc::_exit(0);
        }
    }
    // SAFETY: closing our own descriptors.
    unsafe {
        libc::close(status_fd);
        libc::close(life[1]);
    }
    die_with_parent(life[0]);
    Ok(())
}

fn mount(
    src: Option<&str>,
    dst: &str,
    fstype: Option<&str>,
    flags: libc::c_ulong,
    data: Option<&str>,
) -> Result<(), String> {
    let c = |s: Option<&str>| s.map(|s| CString::new(s).unwrap_or_default());
    let (src_c, dst_c, ty_c, data_c) = (c(src), c(Some(dst)), c(fstype), c(data));
    let p = |s: &Option<CString>| s.as_ref().map_or(std::ptr::null(), |s| s.as_ptr());
    // SAFETY: mount with valid (or null) C strings.
    let r = unsafe { libc::mount(p(&src_c), p(&dst_c), p(&ty_c), flags, p(&data_c).cast()) };
    if r != 0 {
        return Err(os_error(&format!("mount {} on {dst}", src.unwrap_or("-"))));
    }
    Ok(())
}

/// Bind `src` at `dst` read-only (keeping the flags the source mount has locked).
fn bind_ro(src: &str, dst: &str, dev: bool) -> Result<(), String> {
    // Not recursive: a mount below `src` is not brought along (it would stay writable).
    mount(Some(src), dst, None, libc::MS_BIND, None)?;
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    let dst_c = CString::new(dst).map_err(|e| e.to_string())?;
    // SAFETY: statvfs into a local.
    if unsafe { libc::statvfs(dst_c.as_ptr(), &mut st) } != 0 {
        return Err(os_error(&format!("statvfs {dst}")));
    }
    let mut flags = libc::MS_BIND | libc::MS_REMOUNT | libc::MS_RDONLY | libc::MS_NOSUID;
    for (st_flag, ms) in [
        (libc::ST_NODEV, libc::MS_NODEV),
        (libc::ST_NOEXEC, libc::MS_NOEXEC),
        (libc::ST_NOATIME, libc::MS_NOATIME),
        (libc::ST_NODIRATIME, libc::MS_NODIRATIME),
        (libc::ST_RELATIME, libc::MS_RELATIME),
    ] {
        if st.f_flag & st_flag != 0 {
            flags |= ms;
        }
    }
    if !dev {
        flags |= libc::MS_NODEV;
    }
    mount(None, dst, None, flags, None)
}

/// Layer 4: the new root, entered with `pivot_root`; the old one detached.
fn build_root(root: &Path) -> Result<String, String> {
    // Nothing mounted here propagates back to the machine.
    mount(None, "/", None, libc::MS_REC | libc::MS_PRIVATE, None)?;
    // The FMU's directory, held open: the new root is mounted over /tmp, where it may be.
    let root_c = cstr(root)?;
    // SAFETY: open with a valid C string; the descriptor is closed on exec.
    let fmu_fd = unsafe {
        libc::open(
            root_c.as_ptr(),
            libc::O_PATH | libc::O_DIRECTORY | libc::O_CLOEXEC,
        )
    };
    if fmu_fd < 0 {
        return Err(os_error(&format!("{}", root.display())));
    }
    // The new root is a tmpfs mounted over /tmp, in this mount namespace only (the FMU's
    // directory, possibly under /tmp, is reached through its descriptor).
    let new = "/tmp";
    mount(
        Some("sei-fmu"),
        new,
        Some("tmpfs"),
        libc::MS_NOSUID | libc::MS_NODEV,
        Some("size=1m,mode=0755"),
    )?;
    let mk = |p: &str| {
        std::fs::create_dir_all(format!("{new}{p}")).map_err(|e| format!("{new}{p}: {e}"))
    };
    let touch =
        |p: &str| std::fs::write(format!("{new}{p}"), b"").map_err(|e| format!("{new}{p}: {e}"));
    for d in ["/work/fmu", "/work/scratch", "/dev", "/etc", "/.old"] {
        mk(d)?;
    }
    bind_ro(
        &format!("/proc/self/fd/{fmu_fd}"),
        &format!("{new}{FMU_DIR}"),
        false,
    )?;
    // SAFETY: closing our own descriptor.
    unsafe { libc::close(fmu_fd) };
    mount(
        Some("sei-scratch"),
        &format!("{new}/work/scratch"),
        Some("tmpfs"),
        libc::MS_NOSUID | libc::MS_NODEV | libc::MS_NOEXEC,
        Some(&format!("size={SCRATCH_BYTES},mode=0777")),
    )?;
    std::os::unix::fs::symlink("work/scratch", format!("{new}/tmp"))
        .map_err(|e| format!("{new}/tmp: {e}"))?;
    // The system's libraries, as the machine lays them out (a directory is bound, a link
    // is copied as a link).
    for d in ["/usr", "/lib", "/lib64", "/lib32", "/libx32"] {
        match std::fs::symlink_metadata(d) {
            Ok(m) if m.file_type().is_symlink() => {
                let to = std::fs::read_link(d).map_err(|e| format!("{d}: {e}"))?;
                std::os::unix::fs::symlink(to, format!("{new}{d}"))
                    .map_err(|e| format!("{new}{d}: {e}"))?;
            }
            Ok(m) if m.is_dir() => {
                mk(d)?;
                bind_ro(d, &format!("{new}{d}"), false)?;
            }
            _ => {}
        }
    }
    if std::path::Path::new("/etc/ld.so.cache").is_file() {
        touch("/etc/ld.so.cache")?;
        bind_ro("/etc/ld.so.cache", &format!("{new}/etc/ld.so.cache"), false)?;
    }
    for dev in ["null", "zero", "full", "random", "urandom"] {
        let src = format!("/dev/{dev}");
        if std::path::Path::new(&src).exists() {
            touch(&format!("/dev/{dev}"))?;
            mount(
                Some(&src),
                &format!("{new}/dev/{dev}"),
                None,
                libc::MS_BIND,
                None,
            )?;
        }
    }
    let new_c = CString::new(new).map_err(|e| e.to_string())?;
    let old_c = CString::new(format!("{new}/.old")).map_err(|e| e.to_string())?;
    // SAFETY: pivot_root, chdir and umount2 with valid C strings, in our own mount namespace.
    unsafe {
        if libc::syscall(libc::SYS_pivot_root, new_c.as_ptr(), old_c.as_ptr()) != 0 {
            return Err(os_error("pivot_root"));
        }
        if libc::chdir(c"/".as_ptr()) != 0 {
            return Err(os_error("chdir /"));
        }
        if libc::umount2(c"/.old".as_ptr(), libc::MNT_DETACH) != 0 {
            return Err(os_error("detaching the machine's root"));
        }
    }
    std::fs::remove_dir("/.old").map_err(|e| format!("/.old: {e}"))?;
    mount(
        None,
        "/",
        None,
        libc::MS_BIND | libc::MS_REMOUNT | libc::MS_RDONLY | libc::MS_NOSUID | libc::MS_NODEV,
        None,
    )?;
    // SAFETY: chdir with a valid C string.
    if unsafe { libc::chdir(c"/work".as_ptr()) } != 0 {
        return Err(os_error("chdir /work"));
    }
    let host = b"sei-fmu";
    // SAFETY: sethostname from a local buffer, in our own UTS namespace.
    unsafe { libc::sethostname(host.as_ptr().cast(), host.len()) };
    Ok(format!(
        "filesystem: an empty read-only root; the FMU read-only at {FMU_DIR}, a {} MiB scratch at /work/scratch (= /tmp), the system's libraries read-only; none of the machine's other files",
        SCRATCH_BYTES >> 20
    ))
}

/// Layer 5: no new privileges, no capabilities, the seccomp filter.
fn privileges(c: &mut Confinement) {
    // SAFETY: prctl on this process.
    if unsafe { libc::prctl(libc::PR_SET_NO_NEW_PRIVS, 1, 0, 0, 0) } != 0 {
        c.missing.push(os_error("no_new_privs"));
    }
    #[repr(C)]
    struct Header {
        version: u32,
        pid: i32,
    }
    #[repr(C)]
    #[derive(Clone, Copy)]
    struct Data {
        effective: u32,
        permitted: u32,
        inheritable: u32,
    }
    let mut h = Header {
        version: 0x2008_0522,
        pid: 0,
    };
    let d = [Data {
        effective: 0,
        permitted: 0,
        inheritable: 0,
    }; 2];
    // SAFETY: capset with a valid header and two data words (version 3).
    if unsafe { libc::syscall(libc::SYS_capset, &mut h as *mut Header, d.as_ptr()) } != 0 {
        c.missing.push(os_error("dropping capabilities"));
    } else {
        c.layers
            .push("privileges: no_new_privs, no capabilities".into());
    }
    match seccomp() {
        Ok(()) => c.layers.push(
            "seccomp: exec, new processes, sockets, signals to other processes, ptrace, cross-process memory, mounts, namespaces, keyrings, BPF, perf, io_uring, userfaultfd and modules refused"
                .into(),
        ),
        Err(e) => c.missing.push(format!("seccomp: {e}")),
    }
}

fn seccomp() -> Result<(), String> {
    use seccompiler::{
        SeccompAction, SeccompCmpArgLen, SeccompCmpOp, SeccompCondition, SeccompFilter, SeccompRule,
    };
    use std::collections::BTreeMap;
    let arch =
        seccompiler::TargetArch::try_from(std::env::consts::ARCH).map_err(|e| e.to_string())?;
    let mut deny: BTreeMap<i64, Vec<SeccompRule>> = BTreeMap::new();
    #[cfg(target_arch = "x86_64")]
    for s in [libc::SYS_fork, libc::SYS_vfork] {
        deny.insert(s, vec![]);
    }
    for s in [
        libc::SYS_execve,
        libc::SYS_execveat,
        libc::SYS_socket,
        libc::SYS_socketpair,
        libc::SYS_ptrace,
        libc::SYS_process_vm_readv,
        libc::SYS_process_vm_writev,
        libc::SYS_mount,
        libc::SYS_umount2,
        libc::SYS_pivot_root,
        libc::SYS_chroot,
        libc::SYS_unshare,
        libc::SYS_setns,
        libc::SYS_open_tree,
        libc::SYS_move_mount,
        libc::SYS_fsopen,
        libc::SYS_fsconfig,
        libc::SYS_fsmount,
        libc::SYS_fspick,
        libc::SYS_mount_setattr,
        libc::SYS_open_by_handle_at,
        libc::SYS_keyctl,
        libc::SYS_add_key,
        libc::SYS_request_key,
        libc::SYS_bpf,
        libc::SYS_perf_event_open,
        libc::SYS_userfaultfd,
        libc::SYS_io_uring_setup,
        libc::SYS_io_uring_enter,
        libc::SYS_io_uring_register,
        libc::SYS_kexec_load,
        libc::SYS_init_module,
        libc::SYS_finit_module,
        libc::SYS_delete_module,
        libc::SYS_pidfd_open,
        libc::SYS_pidfd_getfd,
    ] {
        deny.insert(s, vec![]);
    }
    // clone: threads only (CLONE_THREAD set).
    let no_thread = SeccompCondition::new(
        0,
        SeccompCmpArgLen::Qword,
        SeccompCmpOp::MaskedEq(libc::CLONE_THREAD as u64),
        0,
    )
    .and_then(|c| SeccompRule::new(vec![c]))
    .map_err(|e| e.to_string())?;
    deny.insert(libc::SYS_clone, vec![no_thread]);
    // Signals: to this process only (its pid as the caller sees it; threads share it).
    // SAFETY: getpid has no failure.
    let me = unsafe { libc::getpid() } as u64;
    let other = || {
        SeccompCondition::new(0, SeccompCmpArgLen::Dword, SeccompCmpOp::Ne, me)
            .and_then(|c| SeccompRule::new(vec![c]))
            .map_err(|e| e.to_string())
    };
    for s in [
        libc::SYS_kill,
        libc::SYS_tgkill,
        libc::SYS_rt_sigqueueinfo,
        libc::SYS_rt_tgsigqueueinfo,
    ] {
        deny.insert(s, vec![other()?]);
    }
    deny.insert(libc::SYS_tkill, vec![]);
    let main = SeccompFilter::new(
        deny,
        SeccompAction::Allow,
        SeccompAction::Errno(libc::EPERM as u32),
        arch,
    )
    .map_err(|e| e.to_string())?;
    let clone3 = SeccompFilter::new(
        [(libc::SYS_clone3, vec![])].into_iter().collect(),
        SeccompAction::Allow,
        SeccompAction::Errno(libc::ENOSYS as u32),
        arch,
    )
    .map_err(|e| e.to_string())?;
    for f in [main, clone3] {
        let prog: seccompiler::BpfProgram = f
            .try_into()
            .map_err(|e: seccompiler::BackendError| e.to_string())?;
        seccompiler::apply_filter(&prog).map_err(|e| e.to_string())?;
    }
    #[cfg(target_arch = "x86_64")]
    seccompiler::apply_filter(&no_x32()).map_err(|e| e.to_string())?;
    Ok(())
}

/// x86-64 only: the x32 ABI's system calls (numbers with bit 30 set) carry the x86-64
/// architecture value, so the filters above, keyed by x86-64 numbers, would let them
/// through: all refused (`EPERM`).
#[cfg(target_arch = "x86_64")]
fn no_x32() -> seccompiler::BpfProgram {
    use seccompiler::sock_filter;
    const LD_W_ABS: u16 = 0x20; // BPF_LD | BPF_W | BPF_ABS
    const JEQ_K: u16 = 0x15; // BPF_JMP | BPF_JEQ | BPF_K
    const JGE_K: u16 = 0x35; // BPF_JMP | BPF_JGE | BPF_K
    const RET_K: u16 = 0x06; // BPF_RET | BPF_K
    const AUDIT_ARCH_X86_64: u32 = 0xC000_003E;
    const X32_BIT: u32 = 0x4000_0000;
    let op = |code, jt, jf, k| sock_filter { code, jt, jf, k };
    vec![
        // seccomp_data.arch at offset 4, .nr at offset 0.
        op(LD_W_ABS, 0, 0, 4),
        op(JEQ_K, 0, 3, AUDIT_ARCH_X86_64),
        op(LD_W_ABS, 0, 0, 0),
        op(JGE_K, 0, 1, X32_BIT),
        op(RET_K, 0, 0, libc::SECCOMP_RET_ERRNO | libc::EPERM as u32),
        op(RET_K, 0, 0, libc::SECCOMP_RET_ALLOW),
    ]
}
