//! The firmware's ELF: section sizes, the recording's size, code by crate, and the check for
//! f64 soft-float helpers.

use anyhow::{bail, Context as _, Result};
use std::path::Path;

/// Soft-float helpers of f64 arithmetic: none may be in the ELF (the FPU does f64 in hardware).
pub const SOFT_FLOAT_HELPERS: [&str; 13] = [
    "__aeabi_dadd",
    "__aeabi_dsub",
    "__aeabi_drsub",
    "__aeabi_dmul",
    "__aeabi_ddiv",
    "__adddf3",
    "__subdf3",
    "__muldf3",
    "__divdf3",
    "__aeabi_f2d",
    "__aeabi_d2f",
    "__extendsfdf2",
    "__truncdfsf2",
];
/// Soft-float helpers of f32 arithmetic: none may be in an f32 build's ELF on an FPU with single
/// precision (the conversions to and from f64 are [`SOFT_FLOAT_HELPERS`]').
pub const SOFT_FLOAT_F32_HELPERS: [&str; 10] = [
    "__aeabi_fadd",
    "__aeabi_fsub",
    "__aeabi_frsub",
    "__aeabi_fmul",
    "__aeabi_fdiv",
    "__addsf3",
    "__subsf3",
    "__mulsf3",
    "__divsf3",
    "__aeabi_fcmpeq",
];
/// The name of the recording's symbol in the firmware.
pub const RECORDING_SYMBOL: &str = "EVSC_RECORDING";

/// Sizes of the firmware's ELF [bytes].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ElfSizes {
    pub vector_table: u64,
    pub text: u64,
    pub rodata: u64,
    pub data: u64,
    pub bss: u64,
    pub uninit: u64,
    /// The embedded recording (part of `.rodata`).
    pub recording: u64,
    /// f64 soft-float helpers found among the symbols (must be none).
    pub soft_float: Vec<String>,
    /// f32 soft-float helpers found among the symbols.
    pub soft_float_f32: Vec<String>,
    /// Code and read-only data by where it comes from: (what, bytes), largest first.
    pub by_origin: Vec<(&'static str, u64)>,
}

impl ElfSizes {
    /// Flash: everything the image stores (vector table, code, read-only data, `.data`'s initial
    /// values).
    pub fn flash(&self) -> u64 {
        self.vector_table + self.text + self.rodata + self.data
    }
    /// Flash without the embedded recording: the controller with the firmware's harness.
    pub fn flash_controller(&self) -> u64 {
        self.flash() - self.recording
    }
    /// Statically allocated RAM.
    pub fn static_ram(&self) -> u64 {
        self.data + self.bss + self.uninit
    }
}

/// Where a symbol's code comes from, by the crate named first in its (mangled) name.
fn origin(name: &str) -> &'static str {
    const CRATES: [(&str, &str); 10] = [
        ("evsc_core", "evsc-core (with the nalgebra and libm code inlined into it)"),
        ("nalgebra", "nalgebra"),
        ("libm", "libm"),
        ("evsc_firmware", "the firmware's main and set-up (with what LTO inlined into them)"),
        ("cortex_m_semihosting", "semihosting, panic handler, start-up"),
        ("panic_semihosting", "semihosting, panic handler, start-up"),
        ("cortex_m_rt", "semihosting, panic handler, start-up"),
        ("cortex_m", "semihosting, panic handler, start-up"),
        ("compiler_builtins", "compiler-builtins (memcpy, integer and f64→int conversions)"),
        ("core", "core (formatting, panics)"),
    ];
    let b = name.as_bytes();
    let mut best: Option<(usize, &'static str)> = None;
    for (krate, what) in CRATES {
        let mut from = 0;
        while let Some(i) = name[from..].find(krate).map(|i| i + from) {
            let before_ok = i == 0 || !(b[i - 1].is_ascii_alphabetic() || b[i - 1] == b'_');
            let after = i + krate.len();
            let after_ok = after >= b.len() || !(b[after].is_ascii_alphabetic() || b[after] == b'_');
            if before_ok && after_ok {
                if best.is_none_or(|(j, _)| i < j) {
                    best = Some((i, what));
                }
                break;
            }
            from = i + 1;
        }
    }
    match best {
        Some((_, w)) => w,
        None if name.starts_with("__aeabi") || name.starts_with("__") => {
            "compiler-builtins (memcpy, integer and f64→int conversions)"
        }
        None => "semihosting, panic handler, start-up",
    }
}

/// Reads the firmware's section sizes, the recording's size and the soft-float helpers.
pub fn elf_sizes(elf: &Path) -> Result<ElfSizes> {
    use object::{Object, ObjectSection, ObjectSymbol, SectionKind};
    let data = std::fs::read(elf).with_context(|| format!("reading {}", elf.display()))?;
    let file = object::File::parse(&*data).context("parsing the firmware's ELF")?;
    let mut s = ElfSizes::default();
    for sec in file.sections() {
        let size = sec.size();
        match sec.name().unwrap_or("") {
            ".vector_table" => s.vector_table = size,
            ".text" => s.text = size,
            ".rodata" => s.rodata = size,
            ".data" => s.data = size,
            ".bss" => s.bss = size,
            ".uninit" => s.uninit = size,
            _ => {}
        }
    }
    let mut by: std::collections::BTreeMap<&'static str, u64> = Default::default();
    for sym in file.symbols() {
        let name = sym.name().unwrap_or("");
        if name == RECORDING_SYMBOL {
            s.recording = sym.size();
        }
        if SOFT_FLOAT_HELPERS.contains(&name) {
            s.soft_float.push(name.to_string());
        }
        if SOFT_FLOAT_F32_HELPERS.contains(&name) {
            s.soft_float_f32.push(name.to_string());
        }
        let Some(idx) = sym.section_index() else { continue };
        let Ok(sec) = file.section_by_index(idx) else { continue };
        let flash =
            matches!(sec.kind(), SectionKind::Text | SectionKind::ReadOnlyData | SectionKind::ReadOnlyString);
        if flash && sym.size() > 0 && name != RECORDING_SYMBOL {
            *by.entry(origin(name)).or_default() += sym.size();
        }
    }
    if s.recording == 0 {
        bail!("the firmware has no symbol {RECORDING_SYMBOL}");
    }
    s.soft_float.sort();
    s.soft_float.dedup();
    s.soft_float_f32.sort();
    s.soft_float_f32.dedup();
    let mut by: Vec<(&'static str, u64)> = by.into_iter().collect();
    by.sort_by_key(|&(_, b)| std::cmp::Reverse(b));
    s.by_origin = by;
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn symbols_are_told_apart_by_crate() {
        assert_eq!(
            origin("_ZN9evsc_core5lower8build_qp17ha522230b45ded6b2E"),
            origin("_ZN9evsc_core3nmpc4stepE")
        );
        assert!(origin("_ZN9evsc_core5lower8build_qp17ha522230b45ded6b2E").starts_with("evsc-core"));
        assert!(origin("_RNvNtNtNtNtCs7ldSeZOOJos_4core3num7flt2dec8strategy5grisu19format_shortest_opt")
            .starts_with("core"));
        assert!(origin("_ZN4libm4math8rem_pio28rem_pio217h7a133b2416da2064E").starts_with("libm"));
        assert!(origin("__aeabi_memcpy4").starts_with("compiler-builtins"));
        assert!(origin("_ZN13evsc_firmware14new_controller17haa126414ed47c4c3E").starts_with("the firmware"));
    }
}
