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

pub mod exit;
pub mod json;
pub mod limit;
pub mod output;
pub mod text;

pub use exit::Exit;

/// `println!` for the command-line tools: a line to standard output, and when the reader
/// has gone (a closed pipe, `| head`) the program ends quietly with status 0 instead of
/// panicking.
#[macro_export]
macro_rules! outln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        if writeln!(std::io::stdout(), $($t)*).is_err() {
            std::process::exit(0);
        }
    }};
}
