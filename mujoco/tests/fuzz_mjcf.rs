//! Fuzzing MJCF through `Model::from_xml_str` (MuJoCo's parser and compiler behind the C
//! guard), then `Data::new` and a few steps of whatever compiled: every mutant must end in a
//! model or an error, never a panic, an abort or a hang. ≈ 30 s here; hours by hand with
//! `D3RQ_FUZZ_SECONDS` (see the fuzzkit crate).

use std::path::PathBuf;
use std::sync::Arc;

use fuzzkit::{Campaign, CappedAlloc, Mutator, Outcome};
use mujoco::{Data, Model};

#[global_allocator]
static ALLOC: CappedAlloc = CappedAlloc::new(1 << 30);

fn xml_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../xml")
}

/// Attribute values that stress MuJoCo's number parsing and its size computations.
const VALUES: [&str; 16] = [
    "0",
    "-1",
    "1e308",
    "-1e308",
    "nan",
    "inf",
    "1e-300",
    "2147483647",
    "2147483648",
    "1000000000",
    "1e9 1e9 1e9",
    "0 0 0 0",
    "",
    "x",
    "1 2 3 4 5 6 7 8 9 10 11 12",
    "-0",
];

/// Elements that ask MuJoCo for absurd sizes or degenerate physics.
const INSERTS: [&str; 8] = [
    r#"<size njmax="1000000000" nconmax="1000000000"/>"#,
    r#"<size nstack="2000000000"/>"#,
    r#"<option timestep="0"/>"#,
    r#"<option timestep="-1" iterations="0"/>"#,
    r#"<size nuser_body="100000"/>"#,
    r#"<statistic extent="0" meansize="nan"/>"#,
    r#"<option gravity="1e308 1e308 1e308"/>"#,
    r#"<visual><quality shadowsize="1000000000"/></visual>"#,
];

/// XML-aware mutations: an attribute value replaced, an element line repeated or removed,
/// a stressing element inserted after `<mujoco ...>`.
fn mutate_xml(m: &mut Mutator, input: &[u8]) -> Option<Vec<u8>> {
    let text = std::str::from_utf8(input).ok()?;
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    if lines.is_empty() {
        return None;
    }
    for _ in 0..1 + m.below(3) {
        let i = m.below(lines.len());
        match m.below(4) {
            0 => {
                // Replace the value of one attribute on line i.
                let line = &lines[i];
                let quotes: Vec<usize> = line.match_indices('"').map(|(k, _)| k).collect();
                if quotes.len() >= 2 {
                    let pair = m.below(quotes.len() / 2);
                    let (a, b) = (quotes[2 * pair], quotes[2 * pair + 1]);
                    let value = *m.pick(&VALUES);
                    lines[i] = format!("{}{}{}", &line[..=a], value, &line[b..]);
                }
            }
            1 => {
                let copies = 1 + m.below(40);
                let line = lines[i].clone();
                for _ in 0..copies {
                    lines.insert(i, line.clone());
                }
            }
            2 => {
                lines.remove(i);
                if lines.is_empty() {
                    return Some(Vec::new());
                }
            }
            _ => {
                let at = lines
                    .iter()
                    .position(|l| l.trim_start().starts_with("<mujoco"))
                    .map_or(0, |p| p + 1);
                lines.insert(at, m.pick(&INSERTS).to_string());
            }
        }
    }
    Some(lines.join("\n").into_bytes())
}

fn load_and_step(bytes: &[u8]) -> Outcome {
    // from_xml_str takes a &str: bytes that are not UTF-8 reach MuJoCo with U+FFFD in their
    // place (as a file read by a caller with from_utf8_lossy would).
    let xml = String::from_utf8_lossy(bytes);
    let model = match Model::from_xml_str(&xml, xml_dir()) {
        Ok(m) => Arc::new(m),
        Err(e) => return Outcome::Refused(e.to_string()),
    };
    let mut data = match Data::new(model) {
        Ok(d) => d,
        Err(e) => return Outcome::Refused(format!("data: {e}")),
    };
    for _ in 0..5 {
        if let Err(e) = data.step() {
            return Outcome::Refused(format!("step: {e}"));
        }
    }
    Outcome::Accepted
}

#[test]
fn mjcf_mutants_load_or_are_refused() {
    let corpus: Vec<Vec<u8>> = ["cartpole.xml", "pendulum.xml", "acrobot.xml", "reacher.xml"]
        .iter()
        .map(|f| std::fs::read(xml_dir().join(f)).expect("DMC XML in xml/"))
        .collect();
    let report =
        Campaign::new("mjcf", 30)
            .allocator(&ALLOC)
            .run(&corpus, Some(&mutate_xml), load_and_step);
    report.assert_clean();
    assert!(
        report.accepted > report.corpus as u64,
        "some mutants still compile"
    );
}
