//! The end-to-end tests: real runs of the `swarmrt` binary and of its examples, with
//! real processes. One test binary (one link, not one per file); each module covers one
//! capability, and `cargo test --release --test e2e MODULE::` runs one of them.

mod common;

mod compare;
mod custom_controller;
mod docs;
mod faults;
mod isolation;
mod margin;
mod misbehave;
mod misses;
mod paper;
mod processes;
mod python;
mod replay;
mod simulate;
mod sweep;
mod timing;
mod trust;
mod view;
