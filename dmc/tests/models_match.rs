//! Our MJCF models (the workspace's `xml/`) compile to the same MuJoCo model as
//! dm_control's originals (`../shared/dmc-reference/xml/`).
//!
//! For each of the 14 domains and the 5 models dm_control builds in code, this compiles ours
//! and the official file and compares every size and every array of `mjModel` (transcribed
//! from MuJoCo's own field list, `mjxmacro.h`), plus `mjOption`, `mjVisual` and
//! `mjStatistic`, to 1e-9 relative. Names are compared as text. For the code-built models it
//! also runs our builders on dm_control's templates, which must give dm_control's generated
//! models too: the builders do what dm_control's `make_model` functions do.
//!
//! Textures with `mark="random"` (the sky's stars, manipulator's backdrop) are drawn with the
//! C library's `rand()`; MuJoCo 2.2.2 calls `srand(123)` at the start of every compile, so
//! their pixels are reproducible and compared like everything else.

#[path = "models_match/compare.rs"]
mod compare;
#[path = "models_match/fields.rs"]
mod fields;

use std::path::{Path, PathBuf};

use dmc::env::default_xml_dir;
use dmc::models::SuiteModel;
use mujoco::Model;

use compare::{compare_models, Report, TOLERANCE};

fn reference_xml_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/dmc-reference/xml")
}

fn compile_str(xml: &str, include_dir: &Path, what: &str) -> Model {
    Model::from_xml_str(xml, include_dir).unwrap_or_else(|e| panic!("{what} does not compile: {e}"))
}

fn compile_path(path: &Path) -> Model {
    Model::from_xml_path(path)
        .unwrap_or_else(|e| panic!("{} does not compile: {e}", path.display()))
}

struct Row {
    model: &'static str,
    source: &'static str,
    counts: String,
    report: Report,
}

#[test]
fn every_model_compiles_to_dm_controls() {
    let ours_dir = default_xml_dir();
    let reference_dir = reference_xml_dir();
    assert!(
        reference_dir.join("cartpole.xml").is_file(),
        "dm_control's XMLs are missing from {}; the golden data must be at ../shared relative to the repository root",
        reference_dir.display()
    );
    let mut rows = Vec::new();
    for model in SuiteModel::ALL {
        let official_file = reference_dir.join(format!("{}.xml", model.name()));
        let theirs = compile_path(&official_file);

        let xml = model
            .xml(&ours_dir)
            .unwrap_or_else(|e| panic!("{}: {e}", model.name()));
        let ours = compile_str(&xml, &ours_dir, &format!("our {}", model.name()));
        rows.push(row(model, "xml/", &ours, &theirs));

        if model.is_built_in_code() {
            // Our builder on dm_control's own template.
            let xml = model
                .xml(&reference_dir)
                .unwrap_or_else(|e| panic!("{} from dm_control's template: {e}", model.name()));
            let built = compile_str(&xml, &reference_dir, model.name());
            rows.push(row(model, "builder(dm_control)", &built, &theirs));
        }
    }

    println!();
    println!(
        "{:<24} {:<20} {:<44} {:>6} {:>8} {:>10}  worst value",
        "model", "ours from", "sizes", "arrays", "values", "max rel"
    );
    for r in &rows {
        println!(
            "{:<24} {:<20} {:<44} {:>6} {:>8} {:>10.2e}  {}",
            r.model,
            r.source,
            r.counts,
            format!("{}/{}", r.report.identical_arrays, r.report.arrays),
            r.report.values,
            r.report.max_rel,
            r.report.worst.as_deref().unwrap_or("all bit-identical")
        );
    }
    let failures: Vec<String> = rows
        .iter()
        .flat_map(|r| {
            r.report
                .failures
                .iter()
                .map(move |f| format!("{} ({}): {f}", r.model, r.source))
        })
        .collect();
    assert!(
        failures.is_empty(),
        "{} differences above {TOLERANCE:e}:\n{}",
        failures.len(),
        failures.join("\n")
    );
    assert_eq!(rows.len(), 19 + 5);
}

fn row(model: SuiteModel, source: &'static str, ours: &Model, theirs: &Model) -> Row {
    let m = ours.raw();
    Row {
        model: model.name(),
        source,
        counts: format!(
            "b{} j{} g{} s{} a{} sen{} cam{} l{} tex{} mat{}",
            m.nbody, m.njnt, m.ngeom, m.nsite, m.nu, m.nsensor, m.ncam, m.nlight, m.ntex, m.nmat
        ),
        report: compare_models(m, theirs.raw()),
    }
}
