//! The end-to-end tests link the trainer, hence libtorch: bake libtorch's lib directory into
//! them as an rpath (as trainer/build.rs does), so they run without `LD_LIBRARY_PATH`.

fn main() {
    // torch-sys (`links = "tch"`) exports its lib dir to the build scripts of direct dependents.
    match std::env::var("DEP_TCH_LIBTORCH_LIB") {
        Ok(dir) if !dir.is_empty() => println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}"),
        _ => panic!(
            "DEP_TCH_LIBTORCH_LIB is not set: torch-sys did not report libtorch's lib directory. \
             Set LIBTORCH (./scripts/setup prints it, e.g. LIBTORCH=$PWD/.libtorch/torch)."
        ),
    }
    println!("cargo:rerun-if-env-changed=LIBTORCH");
}
