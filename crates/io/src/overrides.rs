//! `--set path=value` overrides of case fields.
//!
//! The case is turned into a JSON tree (serde's neutral data model), the
//! value at the dotted path is replaced by the RON literal given, and the tree
//! is read back into a typed [`Case`], so every check that applies to a case
//! file applies to overrides too. Unit enum variants may be given bare
//! (`scheme.kernel=WendlandC2`); variants with data as a one-entry map
//! (`fluid.sound_speed={"value": 60.0}`).

use crate::case::{Case, CaseError};
use serde_json::Value as Json;

/// Applies `path=value` assignments in order.
pub fn apply(case: &Case, assignments: &[String]) -> Result<Case, CaseError> {
    if assignments.is_empty() {
        return Ok(case.clone());
    }
    let mut tree = serde_json::to_value(case).expect("a case always serialises");
    for a in assignments {
        let err = |message: String| CaseError::Override {
            assignment: a.clone(),
            message,
        };
        let (path, literal) = a
            .split_once('=')
            .ok_or_else(|| err("expected path=value".into()))?;
        let value = parse_literal(literal.trim()).map_err(err)?;
        set_path(&mut tree, path.trim(), value).map_err(err)?;
    }
    serde_json::from_value(tree).map_err(|e| CaseError::Override {
        assignment: assignments.join(" "),
        message: strip_position(&e.to_string()),
    })
}

/// A RON literal as a JSON value; a bare identifier becomes a string (a unit
/// enum variant).
fn parse_literal(text: &str) -> Result<Json, String> {
    if text.is_empty() {
        return Err("the value is empty".into());
    }
    if text.chars().all(|c| c.is_alphanumeric() || c == '_')
        && !text.starts_with(|c: char| c.is_ascii_digit())
    {
        return Ok(match text {
            "true" => Json::Bool(true),
            "false" => Json::Bool(false),
            "None" => Json::Null,
            _ => Json::String(text.into()),
        });
    }
    // A list of bare identifiers (`[vtu, csv]`): RON's untyped value would
    // lose the names, so read it as a list of unit variants here.
    if let Some(inner) = text.strip_prefix('[').and_then(|t| t.strip_suffix(']')) {
        let items: Vec<&str> = inner
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .collect();
        let bare = |s: &&str| {
            s.chars().all(|c| c.is_alphanumeric() || c == '_')
                && !s.starts_with(|c: char| c.is_ascii_digit())
        };
        if !items.is_empty() && items.iter().all(bare) {
            return items
                .into_iter()
                .map(parse_literal)
                .collect::<Result<Vec<_>, _>>()
                .map(Json::Array);
        }
    }
    let value: ron::Value =
        ron::from_str(text).map_err(|e| format!("`{text}` is not a RON value: {}", e.code))?;
    ron_to_json(value)
}

fn ron_to_json(v: ron::Value) -> Result<Json, String> {
    Ok(match v {
        ron::Value::Bool(b) => Json::Bool(b),
        ron::Value::Char(c) => Json::String(c.to_string()),
        ron::Value::String(s) => Json::String(s),
        ron::Value::Unit => Json::Null,
        ron::Value::Option(None) => Json::Null,
        ron::Value::Option(Some(v)) => ron_to_json(*v)?,
        ron::Value::Number(n) => match n {
            ron::Number::Integer(i) => Json::from(i),
            ron::Number::Float(f) => serde_json::Number::from_f64(f.get())
                .map(Json::Number)
                .ok_or_else(|| format!("{} is not a finite number", f.get()))?,
        },
        ron::Value::Seq(items) => Json::Array(
            items
                .into_iter()
                .map(ron_to_json)
                .collect::<Result<_, _>>()?,
        ),
        ron::Value::Map(map) => {
            let mut out = serde_json::Map::new();
            for (k, v) in map.into_iter() {
                let key = match k {
                    ron::Value::String(s) => s,
                    other => return Err(format!("map keys must be strings, not {other:?}")),
                };
                out.insert(key, ron_to_json(v)?);
            }
            Json::Object(out)
        }
    })
}

fn set_path(tree: &mut Json, path: &str, value: Json) -> Result<(), String> {
    let parts: Vec<&str> = path.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(format!("`{path}` has an empty component"));
    }
    set_in(tree, &parts, 0, value)
}

fn set_in(node: &mut Json, parts: &[&str], depth: usize, value: Json) -> Result<(), String> {
    let part = parts[depth];
    if node.is_null() {
        // An option that is unset: setting a field inside it creates it.
        *node = Json::Object(Default::default());
    }
    let Json::Object(map) = node else {
        return Err(format!(
            "`{}` is not a section with fields",
            parts[..depth].join(".")
        ));
    };
    // Enum-valued nodes ({"tank": {...}}) are walked through transparently,
    // so `scene.spacing_m` reaches the tank's field.
    if !map.contains_key(part) && map.len() == 1 {
        let only = map.keys().next().unwrap().clone();
        if map[&only].get(part).is_some() {
            return set_in(map.get_mut(&only).unwrap(), parts, depth, value);
        }
    }
    if depth + 1 == parts.len() {
        map.insert(part.to_string(), value);
        return Ok(());
    }
    let known: Vec<String> = map.keys().cloned().collect();
    match map.get_mut(part) {
        Some(child) => set_in(child, parts, depth + 1, value),
        None => Err(format!(
            "no field `{part}` in `{}`; known fields: {}",
            parts[..depth].join("."),
            known.join(", ")
        )),
    }
}

fn strip_position(message: &str) -> String {
    match message.rfind(" at line ") {
        Some(i) => message[..i].to_string(),
        None => message.to_string(),
    }
}
