//! `include/evsc.h` is what cbindgen makes of this crate now: generated into a string and
//! compared; `EVSC_WRITE_HEADER=1` writes it instead.

use std::path::Path;

const REGENERATE: &str = "EVSC_WRITE_HEADER=1 cargo test -p evsc-capi --test header";

/// The header cbindgen generates from `src/` with `cbindgen.toml`.
fn generate() -> String {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml")).expect("cbindgen.toml reads");
    // The crate's sources alone (no `cargo metadata`): `with_src` follows the `mod` declarations.
    let bindings = cbindgen::Builder::new()
        .with_config(config)
        .with_src(dir.join("src/lib.rs"))
        .generate()
        .expect("cbindgen generates the header");
    let mut bytes = Vec::new();
    bindings.write(&mut bytes);
    String::from_utf8(bytes).expect("the header is UTF-8")
}

#[test]
fn the_committed_header_is_the_generated_one() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("include/evsc.h");
    let generated = generate();
    if std::env::var_os("EVSC_WRITE_HEADER").is_some_and(|v| v != "0") {
        std::fs::write(&path, &generated).expect("include/evsc.h is writable");
        eprintln!("wrote {}", path.display());
        return;
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    if committed != generated {
        let line = committed
            .lines()
            .zip(generated.lines())
            .position(|(a, b)| a != b)
            .unwrap_or_else(|| committed.lines().count().min(generated.lines().count()))
            + 1;
        panic!(
            "{} differs from what cbindgen generates from the sources (first at line {line}); \
             regenerate it with\n    {REGENERATE}\nand commit it",
            path.display()
        );
    }
}

#[test]
fn the_header_declares_every_function_of_the_api() {
    let h = generate();
    for f in [
        "evsc_controller_new",
        "evsc_controller_free",
        "evsc_controller_step",
        "evsc_controller_reset",
        "evsc_controller_period",
        "evsc_controller_names",
        "evsc_last_error",
        "evsc_version",
        "evsc_ecu_size_of_controller",
        "evsc_ecu_align_of_controller",
        "evsc_ecu_init",
        "evsc_ecu_step",
        "evsc_ecu_reset",
    ] {
        assert!(h.contains(&format!("{f}(")), "{f} missing from the header");
    }
    for t in
        ["typedef struct EvscMeasurement", "typedef struct EvscOutput", "EvscController", "EvscEcuController"]
    {
        assert!(h.contains(t), "{t} missing from the header");
    }
}
