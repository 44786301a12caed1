//! Bench binary: the integration alone (`grid_sim::sim::simulate`, from the t = 0
//! equilibrium to t_end), median of repeated runs. Used by `scripts/bench_grid_scipy.py`.
//!
//! `cargo build --release -p grid-sim --example sim_bench`
//! `target/release/examples/sim_bench SCENARIO [REPEATS]`

use grid_sim::sim::{simulate, SimOptions};
use std::time::Instant;

fn main() {
    faer::set_global_parallelism(faer::Par::Seq);
    let args: Vec<String> = std::env::args().collect();
    let Some(path) = args.get(1) else {
        eprintln!("usage: sim_bench SCENARIO [REPEATS]");
        std::process::exit(2);
    };
    let repeats: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(11);
    let sys = match grid_sim::load(std::path::Path::new(path)) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(3);
        }
    };
    let mut times = Vec::new();
    let mut steps = 0;
    for _ in 0..repeats {
        let t = Instant::now();
        match simulate(&sys, &SimOptions::default(), &mut |_| {}) {
            Ok(tr) => steps = tr.steps,
            Err(e) => {
                eprintln!("{e}");
                std::process::exit(4);
            }
        }
        times.push(t.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    println!(
        "{}",
        serde_json::json!({"scenario": path, "states": sys.nstates(), "ibrs": sys.ibrs.len(), "median_s": times[times.len() / 2], "steps": steps, "repeats": repeats})
    );
}
