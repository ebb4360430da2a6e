//! The f32 rewrite of evsc-core's source text: the libm functions to their f32 versions, then
//! every `f64` to `f32`. Shared by this crate's build script and crates/evsc-embedded's
//! precision study (the firmware's f32 copy, where its test is).

use alloc::collections::BTreeMap;
use alloc::format;
use alloc::string::String;

/// The rewrites, in the order applied, to every `.rs` file under evsc-core's `src/`: (what, why).
pub const CORE_REWRITES: [(&str, &str); 2] = [
    (
        "`libm::<name>(` → `libm::<name>f(`",
        "the libm crate's f32 version of each maths function (sqrtf, expf, sincosf, …)",
    ),
    (
        "`f64` → `f32`, everywhere",
        "types, `f64::NAN`/`INFINITY`/`consts::PI`/`max`, literal suffixes (`0.0f64`, `1e-9_f64`)",
    ),
];

/// What the rewrites changed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CoreRewriteCounts {
    /// Files rewritten.
    pub files: usize,
    /// libm calls renamed, by function.
    pub libm: BTreeMap<String, usize>,
    /// Occurrences of `f64` replaced.
    pub f64_to_f32: usize,
}

/// evsc-core source text in f32: [`CORE_REWRITES`] applied to `src`.
pub fn core_source_f32(src: &str, counts: &mut CoreRewriteCounts) -> String {
    // 1. `libm::<ident>(` → `libm::<ident>f(`.
    let mut out = String::with_capacity(src.len());
    let mut rest = src;
    while let Some(i) = rest.find("libm::") {
        let (head, tail) = rest.split_at(i + "libm::".len());
        out.push_str(head);
        let name_len = tail.find(|c: char| !(c.is_ascii_alphanumeric() || c == '_')).unwrap_or(tail.len());
        let name = &tail[..name_len];
        out.push_str(name);
        if tail[name_len..].starts_with('(') && !name.is_empty() {
            out.push('f');
            *counts.libm.entry(format!("{name} → {name}f")).or_default() += 1;
        }
        rest = &tail[name_len..];
    }
    out.push_str(rest);
    // 2. Every `f64` → `f32`.
    counts.f64_to_f32 += out.matches("f64").count();
    out.replace("f64", "f32")
}
