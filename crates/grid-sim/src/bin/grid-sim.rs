//! `grid-sim`: thin command-line front end over the `grid_sim` library
//! ([`grid_sim::cli`]).

use clap::Parser;
use std::process::ExitCode;

#[global_allocator]
static ALLOCATOR: sei_io::memory::Allocator = sei_io::memory::ALLOCATOR;

fn main() -> ExitCode {
    // Started again as the worker that runs an FMU's native code, it serves and exits.
    sei_fmi::worker::serve_if_asked();
    sei_io::output::clean_up_on_interrupt();
    if let Err(e) = sei_io::text::check_args(std::env::args_os()) {
        eprintln!("grid-sim: error: {e}");
        return sei_io::Exit::Usage.into();
    }
    faer::set_global_parallelism(faer::Par::Seq);
    let cli = grid_sim::cli::Cli::parse();
    match cli
        .fmu
        .apply()
        .and_then(|()| grid_sim::cli::execute(cli.cmd, &mut sei_io::Stdout))
    {
        Ok(e) => e.into(),
        Err(e) => {
            eprintln!("grid-sim: error: {}", sei_io::text::line(&e.to_string()));
            e.exit().into()
        }
    }
}
