//! The configuration's sections: the TOML a run writes and `trainer config` prints groups its
//! keys under `[run]`, `[schedule]`, `[env]`, `[agent]`, `[distributional]`, `[replay]`,
//! `[distributed]`, `[compute]` and `[output]`, and `--set section.key=value` names one. The
//! keys stay unique across sections and no section has a key's name, so a flat file (every
//! run written before the sections) and a flat `--set key=value` read as before.

use toml::{Table, Value};

use super::ConfigError;

/// Each section and its keys, in the order the TOML is written.
pub const SECTIONS: &[(&str, &[&str])] = &[
    ("run", &["task", "obs", "critic", "seed", "difficulty"]),
    (
        "schedule",
        &[
            "train_frames",
            "seed_frames",
            "eval_every_frames",
            "eval_episodes",
            "checkpoint_every_frames",
        ],
    ),
    ("env", &["action_repeat", "frame_stack"]),
    (
        "agent",
        &[
            "discount",
            "nstep",
            "batch_size",
            "lr",
            "feature_dim",
            "hidden_dim",
            "critic_tau",
            "update_every_steps",
            "stddev_schedule",
            "stddev_clip",
        ],
    ),
    ("distributional", &["num_atoms", "v_min", "r_max", "v_max"]),
    (
        "replay",
        &["replay_capacity", "prefetch_batches", "save_replay"],
    ),
    (
        "distributed",
        &[
            "actors",
            "actor_sync_every",
            "actor_processes",
            "worker_timeout_seconds",
        ],
    ),
    (
        "compute",
        &[
            "device",
            "threads",
            "precision",
            "mlp_precision",
            "channels_last",
            "conv_kernels",
        ],
    ),
    ("output", &["runs_dir", "save_gif"]),
];

/// The section that holds `key`.
pub fn section_of(key: &str) -> Option<&'static str> {
    SECTIONS
        .iter()
        .find(|(_, keys)| keys.contains(&key))
        .map(|(section, _)| *section)
}

fn section_names() -> String {
    SECTIONS
        .iter()
        .map(|(s, _)| *s)
        .collect::<Vec<_>>()
        .join(", ")
}

/// Where `key` of `[section]` is wrong: an unknown section, or a key of another section (or
/// of none).
fn misplaced(section: &str, key: &str, source_name: &str) -> Option<ConfigError> {
    let Some((_, keys)) = SECTIONS.iter().find(|(s, _)| *s == section) else {
        return Some(ConfigError::Schema(format!(
            "{source_name}: unknown section `[{section}]`; the sections are {}",
            section_names()
        )));
    };
    if keys.contains(&key) {
        return None;
    }
    let reason = match section_of(key) {
        Some(home) => format!("`{key}` belongs in `[{home}]`, not `[{section}]`"),
        None => format!("unknown key `{key}` in `[{section}]`"),
    };
    Some(ConfigError::Schema(format!("{source_name}: {reason}")))
}

/// `table` with each section's keys brought to the top level (flat keys stay as they are).
/// An unknown section, a key in a section that does not hold it, and a key given both flat and
/// in its section are errors naming `source_name`.
pub fn flatten(table: Table, source_name: &str) -> Result<Table, ConfigError> {
    let mut flat = Table::new();
    let put = |flat: &mut Table, key: String, value: Value| {
        if flat.contains_key(&key) {
            return Err(ConfigError::Schema(format!(
                "{source_name}: `{key}` is given twice (flat and in its section)"
            )));
        }
        flat.insert(key, value);
        Ok(())
    };
    for (key, value) in table {
        match value {
            // A table where a key is expected is a section (no key takes a table).
            Value::Table(inner) if section_of(&key).is_none() => {
                for (k, v) in inner {
                    if let Some(e) = misplaced(&key, &k, source_name) {
                        return Err(e);
                    }
                    put(&mut flat, k, v)?;
                }
            }
            value => put(&mut flat, key, value)?,
        }
    }
    Ok(flat)
}

/// A `--set` key as the flat key it names: `agent.lr` is `lr` (checked against the section);
/// a flat key is itself.
pub fn flat_key(key: &str) -> Result<String, ConfigError> {
    match key.split_once('.') {
        Some((section, k)) => match misplaced(section, k, &format!("--set {key}")) {
            Some(e) => Err(e),
            None => Ok(k.to_string()),
        },
        None => Ok(key.to_string()),
    }
}

/// A flat table as TOML text grouped into [`SECTIONS`], sections and keys in their order
/// (toml's tables sort their keys); a key no section holds goes first, at the top level (none
/// of a [`super::Config`]'s own keys).
pub fn to_sectioned_toml(flat: &Table) -> String {
    let mut text = String::new();
    for (key, value) in flat.iter().filter(|(k, _)| section_of(k).is_none()) {
        text.push_str(&format!("{key} = {value}\n"));
    }
    for (section, keys) in SECTIONS {
        let present: Vec<(&str, &Value)> = keys
            .iter()
            .filter_map(|k| flat.get(*k).map(|v| (*k, v)))
            .collect();
        if present.is_empty() {
            continue;
        }
        if !text.is_empty() {
            text.push('\n');
        }
        text.push_str(&format!("[{section}]\n"));
        for (key, value) in present {
            text.push_str(&format!("{key} = {value}\n"));
        }
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_key_of_the_config_is_in_exactly_one_section() {
        let config = crate::config::Config::resolve(&Default::default()).unwrap();
        let Ok(Value::Table(flat)) = Value::try_from(&config) else {
            panic!("the config serialises to a table");
        };
        let mut listed: Vec<&str> = SECTIONS
            .iter()
            .flat_map(|(_, k)| k.iter().copied())
            .collect();
        let n = listed.len();
        for (section, _) in SECTIONS {
            assert!(
                section_of(section).is_none(),
                "section `{section}` has a key's name"
            );
        }
        listed.sort_unstable();
        listed.dedup();
        assert_eq!(listed.len(), n, "a key listed twice");
        for key in flat.keys() {
            assert!(section_of(key).is_some(), "`{key}` is in no section");
        }
        // v_max is optional (absent: derived), so it may be missing from the table.
        assert!(
            flat.len() == n || flat.len() + 1 == n,
            "{n} listed, {} keys",
            flat.len()
        );
    }

    #[test]
    fn sections_flatten_and_misplaced_keys_are_named() {
        let t: Table = "seed = 3\n[agent]\nlr = 0.5\n[replay]\nreplay_capacity = 9\n"
            .parse()
            .unwrap();
        let flat = flatten(t, "f.toml").unwrap();
        assert_eq!(flat.get("lr").and_then(Value::as_float), Some(0.5));
        assert_eq!(flat.get("seed").and_then(Value::as_integer), Some(3));
        assert_eq!(
            flat.get("replay_capacity").and_then(Value::as_integer),
            Some(9)
        );

        let wrong: Table = "[replay]\nlr = 0.5\n".parse().unwrap();
        let e = flatten(wrong, "f.toml").unwrap_err().to_string();
        assert!(
            e.contains("`lr` belongs in `[agent]`, not `[replay]`"),
            "{e}"
        );
        let unknown: Table = "[learner]\nlr = 0.5\n".parse().unwrap();
        let e = flatten(unknown, "f.toml").unwrap_err().to_string();
        assert!(
            e.contains("unknown section `[learner]`") && e.contains("agent"),
            "{e}"
        );
        let twice: Table = "lr = 1.0\n[agent]\nlr = 0.5\n".parse().unwrap();
        let e = flatten(twice, "f.toml").unwrap_err().to_string();
        assert!(e.contains("`lr` is given twice"), "{e}");

        assert_eq!(flat_key("agent.lr").unwrap(), "lr");
        assert_eq!(flat_key("lr").unwrap(), "lr");
        let e = flat_key("replay.lr").unwrap_err().to_string();
        assert!(
            e.contains("--set replay.lr") && e.contains("[agent]"),
            "{e}"
        );
    }

    #[test]
    fn grouping_puts_each_key_under_its_section_in_order() {
        let flat: Table = "save_gif = true\nlr = 0.5\nnstep = 3\ntask = \"x\"\n"
            .parse()
            .unwrap();
        let text = to_sectioned_toml(&flat);
        assert_eq!(
            text,
            "[run]\ntask = \"x\"\n\n[agent]\nnstep = 3\nlr = 0.5\n\n[output]\nsave_gif = true\n"
        );
        let back: Table = text.parse().unwrap();
        assert_eq!(flatten(back, "t").unwrap(), flat);
    }
}
