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
        anyhow::ensure!(p.exists(), "--lib {}: no such file", p.display());
        return Ok(p.to_path_buf());
    }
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
const REQUIRED_SYMBOLS: [&str; 2] = ["fmi2Instantiate", "fmi2DoStep"];

/// Reads the library and checks that it is a shared library for this platform exporting the FMI
/// functions, so that a wrong `--lib` is refused rather than packed into an FMU that cannot load.
fn read_library(lib: &Path) -> Result<Vec<u8>> {
    let meta = std::fs::metadata(lib).with_context(|| format!("cannot read {}", lib.display()))?;
    anyhow::ensure!(meta.is_file(), "{}: not a regular file", lib.display());
    anyhow::ensure!(
        meta.len() <= MAX_LIBRARY_BYTES,
        "{}: larger than {} MiB, not the evsc-fmu library",
        lib.display(),
        MAX_LIBRARY_BYTES >> 20
    );
    let binary = std::fs::read(lib).with_context(|| format!("cannot read {}", lib.display()))?;
    check_library(&binary).map_err(|why| {
        anyhow::anyhow!(
            "{} is not an FMU library for this platform: {why}; build it with `cargo build --release -p evsc-fmu`",
            lib.display()
        )
    })?;
    Ok(binary)
}

/// Why `bytes` cannot be this platform's evsc-fmu library, if they cannot.
fn check_library(bytes: &[u8]) -> Result<(), String> {
    if cfg!(target_os = "linux") {
        elf::check(bytes, &REQUIRED_SYMBOLS)
    } else if cfg!(target_os = "macos") {
        // 64-bit Mach-O, little-endian.
        bytes.starts_with(&[0xcf, 0xfa, 0xed, 0xfe]).then_some(()).ok_or("not a 64-bit Mach-O file".into())
    } else {
        bytes.starts_with(b"MZ").then_some(()).ok_or("not a Windows DLL".into())
    }
}

/// Just enough of ELF (the System V gABI) to tell a 64-bit x86-64 shared object and its exports.
mod elf {
    const ET_DYN: u16 = 3;
    const EM_X86_64: u16 = 62;
    const SHT_DYNSYM: u32 = 11;
    const SHN_UNDEF: u16 = 0;

    fn u16_at(b: &[u8], at: usize) -> Option<u16> {
        Some(u16::from_le_bytes(b.get(at..at.checked_add(2)?)?.try_into().ok()?))
    }
    fn u32_at(b: &[u8], at: usize) -> Option<u32> {
        Some(u32::from_le_bytes(b.get(at..at.checked_add(4)?)?.try_into().ok()?))
    }
    fn u64_at(b: &[u8], at: usize) -> Option<usize> {
        usize::try_from(u64::from_le_bytes(b.get(at..at.checked_add(8)?)?.try_into().ok()?)).ok()
    }

    pub fn check(b: &[u8], required: &[&str]) -> Result<(), String> {
        if !b.starts_with(b"\x7fELF") {
            return Err("not an ELF file (no \\x7fELF magic)".into());
        }
        if b.len() < 64 {
            return Err("a truncated ELF header".into());
        }
        match (b[4], b[5]) {
            (2, 1) => {}
            (1, _) => return Err("a 32-bit ELF file; FMI's linux64 needs a 64-bit one".into()),
            _ => return Err("not a 64-bit little-endian ELF file".into()),
        }
        let (e_type, machine) = (u16_at(b, 16).unwrap_or(0), u16_at(b, 18).unwrap_or(0));
        if e_type != ET_DYN {
            let what = match e_type {
                1 => "a relocatable object (.o)",
                2 => "an executable",
                4 => "a core dump",
                _ => "an ELF file of unknown type",
            };
            return Err(format!("{what}, not a shared library"));
        }
        if machine != EM_X86_64 {
            return Err(format!("built for ELF machine {machine}, not x86-64"));
        }
        let exported = dynamic_symbols(b).ok_or("its section headers or dynamic symbol table are damaged")?;
        match required.iter().find(|s| !exported.contains(&s.as_bytes())) {
            // A position-independent executable is ET_DYN too: only the exports tell it apart.
            Some(missing) => Err(format!("it does not export {missing}")),
            None => Ok(()),
        }
    }

    /// The names of the symbols the dynamic symbol table defines.
    fn dynamic_symbols(b: &[u8]) -> Option<Vec<&[u8]>> {
        let (shoff, shentsize, shnum) =
            (u64_at(b, 0x28)?, u16_at(b, 0x3a)? as usize, u16_at(b, 0x3c)? as usize);
        if shentsize < 64 {
            return None;
        }
        let section = |i: usize| -> Option<(u32, usize, usize, u32, usize)> {
            let at = shoff.checked_add(i.checked_mul(shentsize)?)?;
            // sh_type, sh_offset, sh_size, sh_link, sh_entsize
            Some((
                u32_at(b, at + 4)?,
                u64_at(b, at + 0x18)?,
                u64_at(b, at + 0x20)?,
                u32_at(b, at + 0x28)?,
                u64_at(b, at + 0x38)?,
            ))
        };
        let mut names = Vec::new();
        if shnum == 0 {
            // Section headers stripped (sstrip): fall back on finding the names in the bytes.
            let defines = |s: &[u8]| b.windows(s.len() + 1).any(|w| w[..s.len()] == *s && w[s.len()] == 0);
            return Some(
                super::REQUIRED_SYMBOLS.iter().map(|s| s.as_bytes()).filter(|s| defines(s)).collect(),
            );
        }
        for i in 0..shnum {
            let (kind, offset, size, link, entsize) = section(i)?;
            if kind != SHT_DYNSYM {
                continue;
            }
            let (_, str_off, str_size, _, _) = section(link as usize)?;
            let strtab = b.get(str_off..str_off.checked_add(str_size)?)?;
            let symtab = b.get(offset..offset.checked_add(size)?)?;
            if entsize < 24 {
                return None;
            }
            for sym in symtab.chunks_exact(entsize) {
                let (name, shndx) = (u32_at(sym, 0)? as usize, u16_at(sym, 6)?);
                if shndx == SHN_UNDEF {
                    continue;
                }
                let tail = strtab.get(name..)?;
                names.push(&tail[..tail.iter().position(|&c| c == 0)?]);
            }
        }
        Some(names)
    }
}

pub fn run(a: Args) -> Result<()> {
    let kind = if a.plant { Kind::Plant } else { Kind::Controller };
    let id = kind.model_identifier();
    let (folder, file, ext) = platform()?;
    let lib = find_library(a.lib.as_deref(), file)?;
    let binary = read_library(&lib)?;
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
    // Only a regular file is replaced: a FIFO or a device named as --out is left as it is.
    if let Ok(m) = std::fs::symlink_metadata(&out) {
        anyhow::ensure!(m.is_file(), "--out {}: exists and is not a regular file", out.display());
    }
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
