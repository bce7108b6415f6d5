//! Lights files: the static lights of a bake, as JSON or TOML (chosen by the file's extension).
//!
//! Each light is a table with a `kind`, a vector and an optional range:
//!
//! - `{ "kind": "point", "position": [x, y, z], "range": r }` — `range` optional, point only;
//! - `{ "kind": "dir", "direction": [x, y, z] }` — the direction the light travels.
//!
//! JSON holds a list of them, either as the whole document or under a `"lights"` key. TOML holds
//! them as an array of tables named `lights`:
//!
//! ```toml
//! [[lights]]
//! kind = "point"
//! position = [0, 5, 0]
//! range = 12.5
//!
//! [[lights]]
//! kind = "dir"
//! direction = [0, -1, 0]
//! ```
//!
//! Every error names the file and, for a bad light, its index in the list (from 0).
//!
//! ```
//! use std::path::Path;
//! use shadow_volume::bake::lights::{LightsFormat, parse_lights};
//!
//! let text = r#"[{ "kind": "point", "position": [0, 5, 0], "range": 10 },
//!               { "kind": "dir", "direction": [0, -1, 0] }]"#;
//! let lights = parse_lights(text, LightsFormat::Json, Path::new("scene.json"))?;
//! assert_eq!(lights[0].range(), Some(10.0));
//! assert!(lights[1].is_directional());
//!
//! let bad = r#"[{ "kind": "point", "position": [0, 5] }]"#;
//! let error = parse_lights(bad, LightsFormat::Json, Path::new("scene.json")).unwrap_err();
//! assert_eq!(error.entry(), Some(0));
//! # Ok::<(), shadow_volume::bake::lights::LightsFileError>(())
//! ```

use std::path::{Path, PathBuf};

use glam::Vec3;
use serde::Deserialize;

use crate::light::Light;

/// The syntax of a lights file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum LightsFormat {
    Json,
    Toml,
}

impl LightsFormat {
    /// From the extension: `.json` or `.toml` (any case).
    pub fn from_path(path: &Path) -> Option<LightsFormat> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "json" => Some(LightsFormat::Json),
            "toml" => Some(LightsFormat::Toml),
            _ => None,
        }
    }
}

/// A lights file cannot be used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LightsFileError {
    /// The file could not be read.
    #[error("cannot read lights file {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The extension names no known syntax.
    #[error("lights file {}: unknown format; name it .json or .toml", path.display())]
    UnknownFormat { path: PathBuf },
    /// The file is not valid JSON or TOML.
    #[error("lights file {}, line {line}, column {column}: {message}", path.display())]
    Syntax { path: PathBuf, line: usize, column: usize, message: String },
    /// The document is valid but holds no list of lights where one is expected.
    #[error("lights file {}: {problem}", path.display())]
    Layout { path: PathBuf, problem: String },
    /// The list is empty.
    #[error("lights file {}: the list of lights is empty; add at least one light", path.display())]
    Empty { path: PathBuf },
    /// One light is malformed.
    #[error("lights file {}, light {index}: {problem}", path.display())]
    Entry { path: PathBuf, index: usize, problem: String },
}

impl LightsFileError {
    /// The file the problem is in.
    pub fn path(&self) -> &Path {
        use LightsFileError::*;
        match self {
            Io { path, .. }
            | UnknownFormat { path }
            | Syntax { path, .. }
            | Layout { path, .. }
            | Empty { path }
            | Entry { path, .. } => path,
        }
    }

    /// The index of the bad light, when one light is at fault.
    pub fn entry(&self) -> Option<usize> {
        match self {
            LightsFileError::Entry { index, .. } => Some(*index),
            _ => None,
        }
    }
}

/// One light as written, before validation.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLight {
    kind: String,
    position: Option<Vec<f64>>,
    direction: Option<Vec<f64>>,
    range: Option<f64>,
}

/// Reads and parses a lights file, choosing the syntax from its extension.
pub fn load_lights(path: impl AsRef<Path>) -> Result<Vec<Light>, LightsFileError> {
    let path = path.as_ref();
    let format = LightsFormat::from_path(path).ok_or_else(|| LightsFileError::UnknownFormat { path: path.into() })?;
    let text = std::fs::read_to_string(path).map_err(|source| LightsFileError::Io { path: path.into(), source })?;
    parse_lights(&text, format, path)
}

/// Parses the text of a lights file; `path` only names the file in errors.
pub fn parse_lights(text: &str, format: LightsFormat, path: &Path) -> Result<Vec<Light>, LightsFileError> {
    let layout = |problem: &str| LightsFileError::Layout { path: path.into(), problem: problem.into() };
    let entry = |index: usize, problem: String| LightsFileError::Entry { path: path.into(), index, problem };
    let raw: Vec<Result<RawLight, String>> = match format {
        LightsFormat::Json => {
            let value: serde_json::Value = serde_json::from_str(text).map_err(|e| LightsFileError::Syntax {
                path: path.into(),
                line: e.line(),
                column: e.column(),
                message: e.to_string(),
            })?;
            let list = match value {
                serde_json::Value::Array(list) => list,
                serde_json::Value::Object(mut map) => {
                    if let Some(key) = map.keys().find(|k| *k != "lights") {
                        return Err(layout(&format!(
                            "unknown key {key:?} at the top level; expected a list of lights, or {{\"lights\": [...]}}"
                        )));
                    }
                    match map.remove("lights") {
                        Some(serde_json::Value::Array(list)) => list,
                        Some(_) => return Err(layout("\"lights\" is not a list")),
                        None => {
                            return Err(layout("no \"lights\" key; expected a list of lights, or {\"lights\": [...]}"));
                        }
                    }
                }
                _ => return Err(layout("expected a list of lights, or {\"lights\": [...]}")),
            };
            list.into_iter().map(|v| RawLight::deserialize(v).map_err(|e| e.to_string())).collect()
        }
        LightsFormat::Toml => {
            let mut table: toml::Table = toml::from_str(text).map_err(|e| {
                let (line, column) = line_column(text, e.span().map_or(0, |s| s.start));
                LightsFileError::Syntax { path: path.into(), line, column, message: e.message().to_string() }
            })?;
            if let Some(key) = table.keys().find(|k| *k != "lights") {
                return Err(layout(&format!(
                    "unknown key {key:?} at the top level; write each light as a [[lights]] table"
                )));
            }
            match table.remove("lights") {
                Some(toml::Value::Array(list)) => {
                    list.into_iter().map(|v| RawLight::deserialize(v).map_err(|e| e.message().to_string())).collect()
                }
                Some(_) => return Err(layout("\"lights\" is not an array of tables; write each light as [[lights]]")),
                None => return Err(layout("no lights; write each light as a [[lights]] table")),
            }
        }
    };
    if raw.is_empty() {
        return Err(LightsFileError::Empty { path: path.into() });
    }
    raw.into_iter().enumerate().map(|(index, raw)| raw.and_then(validate).map_err(|p| entry(index, p))).collect()
}

fn validate(raw: RawLight) -> Result<Light, String> {
    let light = match raw.kind.as_str() {
        "point" => {
            if raw.direction.is_some() {
                return Err("a point light has a \"position\", not a \"direction\"".into());
            }
            let position = raw.position.ok_or("a point light needs \"position\": [x, y, z]")?;
            Light::point(vector("position", &position)?).map_err(|e| e.to_string())?
        }
        "dir" => {
            if raw.position.is_some() {
                return Err("a directional light has a \"direction\" (where it travels), not a \"position\"".into());
            }
            if raw.range.is_some() {
                return Err("a directional light cannot have a range; remove \"range\" or make it a point light".into());
            }
            let direction = raw.direction.ok_or("a directional light needs \"direction\": [x, y, z]")?;
            Light::directional(vector("direction", &direction)?).map_err(|e| e.to_string())?
        }
        other => return Err(format!("unknown kind {other:?}; expected \"point\" or \"dir\"")),
    };
    match raw.range {
        None => Ok(light),
        Some(range) => {
            let r = range as f32;
            if !(r.is_finite() && r > 0.0) {
                return Err(format!("range {range} must be a finite number > 0"));
            }
            light.with_range(r).map_err(|e| e.to_string())
        }
    }
}

fn vector(name: &str, values: &[f64]) -> Result<Vec3, String> {
    let [x, y, z] = values else {
        return Err(format!("\"{name}\" has {} numbers; it needs three, [x, y, z]", values.len()));
    };
    let v = Vec3::new(*x as f32, *y as f32, *z as f32);
    if !v.is_finite() {
        return Err(format!("\"{name}\" {values:?} is not finite in 32-bit floats"));
    }
    Ok(v)
}

/// 1-based line and column of byte `offset` in `text`.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let mut end = offset.min(text.len());
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    let before = &text[..end];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn json(text: &str) -> Result<Vec<Light>, LightsFileError> {
        parse_lights(text, LightsFormat::Json, Path::new("l.json"))
    }

    fn toml(text: &str) -> Result<Vec<Light>, LightsFileError> {
        parse_lights(text, LightsFormat::Toml, Path::new("l.toml"))
    }

    #[test]
    fn json_and_toml_give_the_same_lights() {
        let a = json(
            r#"{"lights": [{"kind": "point", "position": [1, 2.5, -3], "range": 4},
                           {"kind": "dir", "direction": [0, -1, 0]}]}"#,
        )
        .unwrap();
        let b = toml(
            "[[lights]]\nkind = \"point\"\nposition = [1, 2.5, -3]\nrange = 4\n\n\
             [[lights]]\nkind = \"dir\"\ndirection = [0.0, -1.0, 0.0]\n",
        )
        .unwrap();
        let expected = [
            Light::point(Vec3::new(1.0, 2.5, -3.0)).unwrap().with_range(4.0).unwrap(),
            Light::directional(-Vec3::Y).unwrap(),
        ];
        assert_eq!(a, expected);
        assert_eq!(b, expected);
    }

    #[test]
    fn bad_entries_name_their_index() {
        let cases = [
            r#"[{"kind": "point", "position": [0, 1, 0]}, {"kind": "spot", "position": [0, 1, 0]}]"#,
            r#"[{"kind": "point", "position": [0, 1, 0]}, {"kind": "point", "position": [0, 1]}]"#,
            r#"[{"kind": "point", "position": [0, 1, 0]}, {"kind": "dir", "direction": [0, 0, 0]}]"#,
            r#"[{"kind": "point", "position": [0, 1, 0]}, {"kind": "dir", "direction": [0, -1, 0], "range": 3}]"#,
            r#"[{"kind": "point", "position": [0, 1, 0]}, {"kind": "point", "position": [0, 1, 0], "range": -1}]"#,
            r#"[{"kind": "point", "position": [0, 1, 0]}, {"kind": "point", "position": [0, 1, 0], "colour": 1}]"#,
            r#"[{"kind": "point", "position": [0, 1, 0]}, {"kind": "point", "direction": [0, 1, 0]}]"#,
            r#"[{"kind": "point", "position": [0, 1, 0]}, {"kind": "point", "position": [0, 1e39, 0]}]"#,
            r#"[{"kind": "point", "position": [0, 1, 0]}, {"position": [0, 1, 0]}]"#,
        ];
        for text in cases {
            let error = json(text).unwrap_err();
            assert_eq!(error.entry(), Some(1), "{text}: {error}");
            assert!(error.to_string().starts_with("lights file l.json, light 1: "), "{error}");
        }
    }

    #[test]
    fn toml_nan_and_syntax_errors() {
        let error = toml("[[lights]]\nkind = \"point\"\nposition = [0, nan, 0]\n").unwrap_err();
        assert_eq!(error.entry(), Some(0), "{error}");
        let error = toml("[[lights]]\nkind = \"point\"\nposition = [0, 1, 0\n").unwrap_err();
        assert!(matches!(error, LightsFileError::Syntax { line: 3 | 4, .. }), "{error:?}");
        let error = json("[\n{\"kind\": \"point\",, }]").unwrap_err();
        assert!(matches!(error, LightsFileError::Syntax { line: 2, .. }), "{error:?}");
    }

    #[test]
    fn layout_errors() {
        assert!(matches!(json("[]"), Err(LightsFileError::Empty { .. })));
        assert!(matches!(json("3"), Err(LightsFileError::Layout { .. })));
        assert!(matches!(json(r#"{"light": []}"#), Err(LightsFileError::Layout { .. })));
        assert!(matches!(toml("kind = \"point\""), Err(LightsFileError::Layout { .. })));
        assert!(matches!(toml(""), Err(LightsFileError::Layout { .. })));
        assert!(matches!(toml("lights = 3"), Err(LightsFileError::Layout { .. })));
        let error = load_lights("lights.yaml").unwrap_err();
        assert!(matches!(error, LightsFileError::UnknownFormat { .. }));
        let error = load_lights("/nonexistent/lights.json").unwrap_err();
        assert!(matches!(error, LightsFileError::Io { .. }));
        assert_eq!(error.path(), Path::new("/nonexistent/lights.json"));
    }

    #[test]
    fn line_column_counts_from_one() {
        assert_eq!(line_column("ab\ncd", 0), (1, 1));
        assert_eq!(line_column("ab\ncd", 4), (2, 2));
        assert_eq!(line_column("ab\ncd", 99), (2, 3));
    }
}
