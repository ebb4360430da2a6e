//! Just enough of ELF (the System V gABI) and of PE/COFF (Microsoft's PE format) to tell which
//! FMU platform a shared library is for, the functions it exports and the libraries it needs, so
//! that a wrong library is refused rather than packed into an FMU that cannot load.

use super::platform::Platform;

/// What a shared library is, read from its headers.
#[derive(Debug, Clone)]
pub struct Library {
    pub platform: Platform,
    /// The names it exports (ELF: defined dynamic symbols; PE: the export table).
    pub exports: Vec<String>,
    /// The libraries it loads (ELF: DT_NEEDED; PE: the import table's DLL names).
    pub needed: Vec<String>,
    /// ELF: its DT_RPATH and DT_RUNPATH entries (none for PE).
    pub search_path: Vec<String>,
}

impl Library {
    /// One line: the format, then what it needs.
    pub fn describe(&self) -> String {
        format!("{}, needs {}", self.platform.format(), self.needed.join(", "))
    }
}

/// The libraries an ELF library may need: glibc's and libgcc's, on every Linux system with
/// glibc (what Rust's standard library links).
const LINUX_SYSTEM_LIBRARIES: [&str; 8] = [
    "libc.so.6",
    "libm.so.6",
    "libgcc_s.so.1",
    "libpthread.so.0",
    "libdl.so.2",
    "librt.so.1",
    "libutil.so.1",
    "ld-linux-x86-64.so.2",
];

/// Reads `b`'s headers: which platform it is for, its exports and what it needs.
pub fn inspect(b: &[u8]) -> Result<Library, String> {
    if b.starts_with(b"\x7fELF") {
        elf::inspect(b)
    } else if b.starts_with(b"MZ") {
        pe::inspect(b)
    } else {
        Err("not an ELF file (no \\x7fELF magic) nor a Windows DLL (no MZ magic)".into())
    }
}

/// Why `b` cannot be an evsc-fmu library (exporting `required`) that works when copied alone to
/// another machine of its platform, if it cannot.
pub fn check(b: &[u8], required: &[&str]) -> Result<Library, String> {
    let lib = inspect(b)?;
    if let Some(missing) = required.iter().find(|s| !lib.exports.iter().any(|e| e == *s)) {
        // A position-independent executable is ET_DYN too: only the exports tell it apart.
        return Err(format!("it does not export {missing}"));
    }
    match lib.platform {
        Platform::Win64 => {
            // mingw's runtime DLLs (libgcc_s_seh-1.dll, libwinpthread-1.dll, libstdc++-6.dll)
            // are on no Windows machine: they must be linked in statically.
            let foreign: Vec<&str> = lib
                .needed
                .iter()
                .map(String::as_str)
                .filter(|n| n.to_ascii_lowercase().starts_with("lib"))
                .collect();
            if !foreign.is_empty() {
                return Err(format!(
                    "it needs {}, which Windows does not have: link the mingw runtime statically (-static-libgcc, -static)",
                    foreign.join(", ")
                ));
            }
        }
        Platform::Linux64 | Platform::Aarch64Linux => {
            let system = |n: &str| LINUX_SYSTEM_LIBRARIES.contains(&n) || n.starts_with("ld-linux-");
            if let Some(n) = lib.needed.iter().find(|n| !system(n)) {
                return Err(format!("it needs {n}, which is not part of every Linux system with glibc"));
            }
            if let Some(p) = lib.search_path.iter().find(|p| !p.starts_with("$ORIGIN")) {
                return Err(format!(
                    "its library search path {p} points outside the FMU (only $ORIGIN is allowed)"
                ));
            }
        }
    }
    Ok(lib)
}

fn u16_at(b: &[u8], at: usize) -> Option<u16> {
    Some(u16::from_le_bytes(b.get(at..at.checked_add(2)?)?.try_into().ok()?))
}
fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(b.get(at..at.checked_add(4)?)?.try_into().ok()?))
}
fn u64_at(b: &[u8], at: usize) -> Option<usize> {
    usize::try_from(u64::from_le_bytes(b.get(at..at.checked_add(8)?)?.try_into().ok()?)).ok()
}
/// The NUL-terminated string at `at`.
fn c_str(b: &[u8], at: usize) -> Option<String> {
    let tail = b.get(at..)?;
    Some(String::from_utf8_lossy(&tail[..tail.iter().position(|&c| c == 0)?]).into_owned())
}

mod elf {
    use super::*;

    const ET_DYN: u16 = 3;
    const EM_X86_64: u16 = 62;
    const EM_AARCH64: u16 = 183;
    const SHT_DYNAMIC: u32 = 6;
    const SHT_DYNSYM: u32 = 11;
    const SHN_UNDEF: u16 = 0;
    const DT_NEEDED: u64 = 1;
    const DT_RPATH: u64 = 15;
    const DT_RUNPATH: u64 = 29;

    pub fn inspect(b: &[u8]) -> Result<Library, String> {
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
        let platform = match machine {
            EM_X86_64 => Platform::Linux64,
            EM_AARCH64 => Platform::Aarch64Linux,
            m => return Err(format!("built for ELF machine {m}, neither x86-64 nor aarch64")),
        };
        let damaged = || "its section headers or dynamic symbol table are damaged".to_string();
        let (exports, needed, search_path) = tables(b).ok_or_else(damaged)?;
        Ok(Library { platform, exports, needed, search_path })
    }

    type Tables = (Vec<String>, Vec<String>, Vec<String>);

    /// The defined dynamic symbols, DT_NEEDED, and DT_RPATH/DT_RUNPATH entries.
    fn tables(b: &[u8]) -> Option<Tables> {
        let (shoff, shentsize, shnum) =
            (u64_at(b, 0x28)?, u16_at(b, 0x3a)? as usize, u16_at(b, 0x3c)? as usize);
        let mut exports = Vec::new();
        let (mut needed, mut search_path) = (Vec::new(), Vec::new());
        if shnum == 0 {
            // Section headers stripped (sstrip): fall back on finding the FMI names in the bytes.
            let defines = |s: &[u8]| b.windows(s.len() + 1).any(|w| w[..s.len()] == *s && w[s.len()] == 0);
            let names = super::super::REQUIRED_SYMBOLS.iter().filter(|s| defines(s.as_bytes()));
            return Some((names.map(|s| s.to_string()).collect(), needed, search_path));
        }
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
        for i in 0..shnum {
            let (kind, offset, size, link, entsize) = section(i)?;
            if kind != SHT_DYNSYM && kind != SHT_DYNAMIC {
                continue;
            }
            let (_, str_off, str_size, _, _) = section(link as usize)?;
            let strtab = b.get(str_off..str_off.checked_add(str_size)?)?;
            let table = b.get(offset..offset.checked_add(size)?)?;
            if kind == SHT_DYNSYM {
                if entsize < 24 {
                    return None;
                }
                for sym in table.chunks_exact(entsize) {
                    let (name, shndx) = (u32_at(sym, 0)? as usize, u16_at(sym, 6)?);
                    if shndx != SHN_UNDEF {
                        exports.push(c_str(strtab, name)?);
                    }
                }
            } else {
                if entsize < 16 {
                    return None;
                }
                for entry in table.chunks_exact(entsize) {
                    let (tag, val) = (u64_at(entry, 0)? as u64, u64_at(entry, 8)?);
                    match tag {
                        DT_NEEDED => needed.push(c_str(strtab, val)?),
                        DT_RPATH | DT_RUNPATH => {
                            search_path.extend(c_str(strtab, val)?.split(':').map(str::to_string))
                        }
                        _ => {}
                    }
                }
            }
        }
        Some((exports, needed, search_path))
    }
}

mod pe {
    use super::*;

    const IMAGE_FILE_MACHINE_AMD64: u16 = 0x8664;
    const IMAGE_FILE_DLL: u16 = 0x2000;
    const PE32_PLUS: u16 = 0x20b;

    pub fn inspect(b: &[u8]) -> Result<Library, String> {
        let damaged = || "its PE headers, export or import table are damaged".to_string();
        let pe = u32_at(b, 0x3c).ok_or("a truncated DOS header")? as usize;
        if b.get(pe..pe + 4) != Some(b"PE\0\0".as_slice()) {
            return Err("an MS-DOS executable, not a Windows DLL (no PE signature)".into());
        }
        let coff = pe + 4;
        let machine = u16_at(b, coff).ok_or_else(damaged)?;
        let sections = u16_at(b, coff + 2).ok_or_else(damaged)? as usize;
        let optional_size = u16_at(b, coff + 16).ok_or_else(damaged)? as usize;
        let characteristics = u16_at(b, coff + 18).ok_or_else(damaged)?;
        let opt = coff + 20;
        let magic = u16_at(b, opt).ok_or_else(damaged)?;
        if magic != PE32_PLUS {
            return Err("a 32-bit PE file; FMI's win64 needs a 64-bit one".into());
        }
        if machine != IMAGE_FILE_MACHINE_AMD64 {
            return Err(format!("built for PE machine {machine:#06x}, not x86-64"));
        }
        if characteristics & IMAGE_FILE_DLL == 0 {
            return Err("a Windows executable, not a DLL".into());
        }
        let table = opt + optional_size;
        let section = |i: usize| -> Option<(usize, usize, usize, usize)> {
            let at = table + i * 40;
            // VirtualSize, VirtualAddress, SizeOfRawData, PointerToRawData
            Some((
                u32_at(b, at + 8)? as usize,
                u32_at(b, at + 12)? as usize,
                u32_at(b, at + 16)? as usize,
                u32_at(b, at + 20)? as usize,
            ))
        };
        let offset = |rva: usize| -> Option<usize> {
            (0..sections).filter_map(section).find_map(|(vsize, va, raw_size, raw)| {
                (va <= rva && rva < va + vsize.max(raw_size)).then(|| rva - va + raw)
            })
        };
        let directory = |i: usize| -> Option<(usize, usize)> {
            let count = u32_at(b, opt + 108)? as usize;
            (i < count).then_some(())?;
            Some((u32_at(b, opt + 112 + 8 * i)? as usize, u32_at(b, opt + 116 + 8 * i)? as usize))
        };
        let name_at = |rva: usize| offset(rva).and_then(|o| c_str(b, o));
        let mut exports = Vec::new();
        if let Some((rva, _)) = directory(0).filter(|&(rva, size)| rva != 0 && size != 0) {
            let dir = offset(rva).ok_or_else(damaged)?;
            let count = u32_at(b, dir + 24).ok_or_else(damaged)? as usize;
            let names = offset(u32_at(b, dir + 32).ok_or_else(damaged)? as usize).ok_or_else(damaged)?;
            for i in 0..count {
                let rva = u32_at(b, names + 4 * i).ok_or_else(damaged)? as usize;
                exports.push(name_at(rva).ok_or_else(damaged)?);
            }
        }
        let mut needed = Vec::new();
        if let Some((rva, _)) = directory(1).filter(|&(rva, size)| rva != 0 && size != 0) {
            let mut at = offset(rva).ok_or_else(damaged)?;
            loop {
                let name = u32_at(b, at + 12).ok_or_else(damaged)? as usize;
                if name == 0 {
                    break;
                }
                needed.push(name_at(name).ok_or_else(damaged)?);
                at += 20;
            }
        }
        Ok(Library { platform: Platform::Win64, exports, needed, search_path: Vec::new() })
    }
}
