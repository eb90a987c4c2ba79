//! Serde for the `&'static str` field names inside [`WireError`](super::wire::WireError) and
//! [`EnvelopeError`](super::envelope::EnvelopeError), so that a link checkpoint (see
//! [`Link`](super::link::Link)) can be written and read back. A name reads back as the same
//! static string when it is one the codec or the envelope can produce (a layout field name, a pose
//! field, an axis); any other text reads back as [`UNKNOWN`], never as a leaked allocation.

use serde::{Deserialize, Deserializer, Serializer};

use super::layout::LAYOUTS;

/// A field or axis name: a static string (an alias, so that serde does not try to borrow it).
pub type Name = &'static str;

/// What a name outside the known set reads back as.
pub const UNKNOWN: &str = "(unknown field)";

/// Names the envelope reports.
const ENVELOPE_NAMES: &[&str] = &[
    "x_mm",
    "y_mm",
    "z_mm",
    "w_deg",
    "p_deg",
    "r_deg",
    "speed_mm_s",
    "previous",
    "x",
    "y",
    "z",
];

/// The static string equal to `name`, or [`UNKNOWN`].
#[must_use]
pub fn intern(name: &str) -> &'static str {
    if let Some(known) = ENVELOPE_NAMES.iter().find(|n| **n == name) {
        return known;
    }
    LAYOUTS
        .iter()
        .flat_map(|m| m.fields.iter())
        .map(|f| f.name)
        .find(|n| *n == name)
        .unwrap_or(UNKNOWN)
}

pub(crate) fn serialize<S: Serializer>(name: &&'static str, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(name)
}

pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<&'static str, D::Error> {
    let text = String::deserialize(d)?;
    Ok(intern(&text))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_names_come_back_as_themselves_and_others_as_unknown() {
        assert_eq!(intern("z_mm"), "z_mm");
        assert_eq!(intern("x"), "x");
        let layout_name = LAYOUTS
            .iter()
            .flat_map(|m| m.fields.iter())
            .map(|f| f.name)
            .next();
        if let Some(name) = layout_name {
            assert_eq!(intern(name), name);
        }
        assert_eq!(intern("no such field"), UNKNOWN);
    }
}
