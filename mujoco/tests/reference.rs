//! Checked against the real thing: dm_control's XMLs and frames rendered by MuJoCo 2.2.2.

mod common;

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use mujoco::{Camera, Data, DisableFlag, Model, RenderOptions, Renderer};

/// The official XML each trace was made with, and nq, nv, nu from its reset line.
fn trace_shapes() -> BTreeMap<String, (usize, usize, usize)> {
    let mut out = BTreeMap::new();
    let dir = common::reference_dir().join("traces/visible");
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if !path.to_string_lossy().ends_with("_seed0.jsonl") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        let mut lines = text.lines();
        let header: serde_json::Value = serde_json::from_str(lines.next().unwrap()).unwrap();
        let reset: serde_json::Value = serde_json::from_str(lines.next().unwrap()).unwrap();
        let state = &reset["state_after"];
        let nu = header["action_spec"]["shape"][0].as_u64().unwrap() as usize;
        let shape = (
            state["qpos"].as_array().unwrap().len(),
            state["qvel"].as_array().unwrap().len(),
            nu,
        );
        let xml = header["xml_file"].as_str().unwrap().to_string();
        if let Some(old) = out.insert(xml.clone(), shape) {
            assert_eq!(old, shape, "{xml}: tasks disagree on the model's sizes");
        }
    }
    out
}

#[test]
fn every_official_model_loads_with_the_traced_sizes() {
    let shapes = trace_shapes();
    // 14 domains; quadruped, swimmer and manipulator tasks use code-built variants (5 files)
    // instead of the domain file: 16 distinct files in all.
    assert_eq!(
        shapes.len(),
        16,
        "expected the traces of all 16 target model files: {:?}",
        shapes.keys()
    );
    for (xml, (nq, nv, nu)) in &shapes {
        let model = Model::from_xml_path(common::official_xml_dir().join(xml))
            .unwrap_or_else(|e| panic!("{xml}: {e}"));
        assert_eq!(
            (model.nq(), model.nv(), model.nu()),
            (*nq, *nv, *nu),
            "{xml}"
        );
        let warnings = mujoco::take_warning_messages();
        assert!(warnings.is_empty(), "{xml} warned: {warnings:?}");
    }
}

#[test]
fn every_xml_in_the_official_folder_loads() {
    let mut count = 0;
    for entry in std::fs::read_dir(common::official_xml_dir()).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        // dog.xml needs dog_assets/, which the reference data leaves out (dog is not a target).
        if !name.ends_with(".xml") || name == "dog.xml" {
            continue;
        }
        Model::from_xml_path(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        count += 1;
    }
    assert_eq!(
        count, 23,
        "the official folder should hold 23 loadable XML files"
    );
}

/// Decodes an 8-bit RGB PNG.
fn read_png(path: &Path) -> (u32, u32, Vec<u8>) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb, "{}", path.display());
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

/// Sets up the state of a `pixels/*.json` sidecar as gen_pixels_mj222.py does: the task's
/// model writes from the seed-0 trace, then qpos/qvel, then a forward pass with
/// actuation disabled (dm_control's after_reset).
fn reference_state(name: &str) -> (Data, usize, (u32, u32)) {
    let refdir = common::reference_dir();
    let side: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(refdir.join(format!("pixels/{name}.json"))).unwrap(),
    )
    .unwrap();
    let task = format!(
        "{}_{}",
        side["domain"].as_str().unwrap(),
        side["task"].as_str().unwrap()
    );
    let trace = common::read_jsonl(&refdir.join(format!("traces/visible/{task}_seed0.jsonl")));
    let xml = trace[0]["xml_file"].as_str().unwrap();
    let mut model = Model::from_xml_path(refdir.join("xml").join(xml)).unwrap();
    for (key, value) in trace[1]["state_after"]["model"].as_object().unwrap() {
        let (field, obj) = key.trim_end_matches(']').split_once('[').unwrap();
        model.set_row(field, obj, &common::floats(value)).unwrap();
    }
    model.set_disabled(DisableFlag::Actuation, true);
    let mut data = Data::new(Arc::new(model)).unwrap();
    data.set_qpos(&common::floats(&side["qpos"])).unwrap();
    data.set_qvel(&common::floats(&side["qvel"])).unwrap();
    data.forward().unwrap();
    data.model_mut()
        .unwrap()
        .set_disabled(DisableFlag::Actuation, false);
    let size = (
        side["width"].as_u64().unwrap() as u32,
        side["height"].as_u64().unwrap() as u32,
    );
    (data, side["camera_id"].as_u64().unwrap() as usize, size)
}

/// Mean absolute difference in grey levels, and the largest.
fn compare(a: &[u8], b: &[u8]) -> (f64, u8) {
    let sum: u64 = a.iter().zip(b).map(|(x, y)| x.abs_diff(*y) as u64).sum();
    let max = a
        .iter()
        .zip(b)
        .map(|(x, y)| x.abs_diff(*y))
        .max()
        .unwrap_or(0);
    (sum as f64 / a.len() as f64, max)
}

#[test]
fn frames_match_mujoco_222_renders() {
    // The frames in pixels/mj222 were rendered by the same MuJoCo 2.2.2 on OSMesa; our
    // default options must give the same pixels. Bound on the mean |difference|:
    const MAX_MEAN_DIFF: f64 = 1.0;
    let names = [
        "cartpole_swingup_seed0",
        "cheetah_run_seed0",
        "walker_walk_seed0",
        "reacher_easy_seed0",
        "finger_spin_seed0",
        "ball_in_cup_catch_seed0",
        "quadruped_walk_seed0",
        "humanoid_stand_seed0",
    ];
    let mut report = Vec::new();
    for name in names {
        let (mut data, camera, (w, h)) = reference_state(name);
        let (rw, rh, expected) =
            read_png(&common::reference_dir().join(format!("pixels/mj222/{name}.png")));
        assert_eq!((rw, rh), (w, h));
        let mut renderer = Renderer::new(data.model(), RenderOptions::new(w, h)).unwrap();
        let mut frame = vec![0u8; (w * h * 3) as usize];
        renderer
            .render(&mut data, Camera::Fixed(camera), &mut frame)
            .unwrap();
        let (mean, max) = compare(&frame, &expected);
        report.push((name, mean, max));
    }
    for (name, mean, max) in &report {
        println!("{name:28} mean |diff| {mean:.4}  max {max}");
    }
    for (name, mean, _) in &report {
        assert!(
            *mean <= MAX_MEAN_DIFF,
            "{name}: mean |diff| {mean:.3} > {MAX_MEAN_DIFF}"
        );
    }
}
