//! The protocol of the privacy boundary, beside the certificate (`sei-cert`): what both the
//! manufacturer's tool (`gain-cert`) and the operator's (`sei-design`, `grid-sim`) read.
//!
//! | module | concept |
//! |---|---|
//! | [`lemma2`] | Lemma 2: β ≥ κγ > 0, κ > αβ > 0 and σ = ½(1/β + α/κ) |
//! | [`design_file`] | the SEI design file (`sei-design/1`): α, β, κ, σ and the certificate it came from |
//!
//! This crate holds no model code and depends on no crate that does; `gain-cert` depends
//! on it instead of on the operator's crate. `tests/tests/privacy_boundary.rs` enforces
//! both rules from `cargo metadata`.

pub mod design_file;
pub mod lemma2;
