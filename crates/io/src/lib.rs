//! The file boundary shared by `gain-cert`, `sei-design` and `grid-sim`.
//!
//! Everything a tool reads from or writes to disk passes through this crate, so that the
//! rules of `docs/cli.md` hold by construction rather than by care at each call site:
//!
//! | module | concept |
//! |---|---|
//! | [`json`] | strict JSON: duplicate member names refused, errors name the field, line and column |
//! | [`output`] | the output policy: no file replaced unless forced, no secret ever, no input, no collisions; atomic publication of several files or of a run directory |
//! | [`text`] | untrusted text made safe for a terminal, XML and CSV |
//! | [`exit`] | the one exit-code table of the three tools |
//! | [`limit`] | work estimated before it starts and refused above a limit |
//! | [`memory`] | freed memory handed back to the system, so peak memory is live data |

pub mod exit;
pub mod json;
pub mod limit;
pub mod memory;
pub mod output;
pub mod pinned;
pub mod text;

pub use exit::Exit;

/// Standard output as a [`std::fmt::Write`] sink, for the command functions of the tools'
/// libraries (which write their results to any sink: a `String` in tests). Text goes out
/// as it is written; when the reader has gone (a closed pipe) the program ends quietly with
/// status 0 instead of panicking.
pub struct Stdout;

impl std::fmt::Write for Stdout {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        use std::io::Write as _;
        let mut out = std::io::stdout().lock();
        if out
            .write_all(s.as_bytes())
            .and_then(|()| out.flush())
            .is_err()
        {
            std::process::exit(0);
        }
        Ok(())
    }
}

/// Appends a line to a command's output sink (a [`std::fmt::Write`]); a sink that cannot
/// take it ([`Stdout`] exits instead) drops it.
#[macro_export]
macro_rules! say {
    ($o:expr, $($t:tt)*) => {{
        use std::fmt::Write as _;
        let _ = writeln!($o, $($t)*);
    }};
}
