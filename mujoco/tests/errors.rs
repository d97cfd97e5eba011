//! Bad input becomes an `Err` or a warning, never a process exit.

mod common;

use std::sync::Arc;

use mujoco::{Data, Error, Model, RenderOptions, Renderer};

const MINIMAL: &str = r#"<mujoco><worldbody><body><joint name="j" type="slide"/><geom size=".1"/></body></worldbody>
<actuator><motor joint="j" name="m"/></actuator></mujoco>"#;

fn load_err(xml: &str) -> String {
    match Model::from_xml_str(xml, std::env::temp_dir()) {
        Err(Error::Load { message, .. }) => message,
        other => panic!("expected a load error, got {other:?}"),
    }
}

#[test]
fn malformed_xml_names_the_line() {
    let msg = load_err("<mujoco>\n<worldbody>\n<body>\n</worldbody></mujoco>");
    assert!(
        msg.to_lowercase().contains("line"),
        "message should say where: {msg}"
    );
}

#[test]
fn unknown_attribute_names_it_and_the_element() {
    let msg =
        load_err("<mujoco><worldbody>\n<geom size='.1' bogus_attr='1'/></worldbody></mujoco>");
    assert!(msg.contains("bogus_attr"), "{msg}");
    assert!(msg.contains("geom"), "{msg}");
    assert!(msg.contains("line 2"), "{msg}");
}

#[test]
fn missing_file_is_unreadable() {
    let err = Model::from_xml_path("/no/such/model.xml").unwrap_err();
    assert!(matches!(err, Error::Unreadable { .. }), "{err}");
    assert!(err.to_string().contains("/no/such/model.xml"));
}

#[test]
fn missing_include_names_the_file() {
    let msg = load_err("<mujoco><include file='./not_there_at_all.xml'/></mujoco>");
    assert!(msg.contains("not_there_at_all.xml"), "{msg}");
}

#[test]
fn string_models_resolve_includes_against_the_given_folder() {
    let xml = std::fs::read_to_string(common::official_xml_dir().join("cartpole.xml")).unwrap();
    let model = Model::from_xml_str(&xml, common::official_xml_dir()).unwrap();
    assert_eq!((model.nq(), model.nv(), model.nu()), (2, 2, 1));
    assert!(
        model.id(mujoco::ObjKind::Material, "grid").is_ok(),
        "materials.xml was included"
    );
}

#[test]
fn unknown_names_are_errors_that_name_them() {
    let model = Model::from_xml_str(MINIMAL, std::env::temp_dir()).unwrap();
    let err = model.body_id("torso").unwrap_err();
    assert!(
        err.to_string().contains("torso") && err.to_string().contains("body"),
        "{err}"
    );
    assert_eq!(model.actuator_id("m").unwrap(), 0);
}

#[test]
fn mujoco_fatal_errors_become_err_and_the_process_survives() {
    // Ten spheres, apart at qpos0 (so the model compiles with a small stack), then all
    // placed at one spot: the contacts overflow the 1600-number stack and MuJoCo raises
    // mju_error("Stack overflow"), whose default handler would exit the process.
    let bodies: String = (0..10)
        .map(|i| format!("<body pos='{i} 0 1'><freejoint/><geom size='.1'/></body>"))
        .collect();
    let xml = format!("<mujoco><size nstack='1600'/><worldbody>{bodies}</worldbody></mujoco>");
    let model = Arc::new(Model::from_xml_str(&xml, std::env::temp_dir()).unwrap());
    let mut data = Data::new(model).unwrap();
    data.forward().unwrap();
    for q in data.qpos_mut().chunks_mut(7) {
        q[0] = 0.0;
    }
    let err = data.forward().unwrap_err();
    match &err {
        Error::Mujoco { call, message } => {
            assert_eq!(*call, "mj_forward");
            assert!(message.to_lowercase().contains("stack"), "{message}");
        }
        other => panic!("expected Error::Mujoco, got {other:?}"),
    }
    // Still alive, and the state can be reset and used again.
    data.reset().unwrap();
    data.forward().unwrap();
    assert_eq!(data.time(), 0.0);
}

#[test]
fn nan_control_raises_a_warning_not_a_crash() {
    let model = Arc::new(Model::from_xml_str(MINIMAL, std::env::temp_dir()).unwrap());
    let mut data = Data::new(model).unwrap();
    mujoco::take_warning_messages();
    data.set_ctrl(&[f64::NAN]).unwrap();
    let before = data.warning_counts();
    data.step().unwrap();
    let new = data.warning_counts().new_since(&before);
    assert!(!new.is_empty(), "NaN ctrl should be counted as a warning");
    let messages = mujoco::take_warning_messages();
    assert!(
        !messages.is_empty(),
        "MuJoCo's warning text should be collected"
    );
    assert!(
        data.qpos().iter().all(|q| q.is_finite()),
        "MuJoCo resets bad values"
    );
}

#[test]
fn wrong_lengths_are_errors() {
    let model = Arc::new(Model::from_xml_str(MINIMAL, std::env::temp_dir()).unwrap());
    let mut data = Data::new(model).unwrap();
    assert!(matches!(
        data.set_ctrl(&[1.0, 2.0]),
        Err(Error::BadLength { .. })
    ));
}

#[test]
fn frames_larger_than_the_offscreen_buffer_are_refused() {
    let model = Model::from_xml_str(MINIMAL, std::env::temp_dir()).unwrap();
    let (w, h) = model.offscreen_size();
    let err = Renderer::new(&model, RenderOptions::new(w + 1, h))
        .err()
        .expect("should refuse");
    assert!(err.to_string().contains("offscreen buffer"), "{err}");
}

#[test]
fn sizes_beyond_what_osmesa_renders_are_refused_before_allocating() {
    let model = Model::from_xml_str(MINIMAL, std::env::temp_dir()).unwrap();
    // 100 000² would ask for 160 GB (the GL framebuffer is RGBA f32) and abort.
    for options in [
        RenderOptions::new(100_000, 100_000),
        RenderOptions::fast(100_000, 100_000),
        RenderOptions::fast(100_000, 1),
        RenderOptions {
            offscreen: Some((mujoco::MAX_RENDER_SIDE + 1, 64)),
            ..RenderOptions::new(64, 64)
        },
    ] {
        let err = Renderer::new(&model, options.clone())
            .err()
            .unwrap_or_else(|| panic!("{options:?} should be refused"));
        assert!(err.to_string().contains("16384 pixels a side"), "{err}");
    }
    // The model's own buffer size, from its XML, is checked too.
    let huge = MINIMAL.replace(
        "<worldbody>",
        r#"<visual><global offwidth="100000" offheight="100000"/></visual><worldbody>"#,
    );
    let model = Model::from_xml_str(&huge, std::env::temp_dir()).unwrap();
    let err = Renderer::new(&model, RenderOptions::new(64, 64))
        .err()
        .expect("should refuse");
    assert!(err.to_string().contains("offwidth offheight"), "{err}");
}

#[test]
fn render_checks_buffer_size_and_camera() {
    let model = Arc::new(Model::from_xml_str(MINIMAL, std::env::temp_dir()).unwrap());
    let mut data = Data::new(model.clone()).unwrap();
    data.forward().unwrap();
    let mut r = Renderer::new(&model, RenderOptions::new(32, 32)).unwrap();
    let mut small = vec![0u8; 10];
    assert!(matches!(
        r.render(&mut data, mujoco::Camera::Free, &mut small),
        Err(Error::BadLength { .. })
    ));
    let mut frame = vec![0u8; 32 * 32 * 3];
    assert!(matches!(
        r.render(&mut data, mujoco::Camera::Fixed(3), &mut frame),
        Err(Error::BadId { .. })
    ));
    r.render(&mut data, mujoco::Camera::Free, &mut frame)
        .unwrap();
}

#[test]
fn model_is_send_sync_and_data_is_send() {
    fn send_sync<T: Send + Sync>() {}
    fn send<T: Send>() {}
    send_sync::<Model>();
    send::<Data>();
    send::<Renderer>();
}
