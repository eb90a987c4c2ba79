//! The generic key tree under the experiment's configuration and its TOML writer: a
//! `serde_json::Value` addressed by dotted keys (`controller.ar.c`) — read, taken out, put in with
//! tables merged —, its leaf keys and the nearest one to a mistyped key, a `--set` value parsed as
//! TOML, and the tree written back as TOML tables. Nothing here knows the configuration's sections.

use std::fmt::Write as _;

use serde_json::{Map, Value};

/// The dotted key's segments.
pub(super) fn segments(key: &str) -> Vec<&str> {
    key.split('.').collect()
}

/// The value at `path` (dotted), if any.
pub(super) fn get<'a>(tree: &'a Value, path: &str) -> Option<&'a Value> {
    segments(path)
        .iter()
        .try_fold(tree, |node, seg| node.as_object()?.get(*seg))
}

/// Removes and returns the value at `path`.
pub(super) fn take(tree: &mut Value, path: &str) -> Option<Value> {
    let segs = segments(path);
    let (last, parents) = segs.split_last()?;
    let mut node = tree;
    for seg in parents {
        node = node.as_object_mut()?.get_mut(*seg)?;
    }
    node.as_object_mut()?.remove(*last)
}

/// Puts `value` at `path`, creating tables on the way; two tables at one place are merged. A value
/// already there that is not a table is an error (two fields placed at one key).
pub(super) fn put(tree: &mut Map<String, Value>, path: &str, value: Value) -> Result<(), String> {
    let segs = segments(path);
    let Some((last, parents)) = segs.split_last() else {
        return Err("empty key".into());
    };
    let mut node = tree;
    for seg in parents {
        let entry = node
            .entry((*seg).to_owned())
            .or_insert_with(|| Value::Object(Map::new()));
        node = entry
            .as_object_mut()
            .ok_or_else(|| format!("`{path}`: `{seg}` is not a table"))?;
    }
    match (node.get_mut(*last), value) {
        (None, value) => {
            node.insert((*last).to_owned(), value);
            Ok(())
        }
        (Some(Value::Object(existing)), Value::Object(more)) => {
            for (k, v) in more {
                if existing.contains_key(&k) {
                    return Err(format!("`{path}.{k}` is placed twice"));
                }
                existing.insert(k, v);
            }
            Ok(())
        }
        (Some(_), _) => Err(format!("`{path}` is placed twice")),
    }
}

/// How deep the dotted key is (0 for a top-level key).
pub(super) fn depth(path: &str) -> usize {
    path.matches('.').count()
}

/// Every leaf key of `tree` (tables recursed, arrays and nulls are leaves), in tree order.
pub(super) fn leaves(tree: &Value, prefix: &str, out: &mut Vec<String>) {
    if let Value::Object(map) = tree {
        for (k, v) in map {
            let key = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                Value::Object(m) if !m.is_empty() => leaves(v, &key, out),
                _ => out.push(key),
            }
        }
    }
}

/// Levenshtein distance over characters.
pub(super) fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let substitution = diagonal + usize::from(ca != *cb);
            diagonal = row[j + 1];
            row[j + 1] = substitution.min(row[j] + 1).min(row[j + 1] + 1);
        }
    }
    row[b.len()]
}

/// The valid key nearest to `key`: a key that ends with it on a `.` boundary (`ar.c` →
/// `controller.ar.c`), else the one at the smallest edit distance, if that is at most half the
/// key's length.
pub(super) fn nearest<'a>(key: &str, keys: &'a [String]) -> Option<&'a str> {
    let suffix = format!(".{key}");
    if let Some(k) = keys.iter().find(|k| k.ends_with(&suffix)) {
        return Some(k.as_str());
    }
    let (k, d) = keys
        .iter()
        .map(|k| (k, edit_distance(key, k)))
        .min_by_key(|(_, d)| *d)?;
    (d <= key.chars().count().div_ceil(2).max(2)).then_some(k.as_str())
}

/// Parses a `--set` value as TOML (`0.02`, `true`, `[1, -1.7, 0.72]`, `"text"`, `{ a = 1 }`),
/// falling back to the text itself as a string. Where the key holds a string, the text is taken
/// as it is (`--set robot.link.name=12` is the string `"12"`).
pub fn value_from_text(text: &str, target: Option<&Value>) -> Value {
    if matches!(target, Some(Value::String(_))) {
        if let Ok(Value::String(s)) = parse_toml_value(text) {
            return Value::String(s);
        }
        return Value::String(text.to_owned());
    }
    parse_toml_value(text).unwrap_or_else(|()| Value::String(text.to_owned()))
}

/// A one-line TOML value as JSON.
pub(super) fn parse_toml_value(text: &str) -> Result<Value, ()> {
    if text.contains('\n') {
        return Err(());
    }
    let table: toml::Table = toml::from_str(&format!("v = {text}")).map_err(|_| ())?;
    if table.len() != 1 {
        return Err(());
    }
    table.get("v").map(toml_to_json).ok_or(())?
}

/// A TOML value as JSON (dates as their text; non-finite floats refused).
pub(super) fn toml_to_json(v: &toml::Value) -> Result<Value, ()> {
    Ok(match v {
        toml::Value::String(s) => Value::String(s.clone()),
        toml::Value::Integer(i) => Value::from(*i),
        toml::Value::Float(f) => serde_json::Number::from_f64(*f)
            .map(Value::Number)
            .ok_or(())?,
        toml::Value::Boolean(b) => Value::Bool(*b),
        toml::Value::Datetime(d) => Value::String(d.to_string()),
        toml::Value::Array(items) => {
            Value::Array(items.iter().map(toml_to_json).collect::<Result<_, _>>()?)
        }
        toml::Value::Table(t) => Value::Object(
            t.iter()
                .map(|(k, v)| Ok((k.clone(), toml_to_json(v)?)))
                .collect::<Result<_, ()>>()?,
        ),
    })
}

/// One key segment as TOML: bare when it can be, quoted otherwise.
pub(super) fn toml_key(k: &str) -> String {
    if !k.is_empty()
        && k.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    {
        k.to_owned()
    } else {
        Value::String(k.to_owned()).to_string()
    }
}

/// A dotted key as a TOML table path.
pub(super) fn toml_path(path: &str) -> String {
    segments(path)
        .iter()
        .map(|s| toml_key(s))
        .collect::<Vec<_>>()
        .join(".")
}

/// A value as inline TOML (JSON's scalars are TOML's; tables become inline tables, and their unset
/// entries are left out).
pub(super) fn inline(v: &Value) -> String {
    match v {
        Value::Null => "\"\"".into(),
        Value::Bool(_) | Value::Number(_) | Value::String(_) => v.to_string(),
        Value::Array(items) => format!(
            "[{}]",
            items.iter().map(inline).collect::<Vec<_>>().join(", ")
        ),
        Value::Object(map) => {
            let items: Vec<String> = map
                .iter()
                .filter(|(_, v)| !v.is_null())
                .map(|(k, v)| format!("{} = {}", toml_key(k), inline(v)))
                .collect();
            if items.is_empty() {
                "{}".into()
            } else {
                format!("{{ {} }}", items.join(", "))
            }
        }
    }
}

/// Writes the table `v` at `path` to `out`: its scalars as `key = value` lines under `[path]`, then
/// its tables. Unset values, and values at keys `derived` names a source for, are written as
/// comments.
pub(super) fn emit_table(
    out: &mut String,
    path: &str,
    v: &Value,
    derived: &dyn Fn(&str) -> Option<&'static str>,
) {
    let Value::Object(map) = v else { return };
    let scalars: Vec<(&String, &Value)> = map
        .iter()
        .filter(|(_, v)| !matches!(v, Value::Object(m) if !m.is_empty()))
        .collect();
    if !scalars.is_empty() || map.is_empty() {
        let _ = writeln!(out, "\n[{}]", toml_path(path));
    }
    for (k, v) in scalars {
        let key = format!("{path}.{k}");
        if let Some(from) = derived(&key) {
            let _ = writeln!(
                out,
                "# {} = {}  (derived from {from})",
                toml_key(k),
                inline(v)
            );
        } else if v.is_null() {
            let _ = writeln!(out, "# {} = (unset)", toml_key(k));
        } else {
            let _ = writeln!(out, "{} = {}", toml_key(k), inline(v));
        }
    }
    for (k, v) in map {
        if matches!(v, Value::Object(m) if !m.is_empty()) {
            let key = format!("{path}.{k}");
            if let Some(from) = derived(&key) {
                let _ = writeln!(
                    out,
                    "\n# [{}] = {}  (derived from {from})",
                    toml_path(&key),
                    inline(v)
                );
            } else {
                emit_table(out, &key, v, derived);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edit_distance_counts_edits() {
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("same", "same"), 0);
        let keys = vec!["controller.ar.c".to_owned(), "sensor.rate_hz".to_owned()];
        assert_eq!(nearest("sensor.rate", &keys), Some("sensor.rate_hz"));
        assert_eq!(nearest("zzzzzzzzzzzzzzzzzzzzzzzz", &keys), None);
    }
}
