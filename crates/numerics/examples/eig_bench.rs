//! Times `sei_numerics::schur` against faer's general eigensolver on seeded random matrices
//! (uniform entries in [−0.5, 0.5)), eigenvalues alone and with eigenvectors, for the size
//! crossovers `schur::VALUES_MAX` / `schur::VECTORS_MAX` (docs/performance.md). Both
//! solvers run sequentially; the figure is the mean over enough repetitions to last ~20 ms.
//!
//! `cargo build --release -p sei-numerics --example eig_bench`
//! `target/release/examples/eig_bench [SIZES...]` (default 8 30 60 100 150 200)

use faer::Mat;
use sei_numerics::schur;
use std::time::Instant;

// The allocator of the binaries (`gain-cert`), so the bench times what a user runs.
#[global_allocator]
static ALLOCATOR: sei_io::memory::Allocator = sei_io::memory::ALLOCATOR;

fn mean_us(reps: usize, mut f: impl FnMut()) -> f64 {
    let t = Instant::now();
    for _ in 0..reps {
        f();
    }
    1e6 * t.elapsed().as_secs_f64() / reps as f64
}

fn main() {
    sei_numerics::prefer_sequential();
    let mut sizes: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    if sizes.is_empty() {
        sizes = vec![8, 30, 60, 100, 150, 200];
    }
    let mut seed = 1u64;
    let mut uniform = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    println!("| n | faer values (µs) | ours values (µs) | faer vectors (µs) | ours vectors (µs) |");
    println!("|---:|---:|---:|---:|---:|");
    for n in sizes {
        let a = Mat::from_fn(n, n, |_, _| uniform());
        let reps = (2_000_000 / (n * n * n).max(1)).clamp(3, 5000);
        let fv = mean_us(reps, || drop(a.eigenvalues()));
        let ov = mean_us(reps, || drop(schur::eigenvalues(&a)));
        let fe = mean_us(reps, || drop(a.eigen()));
        let oe = mean_us(reps, || drop(schur::eigen(&a)));
        println!("| {n} | {fv:.1} | {ov:.1} | {fe:.1} | {oe:.1} |");
    }
}
