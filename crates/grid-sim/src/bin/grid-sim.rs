//! `grid-sim`: thin command-line front end over the `grid_sim` library.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "grid-sim",
    version,
    about = "Networked-microgrid small-signal analysis with and without SEIs"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Eigenvalues of the linearisation at the equilibrium of the topology in force at time T.
    Eig {
        scenario: PathBuf,
        #[arg(long, default_value_t = 0.0)]
        at: f64,
        #[arg(long)]
        json: bool,
    },
}

fn main() -> ExitCode {
    faer::set_global_parallelism(faer::Par::Seq);
    match Cli::parse().cmd {
        Cmd::Eig { scenario, at, json } => {
            let r = grid_sim::load(&scenario).and_then(|sys| {
                if !(at.is_finite() && at >= 0.0 && at <= sys.t_end) {
                    return Err(format!("--at: {at} is outside [0, t_end = {}]", sys.t_end));
                }
                grid_sim::analysis::analyse(&sys, at)
                    .map_err(|e| format!("{}: {e}", scenario.display()))
            });
            match r {
                Ok(a) => {
                    if json {
                        println!("{}", serde_json::to_string_pretty(&a).unwrap_or_default());
                    } else {
                        for isl in &a.islands {
                            println!("island {:?}: {:.6} Hz", isl.buses, isl.freq_hz);
                        }
                        println!(
                            "{:>14} {:>14} {:>9} {:>10}  dominant states",
                            "re", "im", "damping", "freq (Hz)"
                        );
                        for m in &a.eigenvalues {
                            let dom: Vec<String> = m
                                .participation
                                .iter()
                                .take(3)
                                .map(|p| format!("{} {:.2}", p.state, p.factor))
                                .collect();
                            println!(
                                "{:>14.4} {:>14.4} {:>9.4} {:>10.3}  {}{}",
                                m.re,
                                m.im,
                                m.damping,
                                m.freq_hz,
                                dom.join(", "),
                                if m.angle_reference {
                                    "  [angle reference]"
                                } else {
                                    ""
                                }
                            );
                        }
                        println!(
                            "stable: {} (max real part {:.4} 1/s, angle references excluded)",
                            a.stable, a.max_real_eig
                        );
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("grid-sim: error: {e}");
                    ExitCode::from(3)
                }
            }
        }
    }
}
