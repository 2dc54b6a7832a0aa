//! Links `swarmrt` as a fixed-address executable (not PIE) on Linux.
//!
//! Every agent is a process of this binary. As a position-independent executable it
//! carries about 26,000 relative relocations, and the dynamic loader applies them at
//! every start: it reads 617 KB of `.rela.dyn` and writes 417 KB of `.data.rel.ro`,
//! which then is private memory of each agent (0.42 MiB each, 210 MiB at N = 500).
//! Without PIE the linker resolves them once (bench/results/history.md, "Memory per agent").

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    if std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("linux") {
        println!("cargo:rustc-link-arg-bins=-no-pie");
    }
}
