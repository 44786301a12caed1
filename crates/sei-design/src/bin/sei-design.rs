//! `sei-design`: thin command-line front end over the `sei_design` library
//! ([`sei_design::cli`]).

use clap::Parser;
use std::process::ExitCode;

#[global_allocator]
static ALLOCATOR: sei_io::memory::Allocator = sei_io::memory::ALLOCATOR;

fn main() -> ExitCode {
    sei_io::output::clean_up_on_interrupt();
    if let Err(e) = sei_io::text::check_args(std::env::args_os()) {
        eprintln!("sei-design: error: {e}");
        return sei_io::Exit::Usage.into();
    }
    match sei_design::cli::run(sei_design::cli::Cli::parse().cmd, &mut sei_io::Stdout) {
        Ok(code) => ExitCode::from(code as u8),
        Err(e) => {
            eprintln!("sei-design: error: {}", sei_io::text::line(&e.to_string()));
            e.exit().into()
        }
    }
}
