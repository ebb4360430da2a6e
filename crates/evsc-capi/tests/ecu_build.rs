//! The ECU subset as the static library an ECU project links: built for the Cortex-M7
//! (`--target thumbv7em-none-eabihf --no-default-features --features ecu --release`), linked by
//! itself with the toolchain's `rust-lld` keeping only the `evsc_ecu_…` functions, which must
//! leave no symbol undefined (nothing needed from the project but memory and stack), and read:
//! the five functions there, f64 in hardware (no soft-float helper), its flash. Needs the Rust
//! target (`rustup target add thumbv7em-none-eabihf`; scripts/test installs it): without it the
//! test fails and says so. The build goes to its own folder under the target directory (the
//! first build takes about a minute); the linked ELF to a temporary file that is removed.

use object::{Object, ObjectSection, ObjectSymbol};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const TARGET: &str = "thumbv7em-none-eabihf";
/// The C functions of the ECU subset.
const FUNCTIONS: [&str; 5] = [
    "evsc_ecu_size_of_controller",
    "evsc_ecu_align_of_controller",
    "evsc_ecu_init",
    "evsc_ecu_step",
    "evsc_ecu_reset",
];

/// `cmd`'s stdout, stderr and success, killed after `timeout`.
fn run(cmd: &mut Command, timeout: Duration) -> (bool, String, String) {
    let tag = format!("{}-{:?}", std::process::id(), std::thread::current().id()).replace(['(', ')'], "");
    let (out_path, err_path) = (
        std::env::temp_dir().join(format!("evsc-capi-ecu-{tag}.out")),
        std::env::temp_dir().join(format!("evsc-capi-ecu-{tag}.err")),
    );
    cmd.stdin(Stdio::null())
        .stdout(std::fs::File::create(&out_path).unwrap())
        .stderr(std::fs::File::create(&err_path).unwrap());
    let mut child = cmd.spawn().unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e}"));
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > timeout {
            let _ = child.kill();
            let _ = child.wait();
            let _ = (std::fs::remove_file(&out_path), std::fs::remove_file(&err_path));
            panic!("{cmd:?} did not finish within {timeout:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let read = |p: &Path| std::fs::read_to_string(p).unwrap_or_default();
    let (out, err) = (read(&out_path), read(&err_path));
    let _ = (std::fs::remove_file(&out_path), std::fs::remove_file(&err_path));
    (status.success(), out, err)
}

fn rustc(args: &[&str]) -> String {
    let rustc = std::env::var_os("RUSTC").unwrap_or_else(|| "rustc".into());
    let (ok, out, err) = run(Command::new(rustc).args(args), Duration::from_secs(30));
    assert!(ok, "rustc {args:?}: {err}");
    out.trim().to_string()
}

/// The static library, built for the Cortex-M7.
fn build() -> PathBuf {
    let sysroot = rustc(&["--print", "sysroot"]);
    let lib = Path::new(&sysroot).join("lib/rustlib").join(TARGET);
    assert!(
        lib.is_dir(),
        "the Rust target {TARGET} is not installed ({} is missing): rustup target add {TARGET}",
        lib.display()
    );
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    // Beside this test's own build (…/target/debug/deps/this → …/target/evsc-capi-ecu).
    let exe = std::env::current_exe().unwrap();
    let target_dir = exe.ancestors().nth(3).unwrap().join("evsc-capi-ecu");
    let mut cargo = Command::new(env!("CARGO"));
    cargo
        .current_dir(&root)
        .args(["build", "-p", "evsc-capi", "--release", "--target", TARGET, "--no-default-features"])
        .args(["--features", "ecu", "--target-dir"])
        .arg(&target_dir);
    // The CPU comes from .cargo/config.toml (`target-cpu=cortex-m7`): flags from outside would
    // replace it.
    for v in ["RUSTFLAGS", "CARGO_ENCODED_RUSTFLAGS", "CARGO_BUILD_RUSTFLAGS", "CARGO_BUILD_TARGET"] {
        cargo.env_remove(v);
    }
    let (ok, _, err) = run(&mut cargo, Duration::from_secs(900));
    assert!(ok, "the ECU build failed:\n{err}");
    let a = target_dir.join(TARGET).join("release/libevsc_capi.a");
    assert!(a.is_file(), "the build left no {}", a.display());
    a
}

#[test]
fn the_cortex_m7_static_library_links_alone_and_does_f64_in_hardware() {
    let a = build();
    let host = rustc(&["-vV"]).lines().find_map(|l| l.strip_prefix("host: ").map(str::to_string)).unwrap();
    let lld = Path::new(&rustc(&["--print", "sysroot"])).join("lib/rustlib").join(host).join("bin/rust-lld");
    let elf = std::env::temp_dir().join(format!("evsc-capi-ecu-{}.elf", std::process::id()));
    let mut link = Command::new(&lld);
    link.args(["-flavor", "gnu", "--gc-sections", "-e", "evsc_ecu_step"]);
    for f in FUNCTIONS {
        link.args(["-u", f]);
    }
    link.arg("-o").arg(&elf).arg(&a);
    let (ok, _, err) = run(&mut link, Duration::from_secs(120));
    let bytes = std::fs::read(&elf);
    let _ = std::fs::remove_file(&elf);
    assert!(ok, "the static library does not link alone:\n{err}");
    let bytes = bytes.unwrap();
    let file = object::File::parse(&*bytes).unwrap();
    assert_eq!(file.architecture(), object::Architecture::Arm);
    let defined: Vec<&str> =
        file.symbols().filter(|s| s.is_definition()).filter_map(|s| s.name().ok()).collect();
    for f in FUNCTIONS {
        assert!(defined.contains(&f), "{f} is not in the library");
    }
    let soft: Vec<&&str> = defined.iter().filter(|n| evsc_embedded::SOFT_FLOAT_HELPERS.contains(n)).collect();
    assert!(soft.is_empty(), "f64 in software: {soft:?} (is target-cpu=cortex-m7 set?)");
    let flash: u64 = file
        .sections()
        .filter(|s| {
            matches!(
                s.kind(),
                object::SectionKind::Text
                    | object::SectionKind::ReadOnlyData
                    | object::SectionKind::ReadOnlyString
            )
        })
        .map(|s| s.size())
        .sum();
    eprintln!(
        "{}: links alone; {} bytes of flash for the ECU functions (text and read-only data); \
         controller A needs {} bytes of RAM (on this host)",
        a.display(),
        flash,
        evsc_capi::ecu::evsc_ecu_size_of_controller()
    );
    assert!(flash < 1 << 20, "{flash} bytes of flash");
}
