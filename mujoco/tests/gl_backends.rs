//! The two GL backends: EGL's frames equal OSMesa's byte for byte, a process keeps the backend
//! it started with, and a missing library is named.
//!
//! MuJoCo 2.2 loads GL functions process-wide, so a process renders with one backend: each
//! backend renders in a child process (this test binary, run again on the ignored test
//! `render_child` with `D3RQ_GL` set), which writes its frames to a file.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;

use mujoco::{gl, Camera, Data, GlChoice, Model, RenderOptions, Renderer};

/// Where `render_child` writes its frames; unset, it does nothing (it is run by the tests here).
const OUT_ENV: &str = "D3RQ_GL_TEST_OUT";
/// Set: `render_child` renders one small frame only (for the tests that check the backend).
const QUICK_ENV: &str = "D3RQ_GL_TEST_QUICK";

/// Models and looks: dm_control's look (multisampling, shadows, reflections, textures, skybox)
/// and the fast one, from each model's camera 0.
const MODELS: [&str; 5] = [
    "cartpole.xml",
    "walker.xml",
    "quadruped.xml",
    "humanoid.xml",
    "manipulator.xml",
];

fn xml_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../xml")
}

/// Frames of every model after 20 steps of a fixed control, both looks; one renderer on
/// another thread too (a context made current on a second thread).
fn render_all() -> Vec<u8> {
    let mut out = Vec::new();
    for name in MODELS {
        let model = Arc::new(Model::from_xml_path(xml_dir().join(name)).unwrap());
        let mut data = Data::new(model.clone()).unwrap();
        let nu = model.raw().nu as usize;
        let ctrl: Vec<f64> = (0..nu)
            .map(|i| if i % 2 == 0 { 0.6 } else { -0.4 })
            .collect();
        data.set_ctrl(&ctrl).unwrap();
        for _ in 0..20 {
            data.step().unwrap();
        }
        for options in [RenderOptions::new(84, 84), RenderOptions::fast(160, 120)] {
            let mut renderer = Renderer::new(&model, options.clone()).unwrap();
            let mut frame = vec![0u8; options.frame_len()];
            renderer
                .render(&mut data, Camera::Fixed(0), &mut frame)
                .unwrap();
            out.extend_from_slice(&frame);
        }
    }
    let model = Arc::new(Model::from_xml_path(xml_dir().join("cheetah.xml")).unwrap());
    let frame = std::thread::spawn(move || {
        let mut data = Data::new(model.clone()).unwrap();
        data.forward().unwrap();
        let mut renderer = Renderer::new(&model, RenderOptions::new(64, 48)).unwrap();
        let mut frame = vec![0u8; 64 * 48 * 3];
        renderer
            .render(&mut data, Camera::Free, &mut frame)
            .unwrap();
        frame
    })
    .join()
    .unwrap();
    out.extend_from_slice(&frame);
    out
}

#[test]
#[ignore = "a child of the tests in this file: renders with the backend D3RQ_GL names"]
fn render_child() {
    let Some(out) = std::env::var_os(OUT_ENV) else {
        return;
    };
    let out = PathBuf::from(out);
    let frames = if std::env::var_os(QUICK_ENV).is_some() {
        Vec::new()
    } else {
        render_all()
    };
    let backend = gl::backend().unwrap();
    // The backend is fixed for the process: asking for the other one is refused, naming it.
    let other = match backend.choice() {
        GlChoice::Egl => GlChoice::OsMesa,
        _ => GlChoice::Egl,
    };
    let refusal = gl::init(other).unwrap_err().to_string();
    assert!(
        refusal.contains("already renders with") && refusal.contains("one backend"),
        "{refusal}"
    );
    assert_eq!(gl::init(GlChoice::Auto).unwrap(), backend);
    let mut renderer = Renderer::new(
        &Model::from_xml_path(xml_dir().join("cartpole.xml")).unwrap(),
        RenderOptions::fast(8, 8),
    )
    .unwrap();
    let description = format!("{backend}\n{}\n", renderer.gl_renderer().unwrap());
    std::fs::write(out.with_extension("txt"), description).unwrap();
    std::fs::write(out, frames).unwrap();
}

/// Runs `render_child` with `env` set; its frames, and its backend and GL renderer lines.
fn child(tag: &str, env: &[(&str, &str)]) -> Result<(Vec<u8>, String), String> {
    let out = std::env::temp_dir().join(format!("d3rq_gl_{}_{tag}.bin", std::process::id()));
    let mut cmd = Command::new(std::env::current_exe().unwrap());
    cmd.args([
        "render_child",
        "--exact",
        "--ignored",
        "--nocapture",
        "--test-threads=1",
    ])
    .env(OUT_ENV, &out);
    for (k, v) in env {
        cmd.env(k, v);
    }
    let status = cmd.output().unwrap();
    if !status.status.success() {
        return Err(format!(
            "{}{}",
            String::from_utf8_lossy(&status.stdout),
            String::from_utf8_lossy(&status.stderr)
        ));
    }
    let frames = std::fs::read(&out).unwrap();
    let text = std::fs::read_to_string(out.with_extension("txt")).unwrap();
    let _ = std::fs::remove_file(&out);
    let _ = std::fs::remove_file(out.with_extension("txt"));
    Ok((frames, text))
}

#[test]
fn egl_frames_equal_osmesa_frames_byte_for_byte() {
    let (osmesa, osmesa_text) = child("osmesa", &[("D3RQ_GL", "osmesa")]).unwrap();
    let (egl, egl_text) = child("egl", &[("D3RQ_GL", "egl")]).unwrap();
    println!("osmesa: {osmesa_text}egl: {egl_text}");
    assert!(osmesa_text.starts_with("OSMesa\n"), "{osmesa_text}");
    assert!(egl_text.starts_with("EGL"), "{egl_text}");
    assert_eq!(osmesa.len(), egl.len());
    let differing = osmesa.iter().zip(&egl).filter(|(a, b)| a != b).count();
    assert_eq!(
        differing,
        0,
        "{differing} of {} bytes differ between OSMesa and EGL",
        osmesa.len()
    );
    // Not a blank image: both drew the scenes.
    assert!(osmesa.iter().any(|&b| b > 0) && osmesa.iter().any(|&b| b < 255));
}

#[test]
fn auto_renders_without_a_gpu_and_falls_back_when_osmesa_is_missing() {
    // On a machine with a GPU's EGL device, auto takes it; elsewhere OSMesa.
    let (_, text) = child("auto", &[("D3RQ_GL", "auto"), (QUICK_ENV, "1")]).unwrap();
    assert!(
        text.starts_with("OSMesa") || text.starts_with("EGL device"),
        "{text}"
    );
    // No OSMesa (as on a GPU machine without libosmesa6): auto still renders, on EGL.
    let missing = "/nonexistent/libOSMesa.so.8";
    let (_, text) = child(
        "auto-no-osmesa",
        &[
            ("D3RQ_GL", "auto"),
            ("D3RQ_OSMESA_LIBRARY", missing),
            (QUICK_ENV, "1"),
        ],
    )
    .unwrap();
    assert!(text.starts_with("EGL"), "{text}");
}

#[test]
fn a_missing_library_is_named_with_its_package() {
    let err = child(
        "no-osmesa",
        &[
            ("D3RQ_GL", "osmesa"),
            ("D3RQ_OSMESA_LIBRARY", "/nonexistent/libOSMesa.so.8"),
        ],
    )
    .unwrap_err();
    assert!(
        err.contains("OSMesa is not installed")
            && err.contains("/nonexistent/libOSMesa.so.8")
            && err.contains("apt-get install libosmesa6"),
        "{err}"
    );
    let err = child(
        "no-egl",
        &[
            ("D3RQ_GL", "egl"),
            ("D3RQ_EGL_LIBRARY", "/nonexistent/libEGL.so.1"),
        ],
    )
    .unwrap_err();
    assert!(
        err.contains("EGL is not installed") && err.contains("libegl1"),
        "{err}"
    );
    let err = child("bogus", &[("D3RQ_GL", "vulkan")]).unwrap_err();
    assert!(
        err.contains("D3RQ_GL") && err.contains("unknown GL backend 'vulkan'"),
        "{err}"
    );
}
