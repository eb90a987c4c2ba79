//! `docs/foxglove-layout.json` names only topics, and fields, that a trial's recording has: every
//! string in it that starts with `/` is a topic (with an optional `.field`), and the autonomous
//! recording of `palpate demo --virtual` must have that channel, with a schema naming the field,
//! and at least one message on it.

mod cli_common;

use std::collections::BTreeSet;
use std::path::Path;
use std::process::Command;

use cli_common::{BIN, temp_dir};

/// Every `/topic` or `/topic.field` string in the layout (values and keys).
fn topic_paths(v: &serde_json::Value, out: &mut BTreeSet<String>) {
    match v {
        serde_json::Value::String(s) if s.starts_with('/') => {
            out.insert(s.clone());
        }
        serde_json::Value::Array(a) => a.iter().for_each(|x| topic_paths(x, out)),
        serde_json::Value::Object(o) => {
            for (k, x) in o {
                if k.starts_with('/') {
                    out.insert(k.clone());
                }
                topic_paths(x, out);
            }
        }
        _ => {}
    }
}

#[test]
fn every_topic_the_layout_names_is_in_a_demo_recording() {
    let layout_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/foxglove-layout.json");
    let layout: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&layout_path).expect("layout"))
            .expect("the layout is JSON");
    for key in ["configById", "layout", "globalVariables"] {
        assert!(layout.get(key).is_some(), "a Foxglove layout has {key}");
    }
    let mut paths = BTreeSet::new();
    topic_paths(&layout, &mut paths);
    // The panels the layout promises.
    for want in [
        "/netft/force.normal_force_n",
        "/controller/iteration.predicted_force_n",
        "/controller/iteration.depth_mm",
        "/controller/iteration.stiffness_kpa",
        "/controller/threshold.threshold_kpa",
        "/probe/pose",
        "/robot/state",
    ] {
        assert!(paths.contains(want), "the layout shows {want}: {paths:?}");
    }

    let dir = temp_dir("layout");
    let out = Command::new(BIN)
        .args(["--json", "demo", "--virtual", "--seed", "3", "--out"])
        .arg(&dir)
        .output()
        .expect("run demo --virtual");
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(dir.join("autonomous.mcap")).expect("the autonomous recording");
    let summary = mcap::Summary::read(&bytes)
        .expect("mcap")
        .expect("a summary");
    let stats = summary.stats.as_ref().expect("statistics");
    for path in &paths {
        let (topic, field) = match path.split_once('.') {
            Some((t, f)) => (t, Some(f)),
            None => (path.as_str(), None),
        };
        let channel = summary
            .channels
            .values()
            .find(|c| c.topic == topic)
            .unwrap_or_else(|| panic!("the layout names {topic}, which the recording lacks"));
        let count = stats
            .channel_message_counts
            .get(&channel.id)
            .copied()
            .unwrap_or(0);
        assert!(count > 0, "{topic} has no message in the recording");
        if let Some(field) = field {
            let schema = channel.schema.as_ref().expect("a schema");
            assert!(
                schema
                    .data
                    .windows(field.len())
                    .any(|w| w == field.as_bytes()),
                "{topic} ({}) has no field {field}",
                schema.name
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
