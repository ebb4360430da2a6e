//! `evsc export-fmu`: packs the FMI 2.0 (or, with `--fmi 3`, FMI 3.0) co-simulation FMU of the controller (or, with `--plant`,
//! of the plant) with the `evsc-fmu` shared library of each platform it carries: the one built
//! beside this executable for the platform evsc runs on, cross-built with cargo for the others
//! (`platform`), each checked before it is packed (`binary`).

pub mod binary;
pub mod platform;

use anyhow::{Context, Result};
use evsc_fmu::Kind;
use platform::Platform;
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// Export the plant (the simulated vehicle) instead of the controller.
    #[arg(long)]
    plant: bool,
    /// The FMI version: 2 (FMI 2.0, binaries/linux64, win64, aarch64-linux) or 3 (FMI 3.0,
    /// binaries/x86_64-linux, x86_64-windows, aarch64-linux). The same library serves both.
    #[arg(long, value_name = "VERSION", default_value_t = 2, value_parser = clap::value_parser!(u8).range(2..=3))]
    fmi: u8,
    /// The .fmu file to write [default: out/evsc_controller.fmu or out/evsc_plant.fmu].
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// The platforms the FMU carries a binary for, separated by commas: linux64 (x86-64 Linux),
    /// win64 (x86-64 Windows), aarch64 (64-bit ARM Linux, folder binaries/aarch64-linux). A
    /// platform other than the one evsc runs on is cross-built with cargo from evsc's source
    /// tree; one whose Rust target or linker is missing is refused, naming what to install.
    #[arg(long, value_name = "LIST", default_value = "linux64,win64,aarch64")]
    platforms: String,
    /// An evsc-fmu shared library to pack instead of building it; its platform is read from the
    /// file (ELF x86-64 or aarch64, PE DLL). May be given once per platform [default for the
    /// platform evsc runs on: EVSC_FMU_LIB, else the newer of the one next to this executable and
    /// the one in its deps/ folder].
    #[arg(long, value_name = "FILE")]
    lib: Vec<PathBuf>,
}

/// The library for the platform evsc runs on: `EVSC_FMU_LIB`, then the newer of the copies
/// beside the executable and in its deps/.
fn find_native_library(file: &str) -> Result<PathBuf> {
    if let Some(p) = std::env::var_os("EVSC_FMU_LIB") {
        let p = PathBuf::from(p);
        anyhow::ensure!(p.exists(), "EVSC_FMU_LIB={}: no such file", p.display());
        return Ok(p);
    }
    let exe = std::env::current_exe().context("cannot locate the evsc executable")?;
    let dir = exe.parent().unwrap_or(Path::new("."));
    // The newest of the two: `cargo build -p evsc-cli` refreshes only the one in deps/.
    let modified = |p: &PathBuf| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    let candidates = [dir.join(file), dir.join("deps").join(file)];
    candidates.into_iter().filter(|p| p.is_file()).max_by_key(modified).ok_or_else(|| {
        anyhow::anyhow!(
            "the FMU library {file} is not next to {} nor in its deps/ folder; build it with \
             `cargo build --release -p evsc-fmu` and run evsc from the same target folder, or pass --lib FILE",
            exe.display()
        )
    })
}

/// The largest library packed: the release build is about 12 MB, the debug build 20 MB.
const MAX_LIBRARY_BYTES: u64 = 512 << 20;

/// The FMI functions an importer looks up first: without them the FMU cannot even be instantiated.
pub const REQUIRED_SYMBOLS: [&str; 2] = ["fmi2Instantiate", "fmi2DoStep"];

/// The same for FMI 3.0 (`--fmi 3`): a library older than the FMI 3.0 layer lacks them.
pub const REQUIRED_SYMBOLS3: [&str; 2] = ["fmi3InstantiateCoSimulation", "fmi3DoStep"];

/// Reads the library and checks that it is an FMU shared library exporting the FMI functions
/// that needs nothing a machine of its platform lacks: its platform and bytes.
fn read_library(lib: &Path, fmi: u8) -> Result<(Platform, Vec<u8>)> {
    let meta = std::fs::metadata(lib).with_context(|| format!("cannot read {}", lib.display()))?;
    anyhow::ensure!(meta.is_file(), "{}: not a regular file", lib.display());
    anyhow::ensure!(
        meta.len() <= MAX_LIBRARY_BYTES,
        "{}: larger than {} MiB, not the evsc-fmu library",
        lib.display(),
        MAX_LIBRARY_BYTES >> 20
    );
    let bytes = std::fs::read(lib).with_context(|| format!("cannot read {}", lib.display()))?;
    let required: &[&str] = if fmi == 3 { &REQUIRED_SYMBOLS3 } else { &REQUIRED_SYMBOLS };
    let found = binary::check(&bytes, required).map_err(|why| {
        anyhow::anyhow!(
            "{} is not an FMU library: {why}; build it with `cargo build --release -p evsc-fmu`",
            lib.display()
        )
    })?;
    Ok((found.platform, bytes))
}

/// Where each platform's library comes from.
enum Source {
    /// Given (`--lib`, `EVSC_FMU_LIB`) or found beside the executable.
    File(PathBuf),
    /// Cross-built by cargo.
    Built(PathBuf),
}

pub fn run(a: Args) -> Result<()> {
    let kind = if a.plant { Kind::Plant } else { Kind::Controller };
    let id = kind.model_identifier();
    let platforms = platform::parse_list(&a.platforms)?;
    let out = a.out.unwrap_or_else(|| PathBuf::from(format!("out/{id}.fmu")));
    // Only a regular file is replaced: a FIFO or a device named as --out is left as it is.
    if let Ok(m) = std::fs::symlink_metadata(&out) {
        anyhow::ensure!(m.is_file(), "--out {}: exists and is not a regular file", out.display());
    }
    // Every --lib first, so that a wrong one is refused before minutes of building.
    let mut libs: Vec<(Platform, Source, Vec<u8>)> = Vec::new();
    for lib in &a.lib {
        anyhow::ensure!(lib.exists(), "--lib {}: no such file", lib.display());
        let (p, bytes) = read_library(lib, a.fmi)?;
        anyhow::ensure!(
            platforms.contains(&p),
            "--lib {} is the {} library, but --platforms {} leaves {} out",
            lib.display(),
            p.name(),
            a.platforms,
            p.name()
        );
        anyhow::ensure!(
            !libs.iter().any(|(q, ..)| *q == p),
            "--lib {}: a second {} library",
            lib.display(),
            p.name()
        );
        libs.push((p, Source::File(lib.clone()), bytes));
    }
    let native = Platform::native();
    if let Some(n) = native.filter(|n| platforms.contains(n) && !libs.iter().any(|(q, ..)| q == n)) {
        let lib = find_native_library(n.cargo_file())?;
        let (p, bytes) = read_library(&lib, a.fmi)?;
        anyhow::ensure!(p == n, "{} is the {} library, not the {} one", lib.display(), p.name(), n.name());
        libs.push((p, Source::File(lib), bytes));
    }
    let to_build: Vec<Platform> =
        platforms.iter().copied().filter(|p| !libs.iter().any(|(q, ..)| q == p)).collect();
    if !to_build.is_empty() {
        let tools = platform::check_tools(&to_build)?;
        for p in to_build {
            let lib = platform::cross_build(&tools, p)?;
            let (q, bytes) = read_library(&lib, a.fmi)?;
            anyhow::ensure!(q == p, "the {} build gave {}, a {} library", p.name(), lib.display(), q.name());
            libs.push((p, Source::Built(lib), bytes));
        }
    }
    libs.sort_by_key(|(p, ..)| *p);

    if let Some(d) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).with_context(|| format!("cannot create {}", d.display()))?;
    }
    let xml = if a.fmi == 3 {
        evsc_fmu::xml::model_description3(kind)
    } else {
        evsc_fmu::xml::model_description(kind)
    };
    let doc = evsc_fmu::doc::documentation_html(kind);
    let mut entries: Vec<(String, &[u8])> = vec![("modelDescription.xml".into(), xml.as_bytes())];
    for (p, _, bytes) in &libs {
        entries.push((format!("binaries/{}/{id}.{}", p.folder_for(a.fmi), p.extension()), bytes));
    }
    entries.push(("documentation/index.html".into(), doc.as_bytes()));
    // Written beside the target and renamed, so that a failed export leaves no broken archive.
    let tmp = out.with_extension("fmu.part");
    let write = || -> Result<()> {
        let f = std::fs::File::create(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
        let mut zip = zip::ZipWriter::new(std::io::BufWriter::new(f));
        let opts = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated)
            .unix_permissions(0o644);
        for (name, bytes) in &entries {
            zip.start_file(name.as_str(), opts)?;
            zip.write_all(bytes)?;
        }
        zip.finish()?.flush()?;
        Ok(())
    };
    if let Err(e) = write() {
        let _ = std::fs::remove_file(&tmp);
        return Err(e.context(format!("cannot write {}", out.display())));
    }
    std::fs::rename(&tmp, &out).with_context(|| format!("cannot write {}", out.display()))?;
    let size = std::fs::metadata(&out).map(|m| m.len()).unwrap_or(0);
    let n = |c| evsc_fmu::vars::table(kind).iter().filter(|v| v.causality == c).count();
    use evsc_fmu::vars::Causality::{Input, Output, Parameter};
    println!("Wrote {} ({:.1} MB)", out.display(), size as f64 / 1e6);
    if a.fmi == 3 {
        println!("  FMI 3.0 co-simulation, modelIdentifier {id}, instantiationToken {}", kind.guid());
    } else {
        println!("  FMI 2.0 co-simulation, modelIdentifier {id}, GUID {}", kind.guid());
    }
    println!("  {} inputs, {} outputs, {} parameters", n(Input), n(Output), n(Parameter));
    let folders: Vec<&str> = libs.iter().map(|(p, ..)| p.folder_for(a.fmi)).collect();
    println!("  platforms: {}", folders.join(", "));
    let cwd = std::env::current_dir().unwrap_or_default();
    for (p, source, _) in &libs {
        let shown = |f: &PathBuf| f.strip_prefix(&cwd).unwrap_or(f).display().to_string();
        let how = match source {
            Source::File(f) => format!("from {}", shown(f)),
            Source::Built(f) => format!("built for {}: {}", p.target(), shown(f)),
        };
        println!("  binaries/{}/{id}.{} {how}", p.folder_for(a.fmi), p.extension());
    }
    Ok(())
}
