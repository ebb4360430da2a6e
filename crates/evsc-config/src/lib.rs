//! # evsc-config
//!
//! Reads evsc's TOML files into the typed structs of `evsc-core`, with errors that say where and
//! what: the file, the key, the value and the allowed range. A key left out of a file keeps its
//! built-in default; an unknown key, a syntax error, a non-finite or out-of-range value is refused.

use evsc_core::params::{ParamError, Params};
use serde::{de::DeserializeOwned, Serialize};
use std::path::{Path, PathBuf};

/// Why a configuration file could not be used. Every variant displays as one line.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    // Not a `source`: the message already carries it, and a chain would print it twice.
    #[error("cannot read {}: {reason}", path.display())]
    Io { path: PathBuf, reason: std::io::Error },
    /// Readable, but not a text file evsc reads: a device, a folder, too large, not UTF-8.
    #[error("cannot read {}: {reason}", path.display())]
    Refused { path: PathBuf, reason: String },
    #[error("{origin}:{line}:{column}: {message}")]
    Syntax { origin: String, line: usize, column: usize, message: String },
    #[error("{origin}: {}", shorten_numbers(&error.to_string()))]
    Invalid { origin: String, error: ParamError },
    /// An edit of one key ([`with_edits`]) that a file could not hold either: an unknown key, a
    /// value of the wrong kind.
    #[error("{origin}: {message}")]
    Edit { origin: String, message: String },
}

/// A parameter struct that can check its own values.
pub trait Validate {
    fn validate(&self) -> Result<(), ParamError>;
}

impl Validate for Params {
    fn validate(&self) -> Result<(), ParamError> {
        Params::validate(self)
    }
}

/// Parses `text` (named `origin` in messages) over the defaults of `T`, then validates it.
pub fn from_toml_str<T: DeserializeOwned + Validate>(text: &str, origin: &str) -> Result<T, ConfigError> {
    let value: T = toml::from_str(text).map_err(|e| {
        let start = e.span().map_or(0, |s| s.start);
        let (line, column) = line_col(text, start);
        let mut message = shorten_quoted(&one_line(e.message()));
        if let Some(m) = wrong_kind(&message, text, start) {
            message = m;
        }
        // A wrong value's message names only the type: say whose value it is. A table read as a
        // whole (a tagged one: `[road]`, `[steering]`) is reported at its header: name its key
        // holding the value.
        if let Some(key) = key_at(text, start)
            .or_else(|| header_at(text, start))
            .map(|k| shorten(&k, MAX_ECHO))
            .map(|k| key_in_table(text, &k, e.message()).unwrap_or(k))
            .filter(|k| !names(&message, k))
        {
            message = format!("{key}: {message}");
        }
        ConfigError::Syntax { origin: origin.to_string(), line, column, message }
    })?;
    value.validate().map_err(|error| ConfigError::Invalid { origin: origin.to_string(), error })?;
    Ok(value)
}

/// Loads `T` from a TOML file over its defaults.
pub fn from_toml_file<T: DeserializeOwned + Validate>(path: &Path) -> Result<T, ConfigError> {
    let text = read_text(path)?;
    from_toml_str(&text, &path.display().to_string())
}

/// The largest file [`read_text`] reads: parameter and scenario files are a few kB, the largest
/// input evsc ships (the recorded upper-layer instances) well under 1 MB.
pub const MAX_TEXT_BYTES: u64 = 16 << 20;

/// Reads a user-named text file (parameters, scenario, campaign, recorded instances): only a
/// regular file, so that a device (`/dev/zero`) or a FIFO is refused instead of read forever or
/// waited on; at most [`MAX_TEXT_BYTES`]; UTF-8.
pub fn read_text(path: &Path) -> Result<String, ConfigError> {
    use std::io::Read;
    let io = |reason| ConfigError::Io { path: path.to_path_buf(), reason };
    let refused = |reason: String| ConfigError::Refused { path: path.to_path_buf(), reason };
    let too_large =
        || refused(format!("larger than {} MiB (a parameter file is a few kB)", MAX_TEXT_BYTES >> 20));
    // `metadata` follows symbolic links: a link to a regular file is fine.
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(refused(format!("not a regular file but {}", file_kind(&meta.file_type()))));
    }
    if meta.len() > MAX_TEXT_BYTES {
        return Err(too_large());
    }
    let file = std::fs::File::open(path).map_err(io)?;
    // The file may have grown since `metadata`: read one byte past the limit to tell.
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    file.take(MAX_TEXT_BYTES + 1).read_to_end(&mut bytes).map_err(io)?;
    if bytes.len() as u64 > MAX_TEXT_BYTES {
        return Err(too_large());
    }
    String::from_utf8(bytes).map_err(|e| {
        let at = e.utf8_error().valid_up_to();
        let (line, column) = line_col(std::str::from_utf8(&e.as_bytes()[..at]).unwrap_or(""), at);
        refused(format!(
            "not UTF-8 text (an invalid byte at line {line}, column {column}); is it a text file?"
        ))
    })
}

fn file_kind(t: &std::fs::FileType) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_char_device() {
            return "a character device";
        }
        if t.is_block_device() {
            return "a block device";
        }
        if t.is_fifo() {
            return "a named pipe";
        }
        if t.is_socket() {
            return "a socket";
        }
    }
    if t.is_dir() {
        "a folder"
    } else {
        "a special file"
    }
}

/// The parameter set: the built-in defaults, overridden by `path` when given.
pub fn load_params(path: Option<&Path>) -> Result<Params, ConfigError> {
    match path {
        Some(p) => from_toml_file(p),
        None => Ok(Params::default()),
    }
}

/// TOML text that [`from_toml_str`] reads back to the same value.
pub fn to_toml<T: Serialize>(value: &T) -> String {
    // Serializing plain structs of numbers cannot fail.
    toml::to_string(value).unwrap_or_default()
}

/// Most dotted parts of a parameter key (the deepest are three: `plant.tire_front.scale_mu_y`).
pub const MAX_KEY_PARTS: usize = 8;

/// `base` with `edits` applied: each a dotted key (`vehicle.mass`) and the value a file would
/// give it. Each edit is first read on its own, as a one-line file would be, so that an unknown
/// key or a value of the wrong kind is refused with the message a file gets (naming the key
/// rather than a line); then the edited set is validated as a whole. `origin` names the edits in
/// messages (`parameter overrides`).
pub fn with_edits<T>(base: &T, edits: &[(String, toml::Value)], origin: &str) -> Result<T, ConfigError>
where
    T: Serialize + DeserializeOwned + Validate,
{
    let edit = |message: String| ConfigError::Edit { origin: origin.to_string(), message };
    let mut table = toml::Table::try_from(base).map_err(|e| edit(e.to_string()))?;
    for (key, value) in edits {
        // Bounded before anything nests it: a key of thousands of parts would overflow the stack
        // of the TOML serializer below.
        let parts: Vec<&str> = key.split('.').collect();
        if parts.len() > MAX_KEY_PARTS {
            return Err(edit(format!(
                "`{}` has {} dotted parts; parameter keys have at most {MAX_KEY_PARTS}",
                shorten(key, MAX_ECHO),
                parts.len()
            )));
        }
        if parts.iter().any(|p| p.is_empty()) {
            return Err(edit(format!(
                "`{}` is not a dotted key such as `vehicle.mass`",
                shorten(key, MAX_ECHO)
            )));
        }
        // A whole section would be replaced by its defaults but for the keys given: refused.
        if get_value(&table, &parts).is_some_and(toml::Value::is_table) {
            return Err(edit(format!("{key} is a section; set its keys one by one ({key}.…)")));
        }
        // The key alone, as a file holding only it.
        let mut alone = value.clone();
        for p in parts.iter().rev() {
            alone = toml::Value::Table(toml::Table::from_iter([(p.to_string(), alone)]));
        }
        let text = toml::to_string(&alone).map_err(|e| edit(format!("{key}: {e}")))?;
        if let Err(e) = toml::from_str::<T>(&text) {
            let mut message = shorten_quoted(&one_line(e.message()));
            if let Some(m) = wrong_kind(&message, &text, e.span().map_or(0, |s| s.start)) {
                message = m;
            }
            if !names(&message, key) {
                message = format!("{}: {message}", shorten(key, MAX_ECHO));
            }
            return Err(edit(message));
        }
        // Into the whole set.
        let mut at = &mut table;
        for p in &parts[..parts.len() - 1] {
            let entry = at.entry(p.to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
            at = match entry {
                toml::Value::Table(t) => t,
                _ => return Err(edit(format!("{key}: `{p}` holds a value, not a table"))),
            };
        }
        at.insert(parts[parts.len() - 1].to_string(), value.clone());
    }
    let text = toml::to_string(&table).map_err(|e| edit(e.to_string()))?;
    from_toml_str(&text, origin)
}

fn get_value<'a>(table: &'a toml::Table, parts: &[&str]) -> Option<&'a toml::Value> {
    let (last, path) = parts.split_last()?;
    let mut t = table;
    for p in path {
        t = t.get(*p)?.as_table()?;
    }
    t.get(*last)
}

/// The value of a dotted key (`vehicle.mass`) in `value` as TOML holds it, if there is one.
pub fn get_key<T: Serialize>(value: &T, key: &str) -> Option<toml::Value> {
    let mut v = toml::Value::try_from(value).ok()?;
    for p in key.split('.') {
        v = v.as_table_mut()?.remove(p)?;
    }
    Some(v)
}

/// Every dotted key of `value` that holds a value rather than a table, sorted.
pub fn keys<T: Serialize>(value: &T) -> Vec<String> {
    fn walk(prefix: &str, t: &toml::Table, out: &mut Vec<String>) {
        for (k, v) in t {
            let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
            match v {
                toml::Value::Table(inner) => walk(&key, inner, out),
                _ => out.push(key),
            }
        }
    }
    let mut out = Vec::new();
    if let Ok(t) = toml::Table::try_from(value) {
        walk("", &t, &mut out);
    }
    out
}

fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

/// The dotted key (`section.key`) of the `key = value` line holding `offset`, if it is one.
fn key_at(text: &str, offset: usize) -> Option<String> {
    let before = &text[..offset.min(text.len())];
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let line = text[line_start..].lines().next()?;
    let key = line.split_once('=')?.0.trim().trim_matches('"');
    let bare = |k: &str| !k.is_empty() && k.chars().all(|c| c.is_ascii_alphanumeric() || "_-.".contains(c));
    if !bare(key) {
        return None;
    }
    let section = before[..line_start]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('[') && l.ends_with(']'))
        .map(|l| l.trim_matches(|c| c == '[' || c == ']').trim().to_string());
    Some(match section {
        Some(s) if bare(&s) => format!("{s}.{key}"),
        _ => key.to_string(),
    })
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// The most characters of a file's text a message echoes (a value, a key).
const MAX_ECHO: usize = 40;

/// `s` cut to `max` characters, `…` marking the cut.
fn shorten(s: &str, max: usize) -> String {
    match s.char_indices().nth(max) {
        Some((i, _)) => format!("{}…", &s[..i]),
        None => s.to_string(),
    }
}

/// `message` with every "…" or `…` quotation (a value or a key echoed from the file) cut to a
/// few dozen characters, for the messages of any parser (TOML, JSON) that echo what they read.
pub fn shorten_quoted(message: &str) -> String {
    let mut out = String::with_capacity(message.len().min(512));
    let mut rest = message;
    while let Some(open) = rest.find(['"', '`']) {
        let q = rest[open..].chars().next().unwrap_or('"');
        out.push_str(&rest[..=open]);
        rest = &rest[open + 1..];
        // A quotation that does not close runs to the end of the message.
        let close = rest.find(q).unwrap_or(rest.len());
        out.push_str(&shorten(&rest[..close], MAX_ECHO));
        rest = &rest[close..];
        if let Some(c) = rest.chars().next() {
            out.push(c);
            rest = &rest[c.len_utf8()..];
        }
    }
    out.push_str(rest);
    out
}

/// Numbers of more than 24 characters (`1e300` printed in full) in scientific notation.
fn shorten_numbers(message: &str) -> String {
    let words: Vec<String> = message
        .split(' ')
        .map(|w| match w.parse::<f64>() {
            Ok(x) if w.len() > 24 => format!("{x:e}"),
            _ => shorten(w, 2 * MAX_ECHO),
        })
        .collect();
    words.join(" ")
}

/// Serde's "invalid type: …, expected f64" in the file's words: a table, date or array where a
/// scalar belongs says so ("expected a number, found a table"), Rust's type names become TOML's.
fn wrong_kind(message: &str, text: &str, offset: usize) -> Option<String> {
    let rest = message.strip_prefix("invalid type: ")?;
    let (found, expected) = rest.split_once(", expected ")?;
    let expected = match expected {
        "f64" | "f32" => "a number",
        "a boolean" | "bool" => "true or false",
        "u8" | "u16" | "u32" | "u64" | "usize" | "i8" | "i16" | "i32" | "i64" | "isize" => "an integer",
        e if e.starts_with("struct ") => "a table",
        e => e,
    };
    let value = text.get(offset..).unwrap_or("").trim_start();
    Some(match found {
        "map" if value.starts_with(|c: char| c.is_ascii_digit()) => {
            format!("expected {expected}, found a date or time")
        }
        "map" => format!("expected {expected}, found a table"),
        "sequence" => format!("expected {expected}, found an array"),
        _ => format!("invalid type: {found}, expected {expected}"),
    })
}

/// Whether `message` already names `key`: the dotted key, or serde's "unknown field `mas`" for
/// its last part; not merely the letters somewhere in another word ("unknown variant `a`" of a
/// table `speed.mode = { a = 1 }` does not say whose variant).
fn names(message: &str, key: &str) -> bool {
    let last = key.rsplit('.').next().unwrap_or(key);
    message.contains(key) || message.starts_with(&format!("unknown field `{last}`"))
}

/// When `message` is serde's "invalid type: …" or "unknown variant `…`" for the table at `key`
/// read as a whole, the dotted keys of that table holding such a value (one, or a few joined by
/// "or").
fn key_in_table(text: &str, key: &str, message: &str) -> Option<String> {
    // A variant is given as a string (`first = "up"`) or as a table (`first = { up = 1 }`).
    let variant = message.strip_prefix("unknown variant `").and_then(|m| m.split_once('`')).map(|(v, _)| v);
    let as_string = variant.map(|v| format!("string {v:?}"));
    let found = match &as_string {
        Some(v) => v.as_str(),
        None => message.strip_prefix("invalid type: ")?.rsplit_once(", expected ")?.0,
    };
    let root: toml::Table = toml::from_str(text).ok()?;
    let mut table = &root;
    for part in key.split('.') {
        table = table.get(part)?.as_table()?;
    }
    let echoed = |prefix: &str| found.strip_prefix(prefix).map(|v| v.trim_matches('`'));
    let matches = |v: &toml::Value| match v {
        toml::Value::String(s) => found.strip_prefix("string ").is_some_and(|q| q == format!("{s:?}")),
        toml::Value::Integer(i) => echoed("integer ").is_some_and(|x| x == i.to_string()),
        toml::Value::Float(f) => echoed("floating point ")
            .and_then(|x| x.parse::<f64>().ok())
            .is_some_and(|x| x == *f || (x.is_nan() && f.is_nan())),
        toml::Value::Boolean(b) => echoed("boolean ").is_some_and(|x| x == b.to_string()),
        toml::Value::Datetime(_) => false,
        toml::Value::Array(_) => found == "sequence",
        toml::Value::Table(t) => found == "map" || variant.is_some_and(|v| t.contains_key(v)),
    };
    let hits: Vec<String> = table
        .iter()
        .filter(|(_, v)| matches(v))
        .map(|(k, _)| format!("{key}.{}", shorten(k, MAX_ECHO)))
        .collect();
    (!hits.is_empty() && hits.len() <= 3).then(|| hits.join(" or "))
}

/// The dotted name of the `[section]` or `[[section]]` header holding `offset`, if it is one.
fn header_at(text: &str, offset: usize) -> Option<String> {
    let before = &text[..offset.min(text.len())];
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let line = text[line_start..].lines().next()?.trim();
    let name = line.strip_prefix('[')?.split(']').next()?.trim_matches(|c| c == '[' || c == ' ');
    (!name.is_empty()).then(|| name.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_round_trip_exactly() {
        let p = Params::default();
        let text = to_toml(&p);
        let back: Params = from_toml_str(&text, "roundtrip").unwrap();
        assert_eq!(back, p);
        assert_eq!(to_toml(&back), text);
    }

    #[test]
    fn awkward_values_round_trip_exactly() {
        let mut p = Params::default();
        p.vehicle.mass = 1_234.567_890_123_456_7;
        p.tire.sigma1 = 1e-7;
        p.road.mu = 0.1 + 0.2; // not exactly 0.3
        let back: Params = from_toml_str(&to_toml(&p), "roundtrip").unwrap();
        assert_eq!(back, p);
    }

    #[test]
    fn missing_keys_keep_defaults() {
        let p: Params = from_toml_str("[vehicle]\nmass = 1800.0\n", "t.toml").unwrap();
        let d = Params::default();
        assert_eq!(p.vehicle.mass, 1800.0);
        assert_eq!(p.vehicle.lf, d.vehicle.lf);
        assert_eq!(p.tire, d.tire);
        assert_eq!(p.road, d.road);
        let empty: Params = from_toml_str("", "empty.toml").unwrap();
        assert_eq!(empty, d);
    }

    #[test]
    fn unknown_key_is_named_with_its_line() {
        let e = from_toml_str::<Params>("[vehicle]\nmass = 1800.0\nmas = 3\n", "p.toml").unwrap_err();
        let msg = e.to_string();
        assert!(msg.starts_with("p.toml:3:"), "{msg}");
        assert!(msg.contains("mas"), "{msg}");
        let e = from_toml_str::<Params>("[wheels]\nx = 1\n", "p.toml").unwrap_err().to_string();
        assert!(e.contains("wheels"), "{e}");
    }

    #[test]
    fn syntax_error_is_one_line_with_position() {
        let msg = from_toml_str::<Params>("[vehicle]\nmass = = 3\n", "p.toml").unwrap_err().to_string();
        assert!(msg.starts_with("p.toml:2:"), "{msg}");
        assert!(!msg.contains('\n'));
    }

    #[test]
    fn bad_values_name_key_value_and_range() {
        let msg = from_toml_str::<Params>("[vehicle]\nmass = -5.0\n", "p.toml").unwrap_err().to_string();
        assert_eq!(msg, "p.toml: vehicle.mass = -5 is outside the allowed range [100, 10000] kg");
        let msg = from_toml_str::<Params>("[road]\nmu = nan\n", "p.toml").unwrap_err().to_string();
        assert_eq!(msg, "p.toml: road.mu = NaN is not a finite number");
        let msg = from_toml_str::<Params>("[tire]\nsigma0 = inf\n", "p.toml").unwrap_err().to_string();
        assert!(msg.contains("tire.sigma0 = inf is not a finite number"), "{msg}");
    }

    #[test]
    fn wrong_type_is_refused() {
        let msg = from_toml_str::<Params>("[vehicle]\nmass = \"heavy\"\n", "p.toml").unwrap_err().to_string();
        assert_eq!(msg, "p.toml:2:8: vehicle.mass: invalid type: string \"heavy\", expected a number");
        let msg = from_toml_str::<Params>("[road]\nmu = 1\n[upper]\nhorizon = [1]\n", "p.toml")
            .unwrap_err()
            .to_string();
        assert!(msg.starts_with("p.toml:4:") && msg.contains("upper.horizon: "), "{msg}");
    }

    #[test]
    fn missing_file_names_the_path() {
        let e = load_params(Some(Path::new("/nonexistent/params.toml"))).unwrap_err().to_string();
        assert!(e.starts_with("cannot read /nonexistent/params.toml:"), "{e}");
        assert_eq!(e.matches("No such file").count(), 1, "{e}");
    }

    #[test]
    fn a_huge_value_or_key_is_echoed_short() {
        let big = "x".repeat(10_000);
        for text in [
            format!("[vehicle]\nmass = \"{big}\"\n"),
            format!("[vehicle]\n{big} = 1\n"),
            format!("[{big}]\nmass = 1\n"),
            format!("[vehicle]\nmass = 1{big}\n"),
            format!("[vehicle]\nmass = 1{}\n", "0".repeat(300)),
        ] {
            let msg = from_toml_str::<Params>(&text, "p.toml").unwrap_err().to_string();
            assert!(msg.chars().count() < 400 && !msg.contains('\n'), "{} chars: {msg}", msg.len());
            assert!(!msg.contains(&"x".repeat(MAX_ECHO + 1)), "{msg}");
        }
        let msg = from_toml_str::<Params>(&format!("[vehicle]\nmass = \"{big}\"\n"), "p.toml")
            .unwrap_err()
            .to_string();
        assert_eq!(
            msg,
            format!(
                "p.toml:2:8: vehicle.mass: invalid type: string \"{}…\", expected a number",
                "x".repeat(40)
            )
        );
        let msg = from_toml_str::<Params>("[vehicle]\nmass = 1e300\n", "p.toml").unwrap_err().to_string();
        assert_eq!(msg, "p.toml: vehicle.mass = 1e300 is outside the allowed range [100, 10000] kg");
    }

    #[test]
    fn a_table_date_or_array_for_a_number_says_so() {
        let err = |t: &str| from_toml_str::<Params>(t, "p.toml").unwrap_err().to_string();
        assert_eq!(
            err("[vehicle]\nmass = { a = 1 }\n"),
            "p.toml:2:8: vehicle.mass: expected a number, found a table"
        );
        assert_eq!(
            err("[vehicle]\nmass = 1979-05-27\n"),
            "p.toml:2:8: vehicle.mass: expected a number, found a date or time"
        );
        assert_eq!(
            err("[vehicle]\nmass = [1, 2]\n"),
            "p.toml:2:8: vehicle.mass: expected a number, found an array"
        );
        assert_eq!(
            err("[vehicle.mass]\na = 1\n"),
            "p.toml:1:1: vehicle.mass: expected a number, found a table"
        );
        assert_eq!(err("vehicle = 3\n"), "p.toml:1:11: vehicle: invalid type: integer `3`, expected a table");
    }

    /// A tagged table (`[road]`, `[steering]`) is read as a whole and reported at its header.
    #[allow(dead_code)] // read by the deserializer only
    #[derive(serde::Deserialize, Debug)]
    #[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
    enum Tagged {
        Uniform {
            mu: f64,
            #[serde(default)]
            side: Side,
        },
    }

    #[derive(serde::Deserialize, Debug, Default)]
    #[serde(rename_all = "kebab-case")]
    enum Side {
        #[default]
        Left,
        Right,
    }

    #[allow(dead_code)] // read by the deserializer only
    #[derive(serde::Deserialize, Debug)]
    #[serde(deny_unknown_fields)]
    struct File {
        road: Tagged,
        #[serde(default)]
        side: Side,
    }

    impl Validate for File {
        fn validate(&self) -> Result<(), ParamError> {
            Ok(())
        }
    }

    #[test]
    fn a_wrong_value_in_a_tagged_table_names_its_key() {
        let err = |t: &str| from_toml_str::<File>(t, "s.toml").unwrap_err().to_string();
        let road = "[road]\nkind = \"uniform\"\n";
        assert_eq!(
            err(&format!("{road}mu = \"wet\"\n")),
            "s.toml:1:1: road.mu: invalid type: string \"wet\", expected a number"
        );
        assert_eq!(
            err(&format!("{road}mu = true\n")),
            "s.toml:1:1: road.mu: invalid type: boolean `true`, expected a number"
        );
        assert_eq!(
            err(&format!("{road}mu = [1]\n")),
            "s.toml:1:1: road.mu: expected a number, found an array"
        );
        assert_eq!(err(&format!("{road}mu = 1\nside = \"up\"\n")).split(": ").nth(1), Some("road.side"));
        assert_eq!(
            err(&format!("{road}mu = 1\nside = {{ up = 1 }}\n")).split(": ").nth(1),
            Some("road.side")
        );
        // Two keys holding the value: both are named.
        let e = err("[road]\nkind = \"uniform\"\nmu = \"x\"\nside = \"x\"\n");
        assert!(e.contains("road.mu or road.side") || e.contains("road.side or road.mu"), "{e}");
    }

    #[test]
    fn an_enum_given_a_table_names_its_key() {
        // Not hidden by the variant's name happening to be the key's last letters.
        let e = from_toml_str::<File>("side = { a = 1 }\n[road]\nkind = \"uniform\"\nmu = 1\n", "s.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("side") && e.contains("unknown variant `a`"), "{e}");
        let e = from_toml_str::<File>("[road]\nkind = \"uniform\"\nmu = 1\n[side]\na = 1\n", "s.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("side.a: unknown variant `a`"), "{e}");
    }

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("evsc-config-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d.join(name)
    }

    #[test]
    fn special_huge_and_binary_files_are_refused() {
        let e = load_params(Some(Path::new("/dev/zero"))).unwrap_err().to_string();
        assert_eq!(e, "cannot read /dev/zero: not a regular file but a character device");
        let e = load_params(Some(Path::new("/"))).unwrap_err().to_string();
        assert_eq!(e, "cannot read /: not a regular file but a folder");
        #[cfg(unix)]
        {
            // A FIFO nobody writes to would block a reader forever.
            let fifo = scratch("fifo.toml");
            let _ = std::fs::remove_file(&fifo);
            let made = std::process::Command::new("mkfifo").arg(&fifo).status().is_ok_and(|s| s.success());
            if made {
                let e = read_text(&fifo).unwrap_err().to_string();
                assert!(e.ends_with("not a regular file but a named pipe"), "{e}");
                std::fs::remove_file(&fifo).unwrap();
            }
        }
        // A sparse file: large to read, cheap to make.
        let huge = scratch("huge.toml");
        std::fs::File::create(&huge).unwrap().set_len(MAX_TEXT_BYTES + 1).unwrap();
        let e = load_params(Some(&huge)).unwrap_err().to_string();
        assert_eq!(
            e,
            format!("cannot read {}: larger than 16 MiB (a parameter file is a few kB)", huge.display())
        );
        std::fs::remove_file(&huge).unwrap();
        let bin = scratch("bin.toml");
        std::fs::write(&bin, b"[vehicle]\nmass = \xff\xfe\n").unwrap();
        let e = load_params(Some(&bin)).unwrap_err().to_string();
        assert_eq!(
            e,
            format!(
                "cannot read {}: not UTF-8 text (an invalid byte at line 2, column 8); is it a text file?",
                bin.display()
            )
        );
        std::fs::remove_file(&bin).unwrap();
        let ok = scratch("ok.toml");
        std::fs::write(&ok, "[vehicle]\nmass = 1800.0\n").unwrap();
        assert_eq!(load_params(Some(&ok)).unwrap().vehicle.mass, 1800.0);
        std::fs::remove_dir_all(ok.parent().unwrap()).unwrap();
    }

    #[test]
    fn every_key_is_documented() {
        let doc = include_str!("../../../docs/parameters.md");
        let p = Params::default();
        for f in p.fields() {
            let key = f.key.split_once('.').unwrap().1;
            assert!(doc.contains(&format!("| `{key}` |")), "docs/parameters.md lacks {}", f.key);
        }
    }

    #[test]
    fn every_field_key_is_a_toml_key() {
        // The ranges in `fields()` must name real keys, or error messages would point nowhere.
        let text = to_toml(&Params::default());
        let table: toml::Table = toml::from_str(&text).unwrap();
        let p = Params::default();
        let keys = p.fields();
        let mut n = 0;
        for f in keys {
            let (sec, key) = f.key.split_once('.').unwrap();
            assert!(table[sec].get(key).is_some(), "{} is not in the TOML", f.key);
            n += 1;
        }
        // Switches (`esc.brake_only`, …) have no range; every number needs one.
        let total: usize =
            table.values().map(|s| s.as_table().unwrap().values().filter(|v| !v.is_bool()).count()).sum();
        assert_eq!(n, total, "every numeric TOML key needs a range");
    }

    #[test]
    fn a_key_of_thousands_of_parts_is_refused_not_a_stack_overflow() {
        let key = std::iter::repeat_n("a", 5000).collect::<std::vec::Vec<_>>().join(".");
        let e = with_edits(&Params::default(), &[(key, toml::Value::Float(1.0))], "overrides").unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("has 5000 dotted parts") && msg.contains("at most 8"), "{msg}");
    }

    #[test]
    fn edits_apply_one_key_and_are_refused_as_a_file_would_be() {
        let d = Params::default();
        let edits = |list: &[(&str, toml::Value)]| -> Vec<(String, toml::Value)> {
            list.iter().map(|(k, v)| (k.to_string(), v.clone())).collect()
        };
        // An integer where a number belongs is a number, as in a file.
        let p =
            with_edits(&d, &edits(&[("vehicle.mass", 1500.into()), ("road.mu", 0.4.into())]), "o").unwrap();
        assert_eq!((p.vehicle.mass, p.road.mu), (1500.0, 0.4));
        assert_eq!(p.vehicle.lf, d.vehicle.lf);
        assert_eq!(get_key(&p, "vehicle.mass"), Some(toml::Value::Float(1500.0)));
        assert!(get_key(&p, "vehicle.mas").is_none());
        assert!(keys(&p).iter().any(|k| k == "vehicle.mass"));
        assert!(keys(&p).iter().all(|k| get_key(&p, k).is_some_and(|v| !v.is_table())));

        let err =
            |list: &[(&str, toml::Value)]| with_edits(&d, &edits(list), "overrides").unwrap_err().to_string();
        // The same words as a file with that key gets.
        let file = from_toml_str::<Params>("[vehicle]\nmas = 1500\n", "f.toml").unwrap_err().to_string();
        let e = err(&[("vehicle.mas", 1500.into())]);
        assert_eq!(e.strip_prefix("overrides: "), file.strip_prefix("f.toml:2:1: "), "{e} / {file}");
        assert!(e.contains("unknown field `mas`") && e.contains("`mass`"), "{e}");
        assert!(err(&[("vehicl.mass", 1.into())]).contains("unknown field `vehicl`"));
        assert_eq!(
            err(&[("vehicle.mass", "heavy".into())]),
            "overrides: vehicle.mass: invalid type: string \"heavy\", expected a number"
        );
        let e = err(&[("vehicle.mass", (-5.0).into())]);
        assert!(e.starts_with("overrides: vehicle.mass = -5 is outside the allowed range"), "{e}");
        assert!(err(&[("vehicle.mass", f64::NAN.into())]).contains("vehicle.mass"));
        assert!(err(&[("vehicle..mass", 1.into())]).contains("not a dotted key"));
        assert!(err(&[("vehicle", 1.into())]).contains("vehicle is a section"));
        let section = toml::Value::Table(toml::Table::from_iter([("mass".to_string(), 1500.into())]));
        assert!(err(&[("vehicle", section)]).contains("set its keys one by one"));
    }
}
