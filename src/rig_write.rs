//! Writing a rig back: the rig file's own text with its joint parameters
//! replaced (comments, order and every other key kept), for `analyze
//! --write-rig`. The one writer of the file is [`crate::output::rig`].

use crate::error::{Error, Result};
use crate::model::arm::Arm;
use std::path::Path;
use toml_edit::{value, DocumentMut, Item};

/// The text of the rig file `original` (read from `path`) with each
/// `[[arm.link]]`'s `joint_stiffness_nm_per_rad` and `joint_damping_ratio`
/// set to `arm`'s, and `note` added as a comment line at the top.
pub fn rig_with_joints(original: &str, path: &Path, arm: &Arm, note: &str) -> Result<String> {
    let bad = |key: &str, message: String| Error::Rig {
        path: path.to_path_buf(),
        key: key.into(),
        message,
    };
    let mut doc: DocumentMut = original
        .parse()
        .map_err(|e: toml_edit::TomlError| bad("", e.to_string()))?;
    let links = doc
        .get_mut("arm")
        .and_then(|a| a.get_mut("link"))
        .and_then(Item::as_array_of_tables_mut)
        .ok_or_else(|| bad("arm.link", "no [[arm.link]] tables to update".into()))?;
    if links.len() != arm.dof() {
        return Err(bad(
            "arm.link",
            format!(
                "{} links in the file, {} in the model",
                links.len(),
                arm.dof()
            ),
        ));
    }
    for (t, l) in links.iter_mut().zip(&arm.links) {
        set_keeping_comment(t, "joint_stiffness_nm_per_rad", l.stiffness_nm_per_rad);
        set_keeping_comment(t, "joint_damping_ratio", l.damping_ratio);
    }
    let head: String = note.lines().map(|l| format!("# {l}\n")).collect();
    Ok(format!("{head}{doc}"))
}

/// Set `key` to `v`, keeping the comment after the old value.
fn set_keeping_comment(t: &mut toml_edit::Table, key: &str, v: f64) {
    let suffix = t
        .get(key)
        .and_then(Item::as_value)
        .and_then(|old| old.decor().suffix())
        .and_then(|s| s.as_str())
        .map(str::to_owned);
    let mut item = value(v);
    if let (Some(s), Some(val)) = (suffix, item.as_value_mut()) {
        val.decor_mut().set_suffix(s);
    }
    t.insert(key, item);
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::rig::Rig;

    #[test]
    fn written_rig_loads_back_with_the_new_joints_and_keeps_the_rest() {
        let path = Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/calibration/thesis-2link.toml"
        ));
        let text = std::fs::read_to_string(path).unwrap();
        let rig = Rig::from_toml_str(&text, path).unwrap();
        let mut arm = rig.arm().unwrap().clone();
        arm.links[0].stiffness_nm_per_rad = 0.35123;
        arm.links[1].damping_ratio = 0.0021;
        let out = rig_with_joints(&text, path, &arm, "updated by a test\nline two").unwrap();
        assert!(
            out.starts_with("# updated by a test\n# line two\n"),
            "{out}"
        );
        // comments and other keys kept
        assert!(out.contains("# Table AI prints \"m^4\": it is kg m^2"));
        assert!(out.contains("[camera]") && out.contains("pixels_per_meter = 1000.0"));
        let back = Rig::from_toml_str(&out, path).unwrap();
        assert_eq!(back.arm().unwrap(), &arm);
        // a model of another size is refused, naming the key
        let three = Arm::uniform(3, Arm::thesis_link());
        let e = rig_with_joints(&text, path, &three, "").unwrap_err();
        assert!(e.to_string().contains("arm.link"), "{e}");
    }
}
