//! manipulator bring_ball: dm_control's `manipulator.make_model(use_peg=False, insert=False)`.

use super::xml_edit::Template;
use super::ModelError;

/// The bodies that bring_ball does not use: the peg and its target, and both receptacles.
const UNUSED_BODIES: [&str; 4] = ["peg", "target_peg", "slot", "cup"];

/// The manipulator with only the ball and its target: bodies `peg`, `target_peg`, `slot`
/// and `cup` are removed with everything in them.
pub fn manipulator_bring_ball(template: &str) -> Result<String, ModelError> {
    let t = Template::parse("manipulator.xml", template)?;
    let mut out = t.splices();
    for body in UNUSED_BODIES {
        out.remove(t.element("body", body)?);
    }
    Ok(out.finish())
}
