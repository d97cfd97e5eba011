//! swimmer6 / swimmer15: dm_control's `swimmer._make_model(n_bodies)`.

use std::fmt::Write;

use super::xml_edit::Template;
use super::ModelError;

/// A swimmer of `n_bodies` links (at least 3) built from the one-link template:
///
/// * `n_bodies - 1` bodies `segment_i` are chained below the first body of the worldbody
///   (the head), each at `pos="0 .1 0"` in its parent, holding geoms `visual_i` (class
///   `visual`) and `inertial_i` (class `inertial`), site `site_i` and hinge `joint_i` with
///   range ±360/n degrees; the other joint and site properties come from the head's
///   childclass;
/// * a motor `motor_i` per joint goes into a new `<actuator>` section, and sensors
///   `velocimeter_i` and `gyro_i` on `site_i` into a new `<sensor>` section after the
///   template's own sensors;
/// * cameras in `trackcom` mode on the top-level bodies move away in proportion to the
///   length: their positions are scaled by n/6.
pub fn swimmer(template: &str, n_bodies: usize) -> Result<String, ModelError> {
    if n_bodies < 3 {
        return Err(ModelError::BadArgument(format!(
            "a swimmer needs at least 3 bodies, got {n_bodies}"
        )));
    }
    let t = Template::parse("swimmer.xml", template)?;
    let mut out = t.splices();
    let root = t.root();
    let worldbody = root
        .children()
        .find(|n| n.has_tag_name("worldbody"))
        .ok_or_else(|| missing("worldbody"))?;
    let head = worldbody
        .children()
        .find(|n| n.has_tag_name("body"))
        .ok_or_else(|| missing("body"))?;

    let limit = 360.0 / n_bodies as f64;
    let (mut chain, mut actuators, mut sensors) = (String::new(), String::new(), String::new());
    for i in 0..n_bodies - 1 {
        // Writing to a String cannot fail.
        let _ = write!(
            chain,
            r#"<body name="segment_{i}" pos="0 .1 0"><geom class="visual" name="visual_{i}"/><geom class="inertial" name="inertial_{i}"/><site name="site_{i}"/><joint name="joint_{i}" range="{} {limit}"/>"#,
            -limit
        );
        let _ = write!(actuators, r#"<motor name="motor_{i}" joint="joint_{i}"/>"#);
        let _ = write!(
            sensors,
            r#"<velocimeter name="velocimeter_{i}" site="site_{i}"/><gyro name="gyro_{i}" site="site_{i}"/>"#
        );
    }
    chain.push_str(&"</body>".repeat(n_bodies - 1));
    out.append_children(head, &chain);

    let scale = n_bodies as f64 / 6.0;
    let cameras = worldbody
        .children()
        .filter(|n| n.has_tag_name("body"))
        .flat_map(|body| body.children().filter(|n| n.has_tag_name("camera")))
        .filter(|cam| cam.attribute("mode") == Some("trackcom"));
    for cam in cameras {
        let Some(pos) = cam.attribute("pos") else {
            continue;
        };
        let scaled = pos
            .split_whitespace()
            .map(|v| {
                v.parse::<f64>()
                    .map(|x| (x * scale).to_string())
                    .map_err(|_| {
                        ModelError::BadArgument(format!(
                            "swimmer.xml: camera pos {pos:?} is not three numbers"
                        ))
                    })
            })
            .collect::<Result<Vec<_>, _>>()?
            .join(" ");
        out.set_attribute(cam, "pos", &scaled);
    }

    let tail = format!("<actuator>{actuators}</actuator><sensor>{sensors}</sensor>");
    out.append_children(root, &tail);
    Ok(out.finish())
}

fn missing(tag: &str) -> ModelError {
    ModelError::MissingElement {
        file: "swimmer.xml".into(),
        tag: tag.into(),
        name: "(first)".into(),
    }
}
