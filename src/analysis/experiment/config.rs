//! The experiment's effective configuration: [`ExperimentOptions`] (trials, locations, seed) and the
//! base [`WorldConfig`] of every trial, as one tree of friendly sections that `--print-config`
//! prints, `--config-file` reads and `--set KEY=VALUE` changes (`docs/experiment.md` §8).
//!
//! The tree is built generically from the serde form of the two: nothing here lists the
//! controller's, the session's or the devices' fields, so a field added to any of them shows up
//! under its section at once. Only the **top-level** fields of `WorldConfig` are placed by hand, in
//! [`WORLD_SECTIONS`] (one line each); one not listed there appears under `[world]`.
//!
//! Every change goes through serde: the value is put at its key in the tree, the tree is
//! deserialised back into the typed structs (every one `deny_unknown_fields`), which checks the
//! value's type, and serialised again, so the tree always holds what the structs hold. Nulls (an
//! `Option` that is unset) are kept: the tree is a `serde_json::Value`, since TOML has no null.

use std::path::Path;

use controller::Mode;
use mock_hw::phantom::Preset;
use serde::{Deserialize, Deserializer, Serialize};
use serde_json::{Map, Value};

use super::keytree::{
    depth, emit_table, get, leaves, nearest, put, segments, take, toml_to_json, value_from_text,
};
use super::{ExperimentOptions, parse_locations};
use crate::sim::world::{World, WorldConfig, WorldError};

/// Where the top-level fields of [`WorldConfig`] go: (field path in `WorldConfig`'s serde form,
/// key in the effective configuration). A field not listed goes to `world.FIELD`. **A new
/// `WorldConfig` field that belongs to a section needs one line here** (e.g. the phantom's
/// `material` below, which lands as `phantom.material`).
pub const WORLD_SECTIONS: &[(&str, &str)] = &[
    ("session.controller", "controller"),
    ("session", "session"),
    ("geometry", "geometry"),
    ("surface_offset_mm", "phantom.surface_offset_mm"),
    ("material", "phantom.material"),
    ("nodule_material", "phantom.nodule_material"),
    ("modulus_kpa", "phantom.modulus_kpa"),
    ("relaxation", "phantom.relaxation"),
    ("thickness_mm", "phantom.thickness_mm"),
    ("site", "phantom.site"),
    ("contact", "phantom.contact"),
    ("moving_contact", "phantom.moving_contact"),
    ("sensor_rate_hz", "sensor.rate_hz"),
    ("sensor_records_per_datagram", "sensor.records_per_datagram"),
    ("sensor_noise_n", "sensor.noise_n"),
    ("gauge_offset", "sensor.gauge_offset"),
    ("robot", "robot"),
    ("fanuc_link", "robot.link"),
    ("link_delay_ms", "network.link_delay_ms"),
    ("faults", "network.faults"),
];

/// `WorldConfig` fields the protocol sets per trial, which are therefore not keys: the world's
/// seed (from `experiment.seed`, [`super::trial_seed`]), the preset (from `experiment.locations`)
/// and a full phantom description (which would replace every location).
const PER_TRIAL: &[&str] = &["seed", "preset", "phantom"];

/// Keys the world derives for every trial, printed as comments and refused by `--set`: (key, what
/// it is derived from).
pub const DERIVED: &[(&str, &str)] = &[
    (
        "controller.geometry.start_mm",
        "[geometry]: the start pose above the site",
    ),
    (
        "controller.geometry.z_floor_mm",
        "[geometry]: the floor below the surface",
    ),
    ("controller.ar.seed", "the trial's seed"),
    (
        "session.safety.box_min_mm",
        "[geometry]: the box around the site",
    ),
    (
        "session.safety.box_max_mm",
        "[geometry]: the box around the site",
    ),
    (
        "session.safety.z_floor_mm",
        "[geometry]: the floor below the surface",
    ),
    ("session.safety.step_mm_max", "geometry.step_max_mm"),
    (
        "session.safety.retract_z_mm",
        "geometry.retract_above_surface_mm",
    ),
    ("robot.envelope", "[geometry]"),
    ("robot.home", "[geometry] and session.tool_wpr"),
    ("robot.seed", "the trial's seed"),
    ("robot.link.envelope", "[geometry]"),
    ("network.faults.netft.seed", "the trial's seed"),
    ("network.faults.robot.seed", "the trial's seed"),
];

/// The sections in the order `--print-config` prints them (others follow, sorted).
const SECTION_ORDER: &[&str] = &[
    "experiment",
    "controller",
    "session",
    "geometry",
    "phantom",
    "sensor",
    "robot",
    "network",
    "world",
];

/// Why a setting was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// No such key.
    #[error("{origin}: unknown key `{key}`{}", suggestion_text(.suggestion.as_deref()))]
    UnknownKey {
        /// The key given.
        key: String,
        /// Where it was given (`--set …`, a file name).
        origin: String,
        /// The nearest valid key, if any.
        suggestion: Option<String>,
    },
    /// The key is derived per trial and cannot be set.
    #[error("{origin}: `{key}` is derived for every trial from {from}; it cannot be set")]
    Derived {
        /// The key given.
        key: String,
        /// Where it was given.
        origin: String,
        /// What it is derived from.
        from: &'static str,
    },
    /// The key names a table, and the value is not one.
    #[error("{origin}: `{key}` is a table (keys: {keys}); set one of its keys or give a table")]
    Table {
        /// The key given.
        key: String,
        /// Where it was given.
        origin: String,
        /// The table's keys, comma-separated.
        keys: String,
    },
    /// The value does not fit the key.
    #[error("{origin}: bad value for `{key}`: {message}")]
    BadValue {
        /// The key.
        key: String,
        /// Where it was given.
        origin: String,
        /// Why (serde's words: the type expected, the variants allowed).
        message: String,
    },
    /// `--set` or `--grid` text is not `KEY=VALUE`.
    #[error("{flag} {text:?}: expected KEY=VALUE (e.g. controller.ar.c=0.02)")]
    Assignment {
        /// The flag (`--set`, `--grid`).
        flag: &'static str,
        /// The text given.
        text: String,
    },
    /// A configuration file could not be read or parsed.
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: String,
        /// Why.
        message: String,
    },
    /// The values are each well-formed but the whole is invalid (a range, a relation).
    #[error("invalid configuration{}: {message}", key_text(.key.as_deref()))]
    Invalid {
        /// The key at fault, when known.
        key: Option<String>,
        /// Why.
        message: String,
    },
}

fn suggestion_text(suggestion: Option<&str>) -> String {
    suggestion.map_or_else(String::new, |s| format!("; did you mean `{s}`?"))
}

fn key_text(key: Option<&str>) -> String {
    key.map_or_else(String::new, |k| format!(" (`{k}`)"))
}

/// The `[experiment]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ExperimentSection {
    /// Trials per location and mode.
    trials: u32,
    /// Locations, in report order.
    #[serde(
        serialize_with = "serialize_locations",
        deserialize_with = "deserialize_locations"
    )]
    locations: Vec<Preset>,
    /// The experiment seed.
    seed: u64,
}

fn serialize_locations<S: serde::Serializer>(
    locations: &[Preset],
    serializer: S,
) -> Result<S::Ok, S::Error> {
    serializer.collect_seq(locations.iter().map(|p| p.name()))
}

/// `["none", "nodule-3"]`, `["none", 3]`, `"none,3"` or `12`.
fn deserialize_locations<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Preset>, D::Error> {
    use serde::de::Error as _;
    let token = |v: &Value| match v {
        Value::String(s) => Ok(s.clone()),
        Value::Number(n) => Ok(n.to_string()),
        other => Err(D::Error::custom(format!(
            "a location is a name or a nodule diameter, not {other}"
        ))),
    };
    let text = match Value::deserialize(d)? {
        Value::Array(items) => items
            .iter()
            .map(token)
            .collect::<Result<Vec<_>, _>>()?
            .join(","),
        other => token(&other)?,
    };
    parse_locations(&text).map_err(|e| D::Error::custom(e.to_string()))
}

/// The effective configuration of `palpate experiment` and of every point of `palpate sweep`.
#[derive(Debug, Clone, PartialEq)]
pub struct ExperimentConfig {
    tree: Value,
    options: ExperimentOptions,
}

/// The sectioned tree of `options` (trials, locations, seed and the base world).
fn tree_of(options: &ExperimentOptions) -> Result<Value, String> {
    let section = ExperimentSection {
        trials: options.trials,
        locations: options.locations.clone(),
        seed: options.seed,
    };
    let mut world = serde_json::to_value(&options.world).map_err(|e| e.to_string())?;
    let mut tree = Map::new();
    tree.insert(
        "experiment".into(),
        serde_json::to_value(&section).map_err(|e| e.to_string())?,
    );
    for field in PER_TRIAL {
        take(&mut world, field);
    }
    // The most nested fields first: `session.controller` leaves `session` before it moves.
    let mut moves: Vec<&(&str, &str)> = WORLD_SECTIONS.iter().collect();
    moves.sort_by_key(|(from, _)| std::cmp::Reverse(depth(from)));
    for (from, to) in moves {
        if let Some(v) = take(&mut world, from) {
            put(&mut tree, to, v)?;
        }
    }
    if let Value::Object(rest) = world {
        for (k, v) in rest {
            put(&mut tree, &format!("world.{k}"), v)?;
        }
    }
    Ok(Value::Object(tree))
}

/// The typed options of a sectioned tree (serde's message on a mismatch).
fn options_of(tree: &Value) -> Result<ExperimentOptions, String> {
    let mut tree = tree.clone();
    let section: ExperimentSection =
        serde_json::from_value(take(&mut tree, "experiment").unwrap_or(Value::Null))
            .map_err(|e| format!("{e}"))?;
    let mut world = Map::new();
    // The most nested keys first: `robot.link` leaves `robot` before it moves.
    let mut moves: Vec<&(&str, &str)> = WORLD_SECTIONS.iter().collect();
    moves.sort_by_key(|(_, to)| std::cmp::Reverse(depth(to)));
    for (from, to) in moves {
        if let Some(v) = take(&mut tree, to) {
            put(&mut world, from, v)?;
        }
    }
    if let Some(Value::Object(rest)) = take(&mut tree, "world") {
        for (k, v) in rest {
            put(&mut world, &k, v)?;
        }
    }
    // Sections emptied by the moves are left as empty tables; anything else is not a key.
    if let Value::Object(left) = &tree
        && let Some((k, _)) = left
            .iter()
            .find(|(_, v)| !matches!(v, Value::Object(m) if m.is_empty()))
    {
        return Err(format!("unknown section `{k}`"));
    }
    let world: WorldConfig =
        serde_json::from_value(Value::Object(world)).map_err(|e| e.to_string())?;
    Ok(ExperimentOptions {
        trials: section.trials,
        locations: section.locations,
        seed: section.seed,
        world,
        threads: None,
    })
}

fn derived(key: &str) -> Option<&'static str> {
    DERIVED
        .iter()
        .find(|(k, _)| key == *k || key.starts_with(&format!("{k}.")))
        .map(|(_, from)| *from)
}

/// Splits `KEY=VALUE`.
pub fn split_assignment<'a>(
    flag: &'static str,
    text: &'a str,
) -> Result<(&'a str, &'a str), ConfigError> {
    match text.split_once('=') {
        Some((k, v)) if !k.trim().is_empty() => Ok((k.trim(), v.trim())),
        _ => Err(ConfigError::Assignment {
            flag,
            text: text.to_owned(),
        }),
    }
}

impl ExperimentConfig {
    /// The effective configuration of `options` (its `threads` is not part of it).
    pub fn new(options: &ExperimentOptions) -> Result<Self, ConfigError> {
        let options = ExperimentOptions {
            threads: None,
            ..options.clone()
        };
        let invalid = |message| ConfigError::Invalid { key: None, message };
        let tree = tree_of(&options).map_err(invalid)?;
        // Normalised through the same path every change takes.
        let options = options_of(&tree).map_err(invalid)?;
        let tree = tree_of(&options).map_err(invalid)?;
        Ok(Self { tree, options })
    }

    /// The typed options (trials, locations, seed, base world; `threads` is `None`).
    pub const fn options(&self) -> &ExperimentOptions {
        &self.options
    }

    /// The sectioned tree (as `sweep.json` carries it).
    pub const fn tree(&self) -> &Value {
        &self.tree
    }

    /// The value at `key`, if it is one.
    pub fn get(&self, key: &str) -> Option<&Value> {
        get(&self.tree, key)
    }

    /// Every key that can be set, in print order (derived keys left out).
    pub fn keys(&self) -> Vec<String> {
        let mut out = Vec::new();
        leaves(&self.tree, "", &mut out);
        out.retain(|k| derived(k).is_none());
        out
    }

    fn unknown(&self, key: &str, origin: &str) -> ConfigError {
        let keys = self.keys();
        ConfigError::UnknownKey {
            key: key.to_owned(),
            origin: origin.to_owned(),
            suggestion: nearest(key, &keys).map(str::to_owned),
        }
    }

    /// Checks that `key` can be set and returns what it holds now.
    fn target(&self, key: &str, origin: &str) -> Result<&Value, ConfigError> {
        if let Some(from) = derived(key) {
            return Err(ConfigError::Derived {
                key: key.to_owned(),
                origin: origin.to_owned(),
                from,
            });
        }
        if segments(key).iter().any(|s| s.is_empty()) {
            return Err(self.unknown(key, origin));
        }
        get(&self.tree, key).ok_or_else(|| self.unknown(key, origin))
    }

    /// `--set KEY=VALUE` (or a `--grid` value): VALUE is read as TOML, else taken as a string.
    pub fn set_text(&mut self, key: &str, text: &str, origin: &str) -> Result<(), ConfigError> {
        let value = value_from_text(text, Some(self.target(key, origin)?));
        self.set_value(key, value, origin)
    }

    /// Sets `key` to `value`. A table key takes a table, key by key. The value must fit the
    /// key's type (serde decides: an integer fits a float, `"predicted"` fits an enum that has
    /// it); on an error nothing changes.
    pub fn set_value(&mut self, key: &str, value: Value, origin: &str) -> Result<(), ConfigError> {
        let target = self.target(key, origin)?;
        match (target, value) {
            (Value::Object(map), Value::Object(items)) if !map.is_empty() => {
                for (k, v) in items {
                    self.set_value(&format!("{key}.{k}"), v, origin)?;
                }
                Ok(())
            }
            (Value::Object(map), _) if !map.is_empty() => Err(ConfigError::Table {
                key: key.to_owned(),
                origin: origin.to_owned(),
                keys: map.keys().cloned().collect::<Vec<_>>().join(", "),
            }),
            (_, value) => {
                let mut tree = self.tree.clone();
                let bad = |message: String| ConfigError::BadValue {
                    key: key.to_owned(),
                    origin: origin.to_owned(),
                    message,
                };
                let segs = segments(key);
                let (last, parents) = segs.split_last().ok_or_else(|| bad("empty key".into()))?;
                let mut node = &mut tree;
                for seg in parents {
                    node = node
                        .get_mut(*seg)
                        .ok_or_else(|| bad(format!("no table `{seg}`")))?;
                }
                let slot = node
                    .get_mut(*last)
                    .ok_or_else(|| bad(format!("no key `{last}`")))?;
                *slot = value;
                let options = options_of(&tree).map_err(bad)?;
                self.tree = tree_of(&options).map_err(bad)?;
                self.options = options;
                Ok(())
            }
        }
    }

    /// Applies a TOML document of this layout (every key optional), `origin` naming it in errors.
    pub fn apply_toml(&mut self, text: &str, origin: &str) -> Result<(), ConfigError> {
        let table: toml::Table = toml::from_str(text).map_err(|e| ConfigError::File {
            path: origin.to_owned(),
            message: e.to_string().trim_end().to_owned(),
        })?;
        self.apply_table(&table, "", origin)
    }

    /// Each leaf of `table` in turn; a table meets a key that is unset (`null`) whole.
    fn apply_table(
        &mut self,
        table: &toml::Table,
        prefix: &str,
        origin: &str,
    ) -> Result<(), ConfigError> {
        for (k, v) in table {
            let key = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                toml::Value::Table(t) if !matches!(self.get(&key), Some(Value::Null)) => {
                    self.apply_table(t, &key, origin)?;
                }
                other => {
                    let value = toml_to_json(other).map_err(|()| ConfigError::BadValue {
                        key: key.clone(),
                        origin: origin.to_owned(),
                        message: "not a finite number".into(),
                    })?;
                    self.set_value(&key, value, origin)?;
                }
            }
        }
        Ok(())
    }

    /// Reads and applies a `--config-file`.
    pub fn apply_file(&mut self, path: &Path) -> Result<(), ConfigError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::File {
            path: origin.clone(),
            message: e.to_string(),
        })?;
        self.apply_toml(&text, &origin)
    }

    /// Checks the whole: the protocol's options and the world every trial builds (ranges,
    /// relations, a stable AR model, the safety limits).
    pub fn validate(&self) -> Result<(), ConfigError> {
        super::validate(&self.options).map_err(|e| ConfigError::Invalid {
            key: Some("experiment".into()),
            message: e.to_string(),
        })?;
        let location = self
            .options
            .locations
            .first()
            .copied()
            .unwrap_or(Preset::None);
        let world = WorldConfig {
            preset: location,
            ..self.options.world.clone()
        };
        World::new(world, Mode::Static)
            .map(|_| ())
            .map_err(|e| ConfigError::Invalid {
                key: world_error_key(&e),
                message: e.to_string(),
            })
    }

    /// The configuration as TOML: every key with its value; unset values and keys derived per
    /// trial as comments. Read back with [`ExperimentConfig::apply_toml`] it gives the same.
    pub fn to_toml(&self) -> String {
        let mut out = String::from(
            "# palpate experiment: the effective configuration. Every key below can be given with\n\
             # --set KEY=VALUE (KEY the dotted path, e.g. controller.ar.c) or in a --config-file of\n\
             # this layout (every key optional). Commented keys are unset or derived for every trial.\n",
        );
        let Value::Object(map) = &self.tree else {
            return out;
        };
        let mut sections: Vec<&String> = map.keys().collect();
        sections.sort_by_key(|k| {
            (
                SECTION_ORDER
                    .iter()
                    .position(|s| s == k)
                    .unwrap_or(SECTION_ORDER.len()),
                (*k).clone(),
            )
        });
        for k in sections {
            emit_table(&mut out, k, &map[k], &derived);
        }
        out
    }
}

/// The effective key of a world error's field, where it names one.
fn world_error_key(e: &WorldError) -> Option<String> {
    match e {
        WorldError::OutOfRange { field, .. } => {
            let field: &str = field;
            let field = field.split('.').next().unwrap_or(field);
            Some(
                WORLD_SECTIONS
                    .iter()
                    .find(|(from, _)| *from == field)
                    .map_or_else(|| format!("world.{field}"), |(_, to)| (*to).to_owned()),
            )
        }
        WorldError::Session(crate::host::session::SessionError::Controller(
            controller::ConfigError::OutOfRange { field, .. }
            | controller::ConfigError::Relation { field, .. },
        )) => Some(format!("controller.{field}")),
        WorldError::Session(crate::host::session::SessionError::TareWindow { .. }) => {
            Some("session.tare_ms".into())
        }
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> ExperimentConfig {
        ExperimentConfig::new(&ExperimentOptions::default()).unwrap()
    }

    #[test]
    fn the_default_world_maps_one_to_one_and_every_derived_key_exists() {
        let c = config();
        assert_eq!(c.options(), &ExperimentOptions::default());
        for (key, _) in DERIVED {
            assert!(c.get(key).is_some(), "derived key {key} is not in the tree");
        }
        let keys = c.keys();
        for key in [
            "experiment.trials",
            "experiment.locations",
            "experiment.seed",
            "controller.ar.c",
            "controller.autonomous.ar_feedback",
            "session.tare_ms",
            "geometry.site_mm",
            "phantom.surface_offset_mm",
            "sensor.rate_hz",
            "sensor.noise_n",
            "sensor.gauge_offset.force_n",
            "robot.latency_ms",
            "network.link_delay_ms",
            "world.max_sim_s",
        ] {
            assert!(keys.iter().any(|k| k == key), "{key} missing from {keys:?}");
        }
        assert!(!keys.iter().any(|k| k == "controller.ar.seed"));
        assert!(c.get("world.seed").is_none() && c.get("world.preset").is_none());
        assert!(c.get("session.controller").is_none());
    }

    #[test]
    fn a_set_keeps_the_type_and_reaches_the_typed_world() {
        let mut c = config();
        c.set_text("controller.ar.c", "0.02", "--set").unwrap();
        c.set_text("controller.autonomous.ar_feedback", "predicted", "--set")
            .unwrap();
        c.set_text("network.link_delay_ms", "1", "--set").unwrap();
        c.set_text("experiment.locations", "none,12", "--set")
            .unwrap();
        let o = c.options();
        assert!((o.world.session.controller.ar.c - 0.02).abs() < 1e-15);
        assert!((o.world.link_delay_ms - 1.0).abs() < 1e-15);
        assert_eq!(o.locations, vec![Preset::None, Preset::Nodule12]);
        assert_eq!(
            c.get("network.link_delay_ms"),
            Some(&serde_json::json!(1.0))
        );
        assert_eq!(
            c.get("controller.autonomous.ar_feedback"),
            Some(&Value::String("predicted".into()))
        );
        c.validate().unwrap();
    }

    #[test]
    fn unknown_derived_and_bad_values_are_named() {
        let mut c = config();
        let e = c.set_text("controller.ar.cc", "1", "--set x").unwrap_err();
        assert!(
            matches!(&e, ConfigError::UnknownKey { suggestion: Some(s), .. } if s == "controller.ar.c"),
            "{e}"
        );
        assert!(
            e.to_string().contains("did you mean `controller.ar.c`?"),
            "{e}"
        );
        let e = c.set_text("ar.c", "1", "--set").unwrap_err();
        assert!(
            matches!(&e, ConfigError::UnknownKey { suggestion: Some(s), .. } if s == "controller.ar.c")
        );
        let e = c.set_text("controller.ar.c", "abc", "--set").unwrap_err();
        assert!(
            matches!(&e, ConfigError::BadValue { key, .. } if key == "controller.ar.c"),
            "{e}"
        );
        let e = c
            .set_text("controller.autonomous.ar_feedback", "sideways", "--set")
            .unwrap_err();
        assert!(e.to_string().contains("predicted"), "{e}");
        let e = c.set_text("experiment.trials", "1.5", "--set").unwrap_err();
        assert!(matches!(&e, ConfigError::BadValue { key, .. } if key == "experiment.trials"));
        let e = c.set_text("controller.ar.seed", "3", "--set").unwrap_err();
        assert!(matches!(e, ConfigError::Derived { .. }));
        let e = c.set_text("controller.ar", "3", "--set").unwrap_err();
        assert!(matches!(e, ConfigError::Table { .. }));
        assert_eq!(c, config(), "a refused change leaves everything as it was");
    }

    #[test]
    fn validation_names_the_key() {
        let mut c = config();
        c.set_text("sensor.rate_hz", "9000", "--set").unwrap();
        let e = c.validate().unwrap_err();
        assert!(
            matches!(&e, ConfigError::Invalid { key: Some(k), .. } if k == "sensor.rate_hz"),
            "{e}"
        );
        let mut c = config();
        c.set_text("controller.limits.depth_limit_mm", "7", "--set")
            .unwrap();
        let e = c.validate().unwrap_err();
        assert!(e.to_string().contains("depth_limit_mm"), "{e}");
    }

    #[test]
    fn printed_toml_reads_back_to_the_same_configuration() {
        let mut c = config();
        c.set_text("controller.ar.c", "0.02", "--set").unwrap();
        c.set_text("network.faults.estop_at_s", "12.5", "--set")
            .unwrap();
        let text = c.to_toml();
        assert!(text.contains("[controller.ar]"), "{text}");
        assert!(
            text.contains("# seed = 0  (derived from the trial's seed)"),
            "{text}"
        );
        assert!(text.contains("# robot_alarm_at_s = (unset)"), "{text}");
        let mut back = config();
        back.apply_toml(&text, "printed").unwrap();
        assert_eq!(back, c);
        assert_eq!(back.to_toml(), text);
        let e = back
            .apply_toml("[controller]\nar.cc = 1\n", "f.toml")
            .unwrap_err();
        assert!(
            e.to_string()
                .starts_with("f.toml: unknown key `controller.ar.cc`"),
            "{e}"
        );
    }
}
