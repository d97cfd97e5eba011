//! The suite's models: which MJCF file each task compiles, and the few models dm_control
//! builds in code (quadruped walk/run, swimmer6/15, manipulator bring_ball), built here from
//! the same templates by the same edits.
//!
//! Every builder works on any template with the suite's element names, so the same code turns
//! the workspace's own `xml/` files or dm_control's original files into the generated models.
//! The result is an XML string to compile with the template folder as include directory
//! (for the `./common/...` includes).

mod manipulator;
mod quadruped;
mod swimmer;
mod xml_edit;

use std::path::{Path, PathBuf};

pub use manipulator::manipulator_bring_ball;
pub use quadruped::quadruped;
pub use swimmer::swimmer;

/// Why a model's XML could not be produced.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The template file is missing or unreadable.
    #[error("cannot read model file {path}: {source}; point the XML folder at the workspace's xml/ (or dm_control's suite folder)")]
    Read {
        /// The file that was read.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The template is not well-formed XML.
    #[error("{file} is not well-formed XML: {source}")]
    Parse {
        /// The template's file name.
        file: String,
        /// The parser's error, with its position.
        source: roxmltree::Error,
    },
    /// The template lacks an element the builder edits.
    #[error(
        "{file} has no <{tag} name=\"{name}\">, which the builder edits; is it the suite's model?"
    )]
    MissingElement {
        /// The template's file name.
        file: String,
        /// The element's tag.
        tag: String,
        /// Its name attribute.
        name: String,
    },
    /// A builder argument or a template value is out of range.
    #[error("{0}")]
    BadArgument(String),
}

/// The 19 models behind the suite's 29 tasks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SuiteModel {
    /// `acrobot.xml` (swingup, swingup_sparse).
    Acrobot,
    /// `ball_in_cup.xml` (catch).
    BallInCup,
    /// `cartpole.xml` (balance, balance_sparse, swingup, swingup_sparse).
    Cartpole,
    /// `cheetah.xml` (run).
    Cheetah,
    /// `finger.xml` (spin, turn_easy, turn_hard).
    Finger,
    /// `fish.xml` (upright, swim).
    Fish,
    /// `hopper.xml` (stand, hop).
    Hopper,
    /// `humanoid.xml` (stand, walk, run).
    Humanoid,
    /// `manipulator.xml` as stored, with peg, receptacles and both targets.
    Manipulator,
    /// bring_ball's model, built from `manipulator.xml`.
    ManipulatorBringBall,
    /// `pendulum.xml` (swingup).
    Pendulum,
    /// `quadruped.xml` as stored, with walls, ball, terrain and rangefinders.
    Quadruped,
    /// walk's model: `quadruped.xml` on a 10 m floor.
    QuadrupedWalk,
    /// run's model: `quadruped.xml` on a 100 m floor.
    QuadrupedRun,
    /// `reacher.xml` (easy, hard).
    Reacher,
    /// `swimmer.xml` as stored: the head alone.
    Swimmer,
    /// swimmer6's model: 6 links.
    Swimmer6,
    /// swimmer15's model: 15 links.
    Swimmer15,
    /// `walker.xml` (stand, walk, run).
    Walker,
}

impl SuiteModel {
    /// Every model, domains first, in alphabetical order.
    pub const ALL: [SuiteModel; 19] = [
        SuiteModel::Acrobot,
        SuiteModel::BallInCup,
        SuiteModel::Cartpole,
        SuiteModel::Cheetah,
        SuiteModel::Finger,
        SuiteModel::Fish,
        SuiteModel::Hopper,
        SuiteModel::Humanoid,
        SuiteModel::Manipulator,
        SuiteModel::Pendulum,
        SuiteModel::Quadruped,
        SuiteModel::Reacher,
        SuiteModel::Swimmer,
        SuiteModel::Walker,
        SuiteModel::ManipulatorBringBall,
        SuiteModel::QuadrupedWalk,
        SuiteModel::QuadrupedRun,
        SuiteModel::Swimmer6,
        SuiteModel::Swimmer15,
    ];

    /// The model's name; also the stem of the file dm_control's reference data stores it in
    /// (`swimmer6` → `swimmer6.xml`).
    pub fn name(self) -> &'static str {
        match self {
            SuiteModel::Acrobot => "acrobot",
            SuiteModel::BallInCup => "ball_in_cup",
            SuiteModel::Cartpole => "cartpole",
            SuiteModel::Cheetah => "cheetah",
            SuiteModel::Finger => "finger",
            SuiteModel::Fish => "fish",
            SuiteModel::Hopper => "hopper",
            SuiteModel::Humanoid => "humanoid",
            SuiteModel::Manipulator => "manipulator",
            SuiteModel::ManipulatorBringBall => "manipulator_bring_ball",
            SuiteModel::Pendulum => "pendulum",
            SuiteModel::Quadruped => "quadruped",
            SuiteModel::QuadrupedWalk => "quadruped_walk",
            SuiteModel::QuadrupedRun => "quadruped_run",
            SuiteModel::Reacher => "reacher",
            SuiteModel::Swimmer => "swimmer",
            SuiteModel::Swimmer6 => "swimmer6",
            SuiteModel::Swimmer15 => "swimmer15",
            SuiteModel::Walker => "walker",
        }
    }

    /// The file in the XML folder the model starts from.
    pub fn template_file(self) -> &'static str {
        match self {
            SuiteModel::Acrobot => "acrobot.xml",
            SuiteModel::BallInCup => "ball_in_cup.xml",
            SuiteModel::Cartpole => "cartpole.xml",
            SuiteModel::Cheetah => "cheetah.xml",
            SuiteModel::Finger => "finger.xml",
            SuiteModel::Fish => "fish.xml",
            SuiteModel::Hopper => "hopper.xml",
            SuiteModel::Humanoid => "humanoid.xml",
            SuiteModel::Manipulator | SuiteModel::ManipulatorBringBall => "manipulator.xml",
            SuiteModel::Pendulum => "pendulum.xml",
            SuiteModel::Quadruped | SuiteModel::QuadrupedWalk | SuiteModel::QuadrupedRun => {
                "quadruped.xml"
            }
            SuiteModel::Reacher => "reacher.xml",
            SuiteModel::Swimmer | SuiteModel::Swimmer6 | SuiteModel::Swimmer15 => "swimmer.xml",
            SuiteModel::Walker => "walker.xml",
        }
    }

    /// Whether dm_control builds this model in code rather than compiling a file as stored.
    pub fn is_built_in_code(self) -> bool {
        matches!(
            self,
            SuiteModel::ManipulatorBringBall
                | SuiteModel::QuadrupedWalk
                | SuiteModel::QuadrupedRun
                | SuiteModel::Swimmer6
                | SuiteModel::Swimmer15
        )
    }

    /// The model's XML from a template's text (returned as is for file models).
    pub fn build(self, template: &str) -> Result<String, ModelError> {
        match self {
            SuiteModel::ManipulatorBringBall => manipulator_bring_ball(template),
            SuiteModel::QuadrupedWalk => quadruped(template, 10.0),
            SuiteModel::QuadrupedRun => quadruped(template, 100.0),
            SuiteModel::Swimmer6 => swimmer(template, 6),
            SuiteModel::Swimmer15 => swimmer(template, 15),
            _ => Ok(template.to_string()),
        }
    }

    /// The model's XML, from the template in `xml_dir`. Compile it with `xml_dir` as the
    /// include directory.
    pub fn xml(self, xml_dir: &Path) -> Result<String, ModelError> {
        let path = xml_dir.join(self.template_file());
        let template =
            std::fs::read_to_string(&path).map_err(|source| ModelError::Read { path, source })?;
        self.build(&template)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::default_xml_dir;

    fn template(name: &str) -> String {
        std::fs::read_to_string(default_xml_dir().join(name)).unwrap()
    }

    fn count(xml: &str, tag: &str) -> usize {
        let doc = roxmltree::Document::parse(xml).unwrap();
        doc.descendants().filter(|n| n.has_tag_name(tag)).count()
    }

    #[test]
    fn swimmer_chains_n_minus_one_segments() {
        let base = template("swimmer.xml");
        for n in [3, 6, 15] {
            let xml = swimmer(&base, n).unwrap();
            assert_eq!(count(&xml, "body"), n, "n = {n}");
            assert_eq!(count(&xml, "motor") - count(&base, "motor"), n - 1);
            assert!(xml.contains(&format!("name=\"joint_{}\"", n - 2)));
            assert!(!xml.contains(&format!("name=\"joint_{}\"", n - 1)));
        }
        let err = swimmer(&base, 2).unwrap_err().to_string();
        assert!(err.contains("at least 3"), "{err}");
    }

    #[test]
    fn swimmer_scales_tracking_cameras_and_limits() {
        let xml = swimmer(&template("swimmer.xml"), 15).unwrap();
        // 15 / 6 = 2.5: (0, -0.2, 0.5) becomes (0, -0.5, 1.25); 360 / 15 = 24 degrees.
        assert!(xml.contains("pos=\"0 -0.5 1.25\""), "{xml}");
        assert!(xml.contains("range=\"-24 24\""));
        // The head-mounted "eyes" camera is not in trackcom mode and stays put.
        assert!(xml.contains("pos=\"0 -0.058 0.005\""));
    }

    #[test]
    fn quadruped_drops_the_arena() {
        let xml = quadruped(&template("quadruped.xml"), 10.0).unwrap();
        for gone in [
            "wall_px",
            "terrain\" type",
            "<body name=\"ball\"",
            "<site name=\"target\"",
            "<rangefinder",
        ] {
            assert!(!xml.contains(gone), "{gone} is still there");
        }
        assert!(xml.contains("<hfield name=\"terrain\""), "the asset stays");
        assert!(xml.contains("size=\"10 10 .5\""));
        assert!(quadruped(&xml, f64::NAN).is_err());
        // Already removed: the builder says which element it needs.
        let err = quadruped(&xml, 10.0).unwrap_err().to_string();
        assert!(err.contains("wall_px"), "{err}");
    }

    #[test]
    fn bring_ball_keeps_only_the_ball_props() {
        let xml = manipulator_bring_ball(&template("manipulator.xml")).unwrap();
        for gone in ["\"peg\"", "\"target_peg\"", "\"slot\"", "\"cup\""] {
            assert!(!xml.contains(&format!("<body name={gone}")), "{gone}");
        }
        assert!(xml.contains("<body name=\"target_ball\""));
    }

    #[test]
    fn every_model_has_a_template_here() {
        for model in SuiteModel::ALL {
            let xml = model.xml(&default_xml_dir()).unwrap();
            assert!(xml.contains("<mujoco model="), "{}", model.name());
        }
        let err = SuiteModel::Cartpole
            .xml(Path::new("/nonexistent"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("cartpole.xml"), "{err}");
    }
}
