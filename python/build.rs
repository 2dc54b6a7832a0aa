//! Pins the libpython this binary loads to the one it was built against.
//!
//! PyO3 builds against the `python3` on the PATH (or `PYO3_PYTHON`), but the dynamic
//! loader looks for `libpython3.X.so` in the system directories first, where another
//! build of the same version may sit without the packages the law imports (a pyenv
//! Python and Debian's). An rpath to the interpreter's own library directory makes the
//! two one.

fn main() {
    let config = pyo3_build_config::get();
    if let Some(dir) = config.lib_dir() {
        println!("cargo:rustc-link-arg-bins=-Wl,-rpath,{dir}");
    }
    println!("cargo:rerun-if-env-changed=PYO3_PYTHON");
}
