//! The benchmarks' agent processes are processes of this binary: it is linked like
//! `swarmrt` (no PIE on Linux; see the root `build.rs`), so that they measure the
//! memory and start-up of the runtime as users run it.

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    if std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("linux") {
        println!("cargo:rustc-link-arg-bins=-no-pie");
    }
}
