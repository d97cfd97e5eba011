//! Generates the MuJoCo 2.2 bindings with bindgen, compiles the error guard
//! shim and links `libmujoco`.
//!
//! No GL library is linked: the `mujoco` crate loads OSMesa or EGL at run time, so one
//! binary starts on a machine that has only one of them. Defaults are Debian's paths
//! (`libmujoco-dev`). For another install set `MUJOCO_INCLUDE_DIR` (the folder holding
//! `mujoco/mujoco.h`) and `MUJOCO_LIB_DIR`.

use std::env;
use std::path::{Path, PathBuf};

const PACKAGES: &str = "libmujoco-dev libclang-dev";
const DEBIAN_INCLUDE: &str = "/usr/include";
const DEBIAN_LIB: &str = "/usr/lib/x86_64-linux-gnu";

/// Reads an override from the environment, telling cargo to rerun when it changes.
fn env_override(name: &str) -> Option<String> {
    println!("cargo:rerun-if-env-changed={name}");
    env::var(name).ok().filter(|v| !v.is_empty())
}

fn fail(message: &str) -> ! {
    eprintln!("\nerror: {message}\n");
    panic!("{message}");
}

fn require_file(path: &Path, what: &str, var: &str) {
    if !path.is_file() {
        fail(&format!(
            "{what} not found at {}. On Debian/Ubuntu install it with `sudo apt-get install {PACKAGES}` \
             (or run ./scripts/setup); for another install point {var} at the folder that holds it.",
            path.display()
        ));
    }
}

fn main() {
    let include_dir =
        PathBuf::from(env_override("MUJOCO_INCLUDE_DIR").unwrap_or(DEBIAN_INCLUDE.into()));
    let lib_dir = PathBuf::from(env_override("MUJOCO_LIB_DIR").unwrap_or(DEBIAN_LIB.into()));

    require_file(
        &include_dir.join("mujoco/mujoco.h"),
        "MuJoCo header mujoco/mujoco.h",
        "MUJOCO_INCLUDE_DIR",
    );
    require_file(
        &lib_dir.join("libmujoco.so"),
        "MuJoCo library libmujoco.so",
        "MUJOCO_LIB_DIR",
    );

    println!("cargo:rerun-if-changed=wrapper.h");
    println!("cargo:rerun-if-changed=shim/guard.h");
    println!("cargo:rerun-if-changed=shim/guard.c");

    cc::Build::new()
        .file("shim/guard.c")
        .include(&include_dir)
        .flag_if_supported("-std=c11")
        .warnings(true)
        .compile("d3rq_guard");

    println!("cargo:rustc-link-search=native={}", lib_dir.display());
    println!("cargo:rustc-link-lib=dylib=mujoco");
    // Exposed to dependents as DEP_MUJOCO_INCLUDE (e.g. for C tests).
    println!("cargo:include={}", include_dir.display());

    let bindings = bindgen::Builder::default()
        .header("wrapper.h")
        .clang_arg(format!("-I{}", include_dir.display()))
        .clang_arg("-I.")
        .allowlist_function("mj_.*|mju_.*|mjv_.*|mjr_.*|mjguard_.*")
        .allowlist_type("mj.*|mjguard_.*")
        .allowlist_var("mj.*|mju_.*|mjcb_.*")
        .rustified_enum("mjt.*")
        .derive_default(true)
        .layout_tests(false)
        .generate_comments(true)
        .parse_callbacks(Box::new(bindgen::CargoCallbacks::new()))
        .generate()
        .unwrap_or_else(|e| {
            fail(&format!(
                "bindgen could not parse {}/mujoco/mujoco.h: {e}. It needs libclang: `sudo apt-get install {PACKAGES}`.",
                include_dir.display()
            ))
        });
    let out = PathBuf::from(env::var("OUT_DIR").expect("cargo sets OUT_DIR")).join("bindings.rs");
    bindings
        .write_to_file(&out)
        .unwrap_or_else(|e| fail(&format!("could not write {}: {e}", out.display())));
}
