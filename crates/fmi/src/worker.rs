//! The worker process: it loads one FMU and answers [`Request`]s, one a line, until
//! `Free` or the end of its input. Everything the FMU's native code does happens here; a
//! crash or a hang ends or stalls this process only, and the importer ([`crate::host`])
//! reports it.
//!
//! The FMU's own writes to standard output would corrupt the protocol, so the protocol
//! moves to a duplicate of the original standard output and file descriptor 1 is pointed
//! at standard error, where the FMU's log also goes.
//!
//! Before it reads its first request the worker confines itself ([`crate::confine`]); the
//! `Load` request is refused, naming the layers that could not be set up, unless the tool
//! started it with [`ALLOW_UNCONFINED_FLAG`]. Its command line is
//! `[--sei-fmu-worker] --root DIR [--allow-unconfined]`, `DIR` the unpacked FMU.

#![allow(unsafe_code)]

use crate::confine::Confinement;
use crate::ffi::{CallError, Loaded};
use crate::protocol::{from_bits, to_bits, Reply, Request};
use std::io::{BufRead, Write};

use std::os::fd::FromRawFd;

/// The argument that turns one of the toolkit's programs into an FMU worker.
pub const WORKER_FLAG: &str = "--sei-fmu-worker";

/// The argument before the unpacked FMU's directory.
pub const ROOT_FLAG: &str = "--root";

/// The argument that lets the worker load an FMU although a confinement layer is missing.
pub const ALLOW_UNCONFINED_FLAG: &str = "--allow-unconfined";

/// The worker's command line (after [`WORKER_FLAG`], if present).
struct Args {
    root: Option<std::path::PathBuf>,
    allow_unconfined: bool,
}

fn args() -> Result<Args, String> {
    let mut it = std::env::args_os().skip(1).peekable();
    if it.peek().is_some_and(|a| a == WORKER_FLAG) {
        it.next();
    }
    let mut a = Args {
        root: None,
        allow_unconfined: false,
    };
    while let Some(x) = it.next() {
        if x == ROOT_FLAG {
            a.root = Some(it.next().ok_or("--root needs a directory")?.into());
        } else if x == ALLOW_UNCONFINED_FLAG {
            a.allow_unconfined = true;
        } else {
            return Err(format!("unknown argument {:?}", x));
        }
    }
    Ok(a)
}

/// If this process was started as an FMU worker (its first argument is [`WORKER_FLAG`]),
/// serve and exit; otherwise return. The toolkit's programs call it first thing in `main`.
pub fn serve_if_asked() {
    if std::env::args_os().nth(1).is_some_and(|a| a == WORKER_FLAG) {
        std::process::exit(serve());
    }
}

/// The protocol's descriptors, moved where the FMU does not reach them: requests and
/// replies on close-on-exec duplicates (a process the FMU starts inherits neither), fd 0
/// on /dev/null, fd 1 on standard error; every other descriptor closed. Also: the worker
/// dies with its parent.
fn protocol_streams() -> std::io::Result<(std::fs::File, std::fs::File)> {
    // SAFETY: descriptor duplication and prctl on this process's own descriptors.
    unsafe {
        // A process that ignores SIGCHLD (as a parent may leave it) cannot wait for the
        // processes of its confinement.
        libc::signal(libc::SIGCHLD, libc::SIG_DFL);
        if !crate::confine::close_from_3() {
            return Err(std::io::Error::other(
                "cannot close the descriptors inherited from the tool",
            ));
        }
        let input = libc::fcntl(0, libc::F_DUPFD_CLOEXEC, 3);
        let output = libc::fcntl(1, libc::F_DUPFD_CLOEXEC, 3);
        if input < 0 || output < 0 || libc::dup2(2, 1) < 0 {
            return Err(std::io::Error::last_os_error());
        }
        let null = libc::open(c"/dev/null".as_ptr(), libc::O_RDONLY);
        if null < 0 || libc::dup2(null, 0) < 0 {
            return Err(std::io::Error::last_os_error());
        }
        libc::close(null);
        #[cfg(target_os = "linux")]
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
        Ok((
            std::fs::File::from_raw_fd(input),
            std::fs::File::from_raw_fd(output),
        ))
    }
}

fn reply_of<T>(r: Result<T, CallError>, ok: impl FnOnce(T) -> Reply) -> Reply {
    match r {
        Ok(v) => ok(v),
        Err(CallError::Status(s)) => Reply::Failed { status: s.into() },
        Err(CallError::Refused(d)) => Reply::Refused { detail: d },
    }
}

/// What the worker knows of its own setting.
struct Setting {
    /// The unpacked FMU's directory as this process sees it.
    root: Option<std::path::PathBuf>,
    confinement: Confinement,
    allow_unconfined: bool,
}

/// `rel` inside `root`: relative, without `..`.
fn inside(root: &std::path::Path, rel: &std::path::Path) -> Option<std::path::PathBuf> {
    use std::path::Component;
    rel.components()
        .all(|c| matches!(c, Component::Normal(_)))
        .then(|| root.join(rel))
}

fn handle(fmu: &mut Option<Loaded>, setting: &Setting, req: Request) -> Reply {
    if let Request::Load {
        library,
        resources,
        version,
        interface,
        token,
        instance,
    } = req
    {
        if fmu.is_some() {
            return Reply::Refused {
                detail: "an FMU is already loaded in this worker".into(),
            };
        }
        if !setting.confinement.complete() && !setting.allow_unconfined {
            return Reply::Unconfined {
                confinement: setting.confinement.clone(),
            };
        }
        let Some(root) = &setting.root else {
            return Reply::Refused {
                detail: "the worker was started without --root".into(),
            };
        };
        let (Some(library), Some(resources)) = (inside(root, &library), inside(root, &resources))
        else {
            return Reply::Refused {
                detail: "the library and resources must be relative paths inside the FMU".into(),
            };
        };
        return reply_of(
            Loaded::load(&library, &resources, version, interface, &token, &instance),
            |l| {
                *fmu = Some(l);
                Reply::Loaded {
                    confinement: setting.confinement.clone(),
                }
            },
        );
    }
    let Some(f) = fmu.as_mut() else {
        return Reply::Refused {
            detail: "no FMU loaded".into(),
        };
    };
    let done = |_| Reply::Done;
    let reals = |v: Vec<f64>| Reply::Reals(to_bits(&v));
    match req {
        Request::Load { .. } => Reply::Refused {
            detail: "unreachable".into(),
        },
        Request::Setup {
            start,
            stop,
            tolerance,
        } => reply_of(f.setup(start, stop, tolerance), done),
        Request::EnterConfiguration => reply_of(f.configuration(true), done),
        Request::ExitConfiguration => reply_of(f.configuration(false), done),
        Request::EnterInitialization => reply_of(f.enter_initialization(), done),
        Request::ExitInitialization => reply_of(f.exit_initialization(), done),
        Request::SetReal { vrs, values } => reply_of(f.set_real(&vrs, &from_bits(&values)), done),
        Request::GetReal { vrs, count } => reply_of(f.get_real(&vrs, count), reals),
        Request::SetInteger {
            type_name,
            vrs,
            values,
        } => reply_of(f.set_integer(&type_name, &vrs, &values), done),
        Request::GetFloat32 { vrs, count } => reply_of(f.get_float32(&vrs, count), reals),
        Request::SetFloat32 { vrs, values } => {
            reply_of(f.set_float32(&vrs, &from_bits(&values)), done)
        }
        Request::GetInteger {
            type_name,
            vrs,
            count,
        } => reply_of(f.get_integer(&type_name, &vrs, count), Reply::Integers),
        Request::SetBoolean { vrs, values } => reply_of(f.set_boolean(&vrs, &values), done),
        Request::DoStep { t, h } => {
            reply_of(f.do_step(t, h), |terminate| Reply::Step { terminate })
        }
        Request::Run {
            inputs,
            u,
            t0,
            h,
            outputs,
            record_from,
        } => reply_of(
            run(f, &inputs, &from_bits(&u), t0, h, &outputs, record_from),
            reals,
        ),
        Request::SetTime { t } => reply_of(f.set_time(t), done),
        Request::SetStates { x } => reply_of(f.set_states(&from_bits(&x)), done),
        Request::GetStates { n } => reply_of(f.get_states(n), reals),
        Request::GetDerivatives { n } => reply_of(f.get_derivatives(n), reals),
        Request::GetEventIndicators { n } => reply_of(f.get_event_indicators(n), reals),
        Request::NumberOfStates => reply_of(f.number_of_states(), Reply::Count),
        Request::EnterEventMode => reply_of(f.enter_event_mode(), done),
        Request::UpdateDiscreteStates => {
            reply_of(f.update_discrete_states(), |d| Reply::Discrete {
                again: d.again,
                terminate: d.terminate,
                states_changed: d.states_changed,
                next_time: d.next_time,
            })
        }
        Request::EnterContinuousTimeMode => reply_of(f.enter_continuous_time_mode(), done),
        Request::CompletedIntegratorStep => {
            reply_of(f.completed_integrator_step(), |(e, t)| Reply::Completed {
                enter_event: e,
                terminate: t,
            })
        }
        Request::DirectionalDerivative {
            unknowns,
            knowns,
            seed,
        } => reply_of(
            f.directional_derivative(&unknowns, &knowns, &from_bits(&seed)),
            reals,
        ),
        Request::Batch(calls) => batch(fmu, setting, calls),
        Request::Terminate => reply_of(f.terminate(), done),
        Request::Free => {
            f.free();
            Reply::Done
        }
    }
}

/// A [`Request::Batch`]: its calls in order, their reals concatenated.
fn batch(fmu: &mut Option<Loaded>, setting: &Setting, calls: Vec<Request>) -> Reply {
    let mut reals = Vec::new();
    for (index, call) in calls.into_iter().enumerate() {
        if matches!(
            call,
            Request::Load { .. } | Request::Batch(_) | Request::Free
        ) {
            return Reply::BatchFailed {
                index,
                reply: Box::new(Reply::Refused {
                    detail: "not allowed in a batch".into(),
                }),
            };
        }
        match handle(fmu, setting, call) {
            Reply::Done | Reply::Step { terminate: false } => {}
            Reply::Reals(v) => reals.extend(v),
            Reply::Step { terminate: true } => {
                return Reply::BatchFailed {
                    index,
                    reply: Box::new(Reply::Refused {
                        detail: "the FMU asked to terminate the simulation".into(),
                    }),
                }
            }
            other => {
                return Reply::BatchFailed {
                    index,
                    reply: Box::new(other),
                }
            }
        }
    }
    Reply::Reals(reals)
}

/// The steps of a [`Request::Run`].
fn run(
    f: &mut Loaded,
    inputs: &[u32],
    u: &[f64],
    t0: f64,
    h: f64,
    outputs: &[u32],
    record_from: usize,
) -> Result<Vec<f64>, CallError> {
    let m = inputs.len().max(1);
    let steps = u.len() / m;
    let mut out = Vec::with_capacity(steps.saturating_sub(record_from) * outputs.len());
    for k in 0..steps {
        if !inputs.is_empty() {
            f.set_real(inputs, &u[k * m..(k + 1) * m])?;
        }
        let t = t0 + k as f64 * h;
        if f.do_step(t, h)? {
            // FMI: no step after the FMU asked to end the simulation.
            return Err(CallError::Status(
                "a request to terminate (terminateSimulation) before the run's end",
            ));
        }
        if k >= record_from {
            out.extend(f.get_real(outputs, outputs.len())?);
        }
    }
    Ok(out)
}

/// Serve requests on standard input until `Free` or end of input; the exit status.
pub fn serve() -> i32 {
    let (input, output) = match protocol_streams() {
        Ok(f) => f,
        Err(e) => {
            eprintln!("sei-fmu-worker: {e}");
            return 70;
        }
    };
    let args = match args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("sei-fmu-worker: {e}");
            return 64;
        }
    };
    let setting = match &args.root {
        Some(root) => {
            let (confinement, root) = crate::confine::confine(root);
            Setting {
                root: Some(root),
                confinement,
                allow_unconfined: args.allow_unconfined,
            }
        }
        None => Setting {
            root: None,
            confinement: Confinement::default(),
            allow_unconfined: false,
        },
    };
    let mut out = std::io::BufWriter::new(output);
    let mut fmu: Option<Loaded> = None;
    for line in std::io::BufReader::new(input).lines() {
        let Ok(line) = line else { return 74 };
        let (reply, last) = match serde_json::from_str::<Request>(&line) {
            Ok(req) => {
                let last = matches!(req, Request::Free);
                (handle(&mut fmu, &setting, req), last)
            }
            Err(e) => (
                Reply::Refused {
                    detail: format!("malformed request: {e}"),
                },
                false,
            ),
        };
        let Ok(text) = serde_json::to_string(&reply) else {
            return 70;
        };
        if writeln!(out, "{text}").and_then(|_| out.flush()).is_err() {
            return 74;
        }
        if last {
            break;
        }
    }
    drop(fmu);
    0
}
