//! `evsc export-fmu`: packs the FMI 2.0 co-simulation FMU of the controller (or, with `--plant`,
//! of the plant) from the `evsc-fmu` shared library built beside this executable.

use anyhow::{Context, Result};
use evsc_fmu::Kind;
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// Export the plant (the simulated vehicle) instead of the controller.
    #[arg(long)]
    plant: bool,
    /// The .fmu file to write [default: out/evsc_controller.fmu or out/evsc_plant.fmu].
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// The evsc-fmu shared library to pack [default: EVSC_FMU_LIB, else the newer of the one next
    /// to this executable and the one in its deps/ folder].
    #[arg(long, value_name = "FILE")]
    lib: Option<PathBuf>,
}

/// FMI's platform folder and the library's file name on this platform.
fn platform() -> Result<(&'static str, &'static str, &'static str)> {
    // (binaries/<platform>, file name cargo gives the library, extension in the FMU)
    if cfg!(all(target_os = "linux", target_arch = "x86_64")) {
        Ok(("linux64", "libevsc_fmu.so", "so"))
    } else if cfg!(all(target_os = "macos", target_arch = "x86_64")) {
        Ok(("darwin64", "libevsc_fmu.dylib", "dylib"))
    } else if cfg!(all(target_os = "windows", target_arch = "x86_64")) {
        Ok(("win64", "evsc_fmu.dll", "dll"))
    } else {
        anyhow::bail!(
            "FMI 2.0 names no binaries folder for this platform; export on x86_64 Linux, macOS or Windows"
        )
    }
}

/// The shared library: `--lib`, then `EVSC_FMU_LIB`, then the newer of the copies beside the
/// executable and in its deps/.
fn find_library(lib: Option<&Path>, file: &str) -> Result<PathBuf> {
    if let Some(p) = lib {
        anyhow::ensure!(p.is_file(), "--lib {}: no such file", p.display());
        return Ok(p.to_path_buf());
    }
    if let Some(p) = std::env::var_os("EVSC_FMU_LIB") {
        let p = PathBuf::from(p);
        anyhow::ensure!(p.is_file(), "EVSC_FMU_LIB={}: no such file", p.display());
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

pub fn run(a: Args) -> Result<()> {
    let kind = if a.plant { Kind::Plant } else { Kind::Controller };
    let id = kind.model_identifier();
    let (folder, file, ext) = platform()?;
    let lib = find_library(a.lib.as_deref(), file)?;
    let binary = std::fs::read(&lib).with_context(|| format!("cannot read {}", lib.display()))?;
    let out = a.out.unwrap_or_else(|| PathBuf::from(format!("out/{id}.fmu")));
    if let Some(d) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).with_context(|| format!("cannot create {}", d.display()))?;
    }
    let xml = evsc_fmu::xml::model_description(kind);
    let doc = evsc_fmu::doc::documentation_html(kind);
    let entries: [(String, &[u8]); 3] = [
        ("modelDescription.xml".into(), xml.as_bytes()),
        (format!("binaries/{folder}/{id}.{ext}"), &binary),
        ("documentation/index.html".into(), doc.as_bytes()),
    ];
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
    println!("  FMI 2.0 co-simulation, modelIdentifier {id}, GUID {}", kind.guid());
    println!("  {} inputs, {} outputs, {} parameters", n(Input), n(Output), n(Parameter));
    let cwd = std::env::current_dir().unwrap_or_default();
    let shown = lib.strip_prefix(&cwd).unwrap_or(&lib);
    println!("  binaries/{folder}/{id}.{ext} from {}", shown.display());
    Ok(())
}
