//! Bench binary: the integration alone, median of repeated runs. Used by
//! `scripts/bench_grid_scipy.py` and `docs/performance.md`.
//!
//! `cargo build --release -p grid-sim --example sim_bench`
//! `target/release/examples/sim_bench SCENARIO [REPEATS] [dq|switching|average] [auto|dense|sparse]`
//!
//! `dq` (default): `grid_sim::sim::simulate` (BDF) from the t = 0 equilibrium to t_end, with
//! the Jacobian and LU the fourth argument names (default `auto`: sparse from
//! `grid_sim::sim::SPARSE_BDF_MIN` states).
//! `switching`, `average`: `grid_sim::emt::simulate` with that converter, default step.

use std::time::Instant;

fn main() {
    faer::set_global_parallelism(faer::Par::Seq);
    let args: Vec<String> = std::env::args().collect();
    let Some(path) = args.get(1) else {
        eprintln!("usage: sim_bench SCENARIO [REPEATS] [dq|switching|average]");
        std::process::exit(2);
    };
    let repeats: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(11);
    let mode = args.get(3).map_or("dq", |s| s.as_str());
    let sys = match grid_sim::load(std::path::Path::new(path)) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(3);
        }
    };
    let converter = match mode {
        "dq" => None,
        "switching" => Some(grid_sim::emt::Converter::Switching),
        "average" => Some(grid_sim::emt::Converter::Average),
        m => {
            eprintln!("unknown mode {m}");
            std::process::exit(2);
        }
    };
    let sparse_min = match args.get(4).map_or("auto", |s| s.as_str()) {
        "auto" => grid_sim::sim::SPARSE_BDF_MIN,
        "dense" => usize::MAX,
        "sparse" => 0,
        j => {
            eprintln!("unknown Jacobian {j}");
            std::process::exit(2);
        }
    };
    let mut times = Vec::new();
    let mut steps = 0;
    for _ in 0..repeats {
        let t = Instant::now();
        let r = match converter {
            None => grid_sim::sim::simulate(
                &sys,
                &grid_sim::sim::SimOptions {
                    sparse_min,
                    ..Default::default()
                },
                &mut grid_sim::sim::quiet,
            )
            .map(|tr| tr.steps),
            Some(c) => grid_sim::emt::simulate(
                &sys,
                &grid_sim::emt::EmtOptions {
                    converter: c,
                    ..Default::default()
                },
                &mut grid_sim::sim::quiet,
            )
            .map(|tr| tr.steps),
        };
        match r {
            Ok(s) => steps = s,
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
        serde_json::json!({"scenario": path, "mode": mode, "ibrs": sys.ibrs.len(), "states": sys.nstates(), "median_s": times[times.len() / 2], "steps": steps, "repeats": repeats, "t_end": sys.t_end})
    );
}
