//! `gain-cert`: thin command-line front end over the `gain_cert` library
//! ([`gain_cert::cli`]).

use clap::Parser;
use std::process::ExitCode;

#[global_allocator]
static ALLOCATOR: sei_io::memory::Allocator = sei_io::memory::ALLOCATOR;

fn main() -> ExitCode {
    sei_io::memory::return_large_blocks();
    // Started again as the worker that runs an FMU's native code (`--fmu`), it serves and exits.
    sei_fmi::worker::serve_if_asked();
    sei_io::output::clean_up_on_interrupt();
    if let Err(e) = sei_io::text::check_args(std::env::args_os()) {
        eprintln!("gain-cert: error: {e}");
        return sei_io::Exit::Usage.into();
    }
    sei_numerics::prefer_sequential();
    match gain_cert::cli::run(gain_cert::cli::Cli::parse().cmd, &mut sei_io::Stdout) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("gain-cert: error: {}", sei_io::text::line(&e.to_string()));
            e.exit().into()
        }
    }
}
