//! The platforms an FMU carries a binary for, their folder names, and the cross builds of the
//! evsc-fmu library for the platforms other than the one evsc runs on.

use anyhow::{anyhow, bail, Context, Result};
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// A platform of an FMU binary.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Platform {
    /// 64-bit x86 Linux.
    Linux64,
    /// 64-bit x86 Windows.
    Win64,
    /// 64-bit ARM Linux.
    Aarch64Linux,
}

impl Platform {
    pub const ALL: [Platform; 3] = [Platform::Linux64, Platform::Win64, Platform::Aarch64Linux];

    /// Its name for `--platforms`.
    pub fn name(self) -> &'static str {
        match self {
            Platform::Linux64 => "linux64",
            Platform::Win64 => "win64",
            Platform::Aarch64Linux => "aarch64",
        }
    }

    /// The name of its folder under `binaries/`. FMI 2.0 standardizes `linux64` and `win64`; it
    /// has no name for 64-bit ARM Linux, where FMI 3.0 and FMPy's platform tuple say
    /// `aarch64-linux` (docs/fmu.md).
    pub fn folder(self) -> &'static str {
        match self {
            Platform::Linux64 => "linux64",
            Platform::Win64 => "win64",
            Platform::Aarch64Linux => "aarch64-linux",
        }
    }

    /// Its folder under `binaries/` in an FMI 3.0 FMU: the platform tuple `<arch>-<sys>`.
    pub fn folder3(self) -> &'static str {
        match self {
            Platform::Linux64 => "x86_64-linux",
            Platform::Win64 => "x86_64-windows",
            Platform::Aarch64Linux => "aarch64-linux",
        }
    }

    /// The folder for FMI version `fmi` (2 or 3).
    pub fn folder_for(self, fmi: u8) -> &'static str {
        if fmi == 3 {
            self.folder3()
        } else {
            self.folder()
        }
    }

    /// The platform of a `binaries/` folder name (FMI 2.0 or 3.0).
    pub fn from_folder(folder: &str) -> Option<Platform> {
        Platform::ALL.into_iter().find(|p| p.folder() == folder || p.folder3() == folder)
    }

    /// The shared library's extension.
    pub fn extension(self) -> &'static str {
        match self {
            Platform::Win64 => "dll",
            Platform::Linux64 | Platform::Aarch64Linux => "so",
        }
    }

    /// What its binaries are.
    pub fn format(self) -> &'static str {
        match self {
            Platform::Linux64 => "ELF 64-bit x86-64 shared library",
            Platform::Win64 => "PE32+ x86-64 Windows DLL",
            Platform::Aarch64Linux => "ELF 64-bit aarch64 shared library",
        }
    }

    /// The Rust target that builds it.
    pub fn target(self) -> &'static str {
        match self {
            Platform::Linux64 => "x86_64-unknown-linux-gnu",
            Platform::Win64 => "x86_64-pc-windows-gnu",
            Platform::Aarch64Linux => "aarch64-unknown-linux-gnu",
        }
    }

    /// The file name cargo gives the evsc-fmu library on it.
    pub fn cargo_file(self) -> &'static str {
        match self {
            Platform::Win64 => "evsc_fmu.dll",
            Platform::Linux64 | Platform::Aarch64Linux => "libevsc_fmu.so",
        }
    }

    /// The linker of a cross build from Debian on x86-64, and the Debian packages it needs.
    fn linker(self) -> (&'static str, &'static str) {
        match self {
            Platform::Linux64 => ("x86_64-linux-gnu-gcc", "gcc-x86-64-linux-gnu"),
            Platform::Win64 => ("x86_64-w64-mingw32-gcc", "gcc-mingw-w64-x86-64"),
            Platform::Aarch64Linux => {
                ("aarch64-linux-gnu-gcc", "gcc-aarch64-linux-gnu libc6-dev-arm64-cross")
            }
        }
    }

    /// A C runtime file the linker must find (mingw's DLL start-up code, glibc's crti.o).
    fn crt_file(self) -> &'static str {
        match self {
            Platform::Win64 => "dllcrt2.o",
            Platform::Linux64 | Platform::Aarch64Linux => "crti.o",
        }
    }

    /// cargo's environment variable naming the linker of its target.
    fn linker_env(self) -> String {
        format!("CARGO_TARGET_{}_LINKER", self.target().to_uppercase().replace('-', "_"))
    }

    /// The platform evsc itself runs on, whose library cargo built beside the executable.
    pub fn native() -> Option<Platform> {
        if cfg!(all(target_os = "linux", target_arch = "x86_64")) {
            Some(Platform::Linux64)
        } else if cfg!(all(target_os = "windows", target_arch = "x86_64")) {
            Some(Platform::Win64)
        } else if cfg!(all(target_os = "linux", target_arch = "aarch64")) {
            Some(Platform::Aarch64Linux)
        } else {
            None
        }
    }
}

/// `--platforms`: names separated by commas.
pub fn parse_list(s: &str) -> Result<Vec<Platform>> {
    let mut out = Vec::new();
    for name in s.split(',').map(str::trim) {
        let p =
            Platform::ALL.into_iter().find(|p| p.name() == name || p.folder() == name).ok_or_else(|| {
                let names: Vec<&str> = Platform::ALL.iter().map(|p| p.name()).collect();
                anyhow!("--platforms: unknown platform {name:?}; the platforms are {}", names.join(", "))
            })?;
        if !out.contains(&p) {
            out.push(p);
        }
    }
    out.sort();
    Ok(out)
}

/// What a cross build runs: cargo, in evsc's source tree, with each platform's linker.
pub struct CrossTools {
    cargo: OsString,
    workspace: PathBuf,
    linkers: Vec<(Platform, String, OsString)>,
}

fn runs(cmd: &mut Command) -> Option<String> {
    let o = cmd.stdin(Stdio::null()).stderr(Stdio::null()).output().ok()?;
    o.status.success().then(|| String::from_utf8_lossy(&o.stdout).trim().to_string())
}

/// Checks that every tool the cross builds of `platforms` need is installed: one error naming
/// each missing one and the command that installs it, before anything is built.
pub fn check_tools(platforms: &[Platform]) -> Result<CrossTools> {
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let rustc = std::env::var_os("RUSTC").unwrap_or_else(|| "rustc".into());
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mut missing = Vec::new();
    let names: Vec<&str> = platforms.iter().map(|p| p.name()).collect();
    let names = names.join(", ");
    if !workspace.join("crates/evsc-fmu/Cargo.toml").is_file() {
        bail!(
            "the {names} libraries are built from evsc's source tree, which is not at {} (where this \
             evsc was built); build them there with `cargo build --release -p evsc-fmu --target …` and \
             pass each with --lib FILE, or choose --platforms {}",
            workspace.display(),
            Platform::native().map_or("…", Platform::name)
        );
    }
    let workspace = workspace.canonicalize().unwrap_or(workspace);
    if runs(Command::new(&cargo).arg("-V")).is_none() {
        missing.push(format!("cargo ({}) does not run: install Rust with rustup", cargo.to_string_lossy()));
    }
    let sysroot = runs(Command::new(&rustc).args(["--print", "sysroot"]));
    let mut linkers = Vec::new();
    for &p in platforms {
        let target = p.target();
        let installed = sysroot
            .as_ref()
            .is_some_and(|s| Path::new(s).join("lib/rustlib").join(target).join("lib").is_dir());
        if !installed {
            missing.push(format!(
                "{}: the Rust target {target} is not installed; install it: rustup target add {target}",
                p.name()
            ));
        }
        // A linker the caller chose for cargo is used (and checked); otherwise Debian's.
        let (default, package) = p.linker();
        let env = p.linker_env();
        let linker = std::env::var_os(&env).unwrap_or_else(|| default.into());
        let shown = linker.to_string_lossy().into_owned();
        let crt = runs(Command::new(&linker).arg(format!("-print-file-name={}", p.crt_file())));
        match crt {
            None => missing.push(format!(
                "{}: the linker {shown} is not installed; install it: apt-get install {package}",
                p.name()
            )),
            // gcc prints the bare name when it does not find the file.
            Some(f) if !Path::new(&f).is_absolute() => missing.push(format!(
                "{}: the linker {shown} finds no C runtime ({}); install it: apt-get install {package}",
                p.name(),
                p.crt_file()
            )),
            Some(_) => {}
        }
        linkers.push((p, env, linker));
    }
    if !missing.is_empty() {
        bail!("cannot build the FMU library for {}:\n  {}", names, missing.join("\n  "));
    }
    Ok(CrossTools { cargo, workspace, linkers })
}

/// `cargo build --release -p evsc-fmu --lib --target …` for `p` in evsc's source tree (cargo's
/// own target folder: CARGO_TARGET_DIR, else `target/`), the linker given to that cargo alone;
/// the library's path.
pub fn cross_build(tools: &CrossTools, p: Platform) -> Result<PathBuf> {
    let (_, env, linker) =
        tools.linkers.iter().find(|(q, ..)| *q == p).context("the platform's tools were not checked")?;
    let mut cmd = Command::new(&tools.cargo);
    cmd.current_dir(&tools.workspace)
        .args(["build", "--release", "--locked", "-p", "evsc-fmu", "--lib", "--target", p.target()])
        .args(["--message-format", "json-render-diagnostics"])
        .env(env, linker)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit());
    // Flags meant for the host's build would change (or break) the cross build.
    for v in ["RUSTFLAGS", "CARGO_ENCODED_RUSTFLAGS", "CARGO_BUILD_RUSTFLAGS", "CARGO_BUILD_TARGET"] {
        cmd.env_remove(v);
    }
    eprintln!(
        "evsc export-fmu: building the {} library (cargo build --release -p evsc-fmu --target {})",
        p.name(),
        p.target()
    );
    let o = cmd.output().with_context(|| format!("running {}", tools.cargo.to_string_lossy()))?;
    if !o.status.success() {
        bail!(
            "cargo build of the {} library ({}) failed ({}); its messages are above",
            p.name(),
            p.target(),
            o.status
        );
    }
    // cargo names what it built in its JSON messages: the cdylib among them.
    let stdout = String::from_utf8_lossy(&o.stdout);
    let built = stdout
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|m| m["reason"] == "compiler-artifact" && m["target"]["name"] == "evsc_fmu")
        .flat_map(|m| m["filenames"].as_array().cloned().unwrap_or_default())
        .filter_map(|f| f.as_str().map(PathBuf::from))
        .find(|f| f.file_name().is_some_and(|n| n == p.cargo_file()));
    built.ok_or_else(|| anyhow!("cargo build of the {} library named no {}", p.name(), p.cargo_file()))
}
