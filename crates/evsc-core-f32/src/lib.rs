//! # evsc-core-f32
//!
//! evsc-core with `f32` as its scalar, for the host: its source rewritten at build time
//! ([`rewrite`], the same rewrite the firmware's f32 comparison build uses) into `OUT_DIR` and
//! compiled here, so the f32 controller can be replayed against the f64 one stage by stage and
//! run in closed loop on the f64 plant (crates/evsc-embedded, `docs/embedded.md`). Nothing here
//! is written by hand but the rewrite: evsc-core's source is the one source.
#![no_std]
#![deny(unsafe_code)]
// The generated code is evsc-core's; its lints are checked there (in f64).
#![allow(clippy::all, clippy::pedantic, unused, overflowing_literals)]

extern crate alloc;

pub mod rewrite;

include!(concat!(env!("OUT_DIR"), "/lib.rs"));
