//! Writes evsc-core's source, rewritten to f32 (`src/rewrite.rs`), into `OUT_DIR`: every file
//! under `../evsc-core/src`, each `mod name;` given the absolute `#[path]` of its rewritten file
//! (the crate root is `include!`d, where relative module paths would not resolve), the crate
//! root's inner attributes left to `src/lib.rs`.

extern crate alloc;

#[path = "src/rewrite.rs"]
#[allow(dead_code)]
mod rewrite;

use std::path::{Path, PathBuf};

fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> =
        std::fs::read_dir(dir).expect("read evsc-core/src").map(|e| e.unwrap().path()).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            walk(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

/// `mod name;` (with any visibility) on a line of its own: (indent and visibility, name).
fn mod_decl(line: &str) -> Option<(&str, &str)> {
    let t = line.trim_end();
    let rest = t.strip_suffix(';')?;
    let i = rest.find("mod ")?;
    let (head, name) = (&rest[..i], rest[i + 4..].trim());
    let vis = head.trim();
    let vis_ok = vis.is_empty() || vis == "pub" || (vis.starts_with("pub(") && vis.ends_with(')'));
    (vis_ok && !name.is_empty() && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'))
        .then_some((head, name))
}

fn main() {
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap());
    let src = manifest.join("../evsc-core/src").canonicalize().expect("crates/evsc-core/src");
    let out = PathBuf::from(std::env::var_os("OUT_DIR").unwrap());
    println!("cargo:rerun-if-changed={}", src.display());
    println!("cargo:rerun-if-changed=src/rewrite.rs");
    let mut files = Vec::new();
    walk(&src, &mut files);
    let mut counts = rewrite::CoreRewriteCounts::default(); // unused here: the study reports them
    for f in &files {
        let rel = f.strip_prefix(&src).unwrap();
        let text = std::fs::read_to_string(f).unwrap();
        let text = rewrite::core_source_f32(&text, &mut counts);
        // Where this file's child modules live (the mod-rs rule).
        let dir = rel.parent().unwrap_or(Path::new(""));
        let stem = rel.file_stem().unwrap().to_str().unwrap();
        let child_dir = if stem == "lib" || stem == "mod" { dir.to_path_buf() } else { dir.join(stem) };
        let is_root = rel == Path::new("lib.rs");
        let mut o = String::with_capacity(text.len() + 1024);
        for line in text.lines() {
            if is_root && (line.starts_with("#![") || line.starts_with("//!")) {
                continue;
            }
            if let Some((head, name)) = mod_decl(line) {
                let a = child_dir.join(format!("{name}.rs"));
                let b = child_dir.join(name).join("mod.rs");
                let target = if src.join(&a).is_file() {
                    a
                } else if src.join(&b).is_file() {
                    b
                } else {
                    panic!("{}: module `{name}` has no file", rel.display())
                };
                let indent = &head[..head.len() - head.trim_start().len()];
                o.push_str(&format!("{indent}#[path = {:?}]\n", out.join(&target).display().to_string()));
            }
            o.push_str(line);
            o.push('\n');
        }
        let dst = out.join(rel);
        std::fs::create_dir_all(dst.parent().unwrap()).unwrap();
        std::fs::write(&dst, o).unwrap();
    }
}
