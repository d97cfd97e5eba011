//! quadruped walk/run: dm_control's `quadruped.make_model(floor_size)` with the defaults
//! `terrain=False, rangefinders=False, walls_and_ball=False`.

use super::xml_edit::Template;
use super::ModelError;

/// The geoms that `make_model` removes with the walls.
const WALLS: [&str; 4] = ["wall_px", "wall_py", "wall_nx", "wall_ny"];

/// The quadruped on a floor of half-size `floor_size` (10 for walk, 100 for run):
/// the floor geom's size becomes `"F F .5"`; the four walls, body `ball` (with its free
/// joint), site `target`, geom `terrain` and every `<rangefinder>` sensor are removed. The
/// heightfield asset and the rangefinder sites stay, as in dm_control.
pub fn quadruped(template: &str, floor_size: f64) -> Result<String, ModelError> {
    if !(floor_size.is_finite() && floor_size > 0.0) {
        return Err(ModelError::BadArgument(format!(
            "quadruped floor size must be a positive finite number, got {floor_size}"
        )));
    }
    let t = Template::parse("quadruped.xml", template)?;
    let mut out = t.splices();
    let size = format!("{floor_size} {floor_size} .5");
    out.set_attribute(t.element("geom", "floor")?, "size", &size);
    for wall in WALLS {
        out.remove(t.element("geom", wall)?);
    }
    out.remove(t.element("body", "ball")?);
    out.remove(t.element("site", "target")?);
    out.remove(t.element("geom", "terrain")?);
    for rangefinder in t.elements("rangefinder") {
        out.remove(rangefinder);
    }
    Ok(out.finish())
}
