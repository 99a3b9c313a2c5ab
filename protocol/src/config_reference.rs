//! The configuration reference: every field of [`Config`] with its meaning, unit, accepted values
//! and default, as commented TOML (`vfaug default-config --commented`) and as Markdown
//! (`docs/config.md`, `vfaug default-config --markdown`).
//!
//! Nothing here is written twice: the meanings are the doc comments of `config.rs` (read from its
//! source, compiled in), the accepted values are the rules [`Config::validate`] checks
//! ([`Config::rules`]), and the defaults are `Config::default()`. A test fails when a field has
//! no doc comment, and another when `docs/config.md` is not what this module makes.

use crate::config::Config;

/// The source of the configuration types, whose doc comments are the fields' meanings.
const SOURCE: &str = include_str!("config.rs");

/// One documented item of a struct or an enum in `config.rs`.
#[derive(Debug, Clone, PartialEq)]
struct Item {
    /// The field's or the variant's name.
    name: String,
    /// The field's Rust type (empty for a variant).
    ty: String,
    /// Its doc comment, lines joined.
    doc: String,
}

/// A `pub struct` or `pub enum` of `config.rs` with its doc comment and its items in order.
#[derive(Debug, Clone, PartialEq)]
struct Decl {
    name: String,
    doc: String,
    items: Vec<Item>,
}

/// The `pub struct`s and `pub enum`s of `config.rs`, as rustfmt lays them out: doc lines, then
/// attributes, then `pub struct Name {`, each field's doc lines and attributes before it, `}`
/// alone on a line.
fn declarations() -> Vec<Decl> {
    let mut out = Vec::new();
    let mut doc: Vec<&str> = Vec::new();
    let mut current: Option<Decl> = None;
    for line in SOURCE.lines() {
        let t = line.trim();
        if let Some(d) = t.strip_prefix("///") {
            doc.push(d.trim());
            continue;
        }
        if t.starts_with("#[") {
            continue;
        }
        let joined = doc.join(" ");
        doc.clear();
        match current.as_mut() {
            None => {
                let head = t
                    .strip_prefix("pub struct ")
                    .or_else(|| t.strip_prefix("pub enum "));
                if let Some(name) = head.and_then(|h| h.strip_suffix(" {")) {
                    current = Some(Decl {
                        name: name.to_string(),
                        doc: joined,
                        items: Vec::new(),
                    });
                }
            }
            Some(decl) => {
                if t == "}" {
                    out.extend(current.take());
                } else if let Some(field) = t.strip_prefix("pub ") {
                    if let Some((name, ty)) = field.split_once(':') {
                        decl.items.push(Item {
                            name: name.trim().to_string(),
                            ty: ty.trim().trim_end_matches(',').to_string(),
                            doc: joined,
                        });
                    }
                } else if let Some(variant) = t.strip_suffix(',')
                    && variant.chars().all(|c| c.is_ascii_alphanumeric())
                {
                    decl.items.push(Item {
                        name: variant.to_string(),
                        ty: String::new(),
                        doc: joined,
                    });
                }
            }
        }
    }
    out
}

/// A section (a TOML table) of the reference: its dotted path, meaning and fields.
#[derive(Debug, Clone)]
pub struct Section {
    /// Dotted path (`task.cube`).
    pub path: String,
    /// What it holds.
    pub doc: String,
    /// Its fields, in the struct's order.
    pub fields: Vec<Field>,
}

/// One field of the reference.
#[derive(Debug, Clone)]
pub struct Field {
    /// Dotted path (`task.cube.size`).
    pub path: String,
    /// Its name in its table (`size`).
    pub key: String,
    /// Meaning (and unit), from the doc comment.
    pub doc: String,
    /// What it accepts: the validation's rules, or what its type allows.
    pub accepted: Vec<String>,
    /// The built-in default, as a TOML value.
    pub default: String,
}

/// What a type accepts where no rule of the validation narrows it.
fn accepted_by_type(ty: &str, decls: &[Decl]) -> String {
    if let Some(e) = decls.iter().find(|d| d.name == ty) {
        let names: Vec<String> = e
            .items
            .iter()
            .map(|v| format!("`\"{}\"` ({})", kebab(&v.name), v.doc))
            .collect();
        return format!("one of {}", names.join("; "));
    }
    match ty {
        "bool" => "true or false".into(),
        "u32" => "an integer in [0, 4294967295]".into(),
        "u64" => "an integer in [0, 18446744073709551615]".into(),
        "f32" | "f64" => "a number".into(),
        _ => format!("a value of type `{ty}`"),
    }
}

/// `OnPolicy` → `on-policy`, as `#[serde(rename_all = "kebab-case")]` names it.
fn kebab(name: &str) -> String {
    let mut s = String::new();
    for (i, c) in name.chars().enumerate() {
        if c.is_ascii_uppercase() {
            if i > 0 {
                s.push('-');
            }
            s.push(c.to_ascii_lowercase());
        } else {
            s.push(c);
        }
    }
    s
}

/// The default of a field that serde leaves out of the default's TOML (`skip_serializing_if`).
fn skipped_default(cfg: &Config, path: &str) -> Option<toml::Value> {
    match path {
        "field.object_latest" => Some(toml::Value::Integer(cfg.field.object_latest.into())),
        "field.on_policy" => toml::Value::try_from(&cfg.field.on_policy).ok(),
        _ => None,
    }
}

/// The value at a dotted path of a TOML tree.
fn at<'a>(v: &'a toml::Value, path: &str) -> Option<&'a toml::Value> {
    path.split('.').try_fold(v, |v, k| v.get(k))
}

/// The default at `path`: in the default's TOML, or under a table serde left out of it.
fn default_at(tree: &toml::Value, cfg: &Config, path: &str) -> Option<toml::Value> {
    if let Some(v) = at(tree, path) {
        return Some(v.clone());
    }
    let mut prefix = String::new();
    for (i, k) in path.split('.').enumerate() {
        if i > 0 {
            prefix.push('.');
        }
        prefix.push_str(k);
        if let Some(v) = skipped_default(cfg, &prefix) {
            let rest = path[prefix.len()..].trim_start_matches('.');
            return if rest.is_empty() {
                Some(v)
            } else {
                at(&v, rest).cloned()
            };
        }
    }
    None
}

/// A TOML value as a person writes it: the configuration's floats are `f32`, shown at the
/// shortest that reads back to the same `f32` (`9.81`, not the `f64` widening `9.8100004196167`).
fn show(v: &toml::Value) -> String {
    match v {
        toml::Value::Float(f) => {
            let g = *f as f32;
            if f64::from(g) == *f {
                format!("{g:?}")
            } else {
                format!("{f:?}")
            }
        }
        toml::Value::Array(a) => {
            let items: Vec<String> = a.iter().map(show).collect();
            format!("[{}]", items.join(", "))
        }
        other => other.to_string(),
    }
}

/// Every section of the configuration, depth first in the structs' order.
pub fn sections() -> Vec<Section> {
    let decls = declarations();
    let cfg = Config::default();
    let tree = toml::Value::try_from(&cfg).unwrap_or(toml::Value::Boolean(false));
    // The rules by field, array indices dropped (`task.workspace.min[0]` → `…min`), each once.
    let mut rules: Vec<(String, String)> = Vec::new();
    for (field, rule) in cfg.rules() {
        let base = field.split('[').next().unwrap_or(&field).to_string();
        let index = field.strip_prefix(base.as_str()).unwrap_or("");
        let rule = if index.is_empty() || !rule.contains(index) {
            rule
        } else {
            format!("{index}: {rule}")
        };
        if !rules.iter().any(|(f, r)| *f == base && *r == rule) {
            rules.push((base, rule));
        }
    }
    let mut out = Vec::new();
    walk(&decls, "Config", "", "", &tree, &cfg, &rules, &mut out);
    out
}

#[allow(clippy::too_many_arguments)]
fn walk(
    decls: &[Decl],
    ty: &str,
    path: &str,
    doc: &str,
    tree: &toml::Value,
    cfg: &Config,
    rules: &[(String, String)],
    out: &mut Vec<Section>,
) {
    let Some(decl) = decls.iter().find(|d| d.name == ty) else {
        return;
    };
    let at_index = out.len();
    out.push(Section {
        path: path.to_string(),
        doc: if doc.is_empty() {
            decl.doc.clone()
        } else {
            doc.to_string()
        },
        fields: Vec::new(),
    });
    for item in &decl.items {
        let p = if path.is_empty() {
            item.name.clone()
        } else {
            format!("{path}.{}", item.name)
        };
        let is_table = decls
            .iter()
            .any(|d| d.name == item.ty && d.items.iter().any(|i| !i.ty.is_empty()));
        if is_table {
            walk(decls, &item.ty, &p, &item.doc, tree, cfg, rules, out);
            continue;
        }
        let default = default_at(tree, cfg, &p)
            .map(|v| show(&v))
            .unwrap_or_default();
        let mut accepted: Vec<String> = rules
            .iter()
            .filter(|(f, _)| *f == p)
            .map(|(_, r)| r.clone())
            .collect();
        let element = item
            .ty
            .strip_prefix('[')
            .and_then(|t| t.split(';').next())
            .or_else(|| {
                item.ty
                    .strip_prefix("Vec<")
                    .map(|t| t.trim_end_matches('>'))
            });
        if accepted.is_empty() {
            accepted.push(match element {
                Some(e) if item.ty.starts_with('[') => format!(
                    "{} values, each {}",
                    item.ty
                        .rsplit(';')
                        .next()
                        .unwrap_or("")
                        .trim_end_matches(']')
                        .trim(),
                    accepted_by_type(e, decls)
                ),
                Some(e) => format!("a list of tables {}", table_items(decls, e)),
                None => accepted_by_type(&item.ty, decls),
            });
        } else if let Some(e) = element.filter(|_| item.ty.starts_with("Vec<")) {
            accepted.insert(0, format!("a list of tables {}", table_items(decls, e)));
        }
        out[at_index].fields.push(Field {
            path: p,
            key: item.name.clone(),
            doc: item.doc.clone(),
            accepted,
            default,
        });
    }
}

/// `{ center = …, half_extents = … }` with each key's meaning.
fn table_items(decls: &[Decl], ty: &str) -> String {
    let Some(d) = decls.iter().find(|d| d.name == ty) else {
        return format!("of `{ty}`");
    };
    let keys: Vec<String> = d
        .items
        .iter()
        .map(|i| format!("`{}`: {}", i.name, lower_first(i.doc.trim_end_matches('.'))))
        .collect();
    format!(
        "(each {}) with {}",
        lower_first(d.doc.trim_end_matches('.')),
        keys.join("; ")
    )
}

/// `Centre (m)` as it reads inside a sentence: `centre (m)` (an acronym such as `AABB` stays).
fn lower_first(s: &str) -> String {
    let mut c = s.chars();
    match (c.next(), c.next()) {
        (Some(a), Some(b)) if a.is_uppercase() && !b.is_uppercase() => a
            .to_lowercase()
            .chain(std::iter::once(b))
            .chain(c)
            .collect(),
        _ => s.to_string(),
    }
}

/// Wraps `text` at 100 columns, after `first` on the first line and `rest` on the others.
fn wrapped_as(first: &str, rest: &str, text: &str) -> String {
    let mut out = String::new();
    let mut prefix = first;
    let mut line = String::from(first);
    for word in text.split_whitespace() {
        if line.len() > prefix.len() && line.len() + 1 + word.len() > 100 {
            out.push_str(line.trim_end());
            out.push('\n');
            prefix = rest;
            line = String::from(rest);
        }
        line.push(' ');
        line.push_str(word);
    }
    out.push_str(line.trim_end());
    out.push('\n');
    out
}

/// Wraps `text` after `prefix` at 100 columns, `prefix` on every line.
fn wrapped(prefix: &str, text: &str) -> String {
    wrapped_as(prefix, prefix, text)
}

/// The built-in configuration as TOML with every field's meaning, accepted values and default
/// in comments: `vfaug default-config --commented`. Parsed, it is `Config::default()`.
pub fn commented_toml() -> String {
    let mut s = String::new();
    s.push_str(&wrapped(
        "#",
        "The built-in configuration of vfaug, every field with its meaning (units in parentheses), \
         the values it accepts and its default. A file given to --config needs only the fields \
         it changes; unknown fields are rejected, and a value outside its range is an error \
         naming the field. Generated from the code: `vfaug default-config --commented`.",
    ));
    for sec in sections() {
        if sec.fields.is_empty() {
            continue;
        }
        s.push('\n');
        if !sec.path.is_empty() {
            s.push_str(&format!("[{}]\n", sec.path));
        }
        s.push_str(&wrapped("##", &sec.doc));
        for f in &sec.fields {
            s.push('\n');
            s.push_str(&wrapped("#", &f.doc));
            s.push_str(&wrapped_as("# Accepts:", "#  ", &f.accepted.join("; ")));
            s.push_str(&format!("{} = {}\n", f.key, f.default));
        }
    }
    s
}

/// The reference as Markdown: `docs/config.md`, `vfaug default-config --markdown`.
pub fn markdown() -> String {
    let cell = |t: &str| t.replace('|', "\\|");
    let mut s = String::from(
        "# Configuration reference\n\n\
         <!-- Generated by `vfaug default-config --markdown` from the code (the doc comments of \
         protocol/src/config.rs, the rules of Config::validate, Config::default); a test fails \
         when this file differs. -->\n\n\
         Every command that runs the task takes `--config FILE`, a TOML file. Every field is \
         optional: a file needs only the fields it changes, the rest keep the defaults below \
         (`vfaug default-config` prints them all; `vfaug default-config --commented` prints \
         them with this page's text as comments). Unknown fields are rejected, and a value \
         outside what a field accepts is an error that names the field and the accepted \
         values (exit code 2). Units are in parentheses. Where a rule depends on other fields, \
         the numbers shown are those of the defaults.\n",
    );
    for sec in sections() {
        if sec.fields.is_empty() {
            continue;
        }
        let title = if sec.path.is_empty() {
            "top level".to_string()
        } else {
            format!("`[{}]`", sec.path)
        };
        s.push_str(&format!("\n## {title}\n\n{}\n\n", sec.doc));
        s.push_str("| field | meaning | accepts | default |\n|---|---|---|---|\n");
        for f in &sec.fields {
            s.push_str(&format!(
                "| `{}` | {} | {} | `{}` |\n",
                f.key,
                cell(&f.doc),
                cell(&f.accepted.join("; ")),
                cell(&f.default)
            ));
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The commented reference is the default configuration, value for value.
    #[test]
    fn commented_toml_parses_back_to_the_default() {
        let text = commented_toml();
        let back = Config::from_toml_str(&text, "<commented>").expect("parses");
        assert_eq!(back, Config::default());
    }

    /// Every field has a meaning and a default, and every key of the default's TOML is in the
    /// reference (a field added without a doc comment, or in a struct the reader cannot parse,
    /// fails here).
    #[test]
    fn every_field_is_documented_with_its_default() {
        let sections = sections();
        let fields: Vec<&Field> = sections.iter().flat_map(|s| &s.fields).collect();
        for f in &fields {
            assert!(!f.doc.is_empty(), "{}: no doc comment", f.path);
            assert!(!f.default.is_empty(), "{}: no default", f.path);
            assert!(!f.accepted.is_empty(), "{}: nothing accepted", f.path);
        }
        fn leaves(v: &toml::Value, path: &str, out: &mut Vec<String>) {
            match v.as_table() {
                Some(t) => {
                    for (k, v) in t {
                        let p = if path.is_empty() {
                            k.clone()
                        } else {
                            format!("{path}.{k}")
                        };
                        leaves(v, &p, out);
                    }
                }
                None => out.push(path.to_string()),
            }
        }
        let mut keys = Vec::new();
        let tree = toml::Value::try_from(Config::default()).expect("TOML");
        leaves(&tree, "", &mut keys);
        for k in keys {
            assert!(
                fields.iter().any(|f| f.path == k),
                "{k} is in the default configuration but not in the reference"
            );
        }
        // Every rule of the validation lands on a documented field.
        for (field, _) in Config::default().rules() {
            let base = field.split('[').next().unwrap_or(&field);
            assert!(fields.iter().any(|f| f.path == base), "rule on {field}");
        }
    }

    /// A rule that depends on another field shows the defaults' numbers; a range is as checked.
    #[test]
    fn accepted_values_are_the_validation_rules() {
        let sections = sections();
        let field = |p: &str| {
            sections
                .iter()
                .flat_map(|s| &s.fields)
                .find(|f| f.path == p)
                .unwrap_or_else(|| panic!("{p}"))
                .clone()
        };
        assert_eq!(
            field("task.horizon").accepted,
            ["an integer in [1, 100000]"]
        );
        assert_eq!(
            field("task.cube.mass").accepted,
            ["a finite number in (0, 100]"]
        );
        assert_eq!(field("task.cube.size").default, "0.05");
        assert!(
            field("task.gripper.max_opening").accepted[1].contains("task.cube.size (0.05)"),
            "{:?}",
            field("task.gripper.max_opening").accepted
        );
        assert!(field("field.strategy").accepted[0].contains("`\"on-policy\"`"));
        assert_eq!(field("field.on_policy.rounds").default, "5");
        assert_eq!(field("run.seed").default, "0");
    }

    /// `docs/config.md` is what the code makes (regenerate it with
    /// `vfaug default-config --markdown > docs/config.md`).
    #[test]
    fn docs_config_md_is_current() {
        let committed = include_str!("../../docs/config.md");
        assert!(
            committed == markdown(),
            "docs/config.md is stale: run `vfaug default-config --markdown > docs/config.md`"
        );
    }
}
