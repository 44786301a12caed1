//! Freed memory handed back to the system, so that a tool's peak resident memory is the data
//! it holds, not what the allocator kept.
//!
//! glibc's allocator serves a request below its *mmap threshold* from the heap and keeps the
//! memory when it is freed; the threshold starts at 128 KiB and rises to the size of every
//! large block freed, up to 32 MiB — so after the first 2000×2000 matrix (32 MB) is freed, the
//! next ones come from the heap and stay resident after use, and the many small blocks of a
//! parsed JSON document stay resident as well (`gain-cert gain` with a 1996-state model
//! peaks at 413–415 MB, `docs/performance.md`). Elsewhere (other C libraries) both are
//! no-ops. `gain-cert` (the tool that takes models of thousands of states) calls them.
//!
//! Since the binaries allocate through mimalloc ([`Allocator`]), which hands freed pages back
//! to the system by itself, the two glibc calls govern only what still goes through glibc in
//! the process (C code: an FMU's native code in `gain-cert`'s worker) and for library users
//! who keep glibc. With mimalloc the 1996-state run
//! peaks at about 400 MB, as it did with glibc and the two calls (`docs/performance.md`).

/// The binaries' global allocator: mimalloc (Microsoft's allocator, through the `mimalloc`
/// crate). The numerics allocate many small matrices per H∞ norm (about 190 blocks for an
/// 8-state model), most of them through faer with a 64-byte alignment, which glibc serves by
/// its slow `memalign` path (splitting and consolidating chunks); with mimalloc the certified
/// 8-state norm took about 20 % less in alternation with glibc (`docs/performance.md`).
/// Each binary declares `#[global_allocator] static ALLOCATOR: Allocator = ALLOCATOR;`. The
/// Python extension does not: mimalloc is built with the initial-exec TLS model, which a
/// library loaded by `dlopen` may not get room for (the extension keeps the system allocator).
pub type Allocator = mimalloc::MiMalloc;

/// The value of [`Allocator`] for a `#[global_allocator]` static.
pub const ALLOCATOR: Allocator = mimalloc::MiMalloc;

/// Serves every allocation of 1 MiB or more by its own mapping, returned to the system when
/// freed (glibc `mallopt(M_MMAP_THRESHOLD)`, which also stops the threshold's rise). Called
/// first thing in `main`.
pub fn return_large_blocks() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator parameters (glibc serialises it with the
    // arena lock); called first in `main`, before any other thread is started; its failure
    // (return value 0) only leaves the default in place.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 1 << 20);
    }
}

/// Returns the free memory inside the heap to the system (glibc `malloc_trim`): after a large
/// input has been parsed and its text and document tree dropped.
pub fn trim() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only releases free pages of the allocator's own arenas.
    unsafe {
        libc::malloc_trim(0);
    }
}
