//! `dmc render` refuses sizes it cannot render with an error, not an allocator abort; the
//! binary links no GL library and renders with either backend.

use std::process::Command;

fn render(size: &str, fast: bool) -> std::process::Output {
    let out = std::env::temp_dir().join(format!("dmc-render-{}-{size}.png", std::process::id()));
    let mut c = Command::new(env!("CARGO_BIN_EXE_dmc"));
    c.args(["render", "--task", "walker_walk", "--size", size]);
    c.arg("--out").arg(&out);
    if fast {
        c.arg("--fast");
    }
    let o = c.output().expect("dmc runs");
    let _ = std::fs::remove_file(out);
    o
}

#[test]
fn a_frame_larger_than_osmesa_renders_is_refused_cleanly() {
    for fast in [false, true] {
        let out = render("100000", fast);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "fast={fast}: {err}");
        assert!(
            err.contains("100000x100000") && err.contains("16384"),
            "{err}"
        );
    }
}

#[test]
fn a_large_frame_within_the_limit_still_renders() {
    // 2048 pixels a side is well inside the limit.
    let out = render("2048", true);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn the_binary_links_no_gl_library_and_renders_with_either_backend() {
    // Both GL backends are opened at run time, so the binary starts on a machine that has
    // only one of them (a GPU machine's libEGL, a desktop's OSMesa).
    let ldd = Command::new("ldd")
        .arg(env!("CARGO_BIN_EXE_dmc"))
        .output()
        .expect("ldd runs");
    let needed = String::from_utf8_lossy(&ldd.stdout);
    assert!(needed.contains("libmujoco"), "{needed}");
    for gl in ["libOSMesa", "libEGL", "libGL", "libOpenGL"] {
        assert!(!needed.contains(gl), "the binary links {gl}:\n{needed}");
    }
    for backend in ["osmesa", "egl"] {
        let out = std::env::temp_dir().join(format!("dmc-gl-{}-{backend}.png", std::process::id()));
        let run = Command::new(env!("CARGO_BIN_EXE_dmc"))
            .args([
                "--gl",
                backend,
                "render",
                "--task",
                "cartpole_swingup",
                "--size",
                "32",
            ])
            .arg("--out")
            .arg(&out)
            .output()
            .expect("dmc runs");
        assert!(
            run.status.success() && out.is_file(),
            "--gl {backend}: {}",
            String::from_utf8_lossy(&run.stderr)
        );
        let _ = std::fs::remove_file(out);
    }
}
