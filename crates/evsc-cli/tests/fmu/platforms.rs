//! One FMU, three platforms: the binaries `evsc export-fmu` packs for linux64, win64 and
//! aarch64-linux, checked for what they export and need, and run where they run — the C host
//! `fmu_host.c` built for each platform, the win64 one under Wine and the aarch64 one under
//! qemu-aarch64 — on the same recorded inputs, their outputs compared with linux64's bit for bit.
//!
//! The FMUs are exported once per test binary (the cross builds are the slow part: about a
//! minute each from clean, a second when cargo finds them fresh), the hosts built once each.

use super::*;
use evsc_fmu::vars::{self, Causality, Type};
use evsc_fmu::Kind;
use std::collections::BTreeMap;
use std::sync::OnceLock;

/// The three platforms' folders and the model library's extension there.
const PLATFORMS: [(&str, &str); 3] = [("linux64", "so"), ("win64", "dll"), ("aarch64-linux", "so")];

/// Every function of FMI 2.0 co-simulation (and the common ones): an importer may look up each.
const FMI2_FUNCTIONS: [&str; 34] = [
    "fmi2GetTypesPlatform",
    "fmi2GetVersion",
    "fmi2SetDebugLogging",
    "fmi2Instantiate",
    "fmi2FreeInstance",
    "fmi2SetupExperiment",
    "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode",
    "fmi2Terminate",
    "fmi2Reset",
    "fmi2GetReal",
    "fmi2GetInteger",
    "fmi2GetBoolean",
    "fmi2GetString",
    "fmi2SetReal",
    "fmi2SetInteger",
    "fmi2SetBoolean",
    "fmi2SetString",
    "fmi2GetFMUstate",
    "fmi2SetFMUstate",
    "fmi2FreeFMUstate",
    "fmi2SerializedFMUstateSize",
    "fmi2SerializeFMUstate",
    "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative",
    "fmi2SetRealInputDerivatives",
    "fmi2GetRealOutputDerivatives",
    "fmi2DoStep",
    "fmi2CancelStep",
    "fmi2GetStatus",
    "fmi2GetRealStatus",
    "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus",
    "fmi2GetStringStatus",
];

/// A folder under cargo's scratch space for this test binary's lasting files (the FMUs, the
/// hosts, the Wine prefix): reused from run to run, so nothing piles up.
fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("fmu-platforms").join(name);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The controller and the plant FMU with all three platforms, exported once: `evsc export-fmu`
/// with its default `--platforms`. An export that fails (a toolchain missing) fails every test
/// that needs the FMUs, with evsc's message naming what to install.
pub fn all_platform_fmus() -> &'static (PathBuf, PathBuf) {
    static FMUS: OnceLock<Result<(PathBuf, PathBuf), String>> = OnceLock::new();
    let r = FMUS.get_or_init(|| {
        let d = scratch("fmus");
        let t0 = std::time::Instant::now();
        let mut out = Vec::new();
        for (plant, name) in [(false, "evsc_controller.fmu"), (true, "evsc_plant.fmu")] {
            let f = d.join(name);
            let mut args = vec!["export-fmu", "--out", f.to_str().unwrap()];
            if plant {
                args.push("--plant");
            }
            let o = evsc(&args);
            if !o.status.success() {
                return Err(format!("evsc export-fmu failed:\n{}", text(&o.stderr)));
            }
            out.push(f);
        }
        eprintln!("exported both three-platform FMUs in {:.1} s", t0.elapsed().as_secs_f64());
        Ok((out[0].clone(), out[1].clone()))
    });
    r.as_ref().unwrap_or_else(|e| panic!("{e}"))
}

/// The bytes of `name` in the archive `fmu`.
fn member(fmu: &Path, name: &str) -> Vec<u8> {
    let mut zip = zip::ZipArchive::new(std::fs::File::open(fmu).unwrap()).unwrap();
    let mut b = Vec::new();
    zip.by_name(name)
        .unwrap_or_else(|e| panic!("{}: {name}: {e}", fmu.display()))
        .read_to_end(&mut b)
        .unwrap();
    b
}

/// `fmu` unpacked into `dir` alone, as on another machine.
fn unpack(fmu: &Path, dir: &Path) {
    let _ = std::fs::remove_dir_all(dir);
    zip::ZipArchive::new(std::fs::File::open(fmu).unwrap()).unwrap().extract(dir).unwrap();
}

fn run_tool(program: &str, args: &[&str], install: &str) -> String {
    let o = Command::new(program).args(args).output().unwrap_or_else(|e| {
        panic!("{program} does not run ({e}); install it: {install} (scripts/test does)")
    });
    assert!(o.status.success(), "{program} {args:?}: {}", text(&o.stderr));
    text(&o.stdout)
}

#[test]
fn both_fmus_carry_the_three_platforms_each_exporting_every_fmi_function() {
    let (c, p) = all_platform_fmus();
    for (fmu, kind) in [(c, Kind::Controller), (p, Kind::Plant)] {
        let id = kind.model_identifier();
        let mut zip = zip::ZipArchive::new(std::fs::File::open(fmu).unwrap()).unwrap();
        let mut names: Vec<String> = zip.file_names().map(|n| n.unwrap().into_owned()).collect();
        names.sort();
        let mut want: Vec<String> =
            PLATFORMS.iter().map(|(f, ext)| format!("binaries/{f}/{id}.{ext}")).collect();
        want.extend(["documentation/index.html".into(), "modelDescription.xml".into()]);
        want.sort();
        assert_eq!(names, want);
        let mut xml = String::new();
        zip.by_name("modelDescription.xml").unwrap().read_to_string(&mut xml).unwrap();
        assert_eq!(xml, evsc_fmu::xml::model_description(kind));
        for (folder, ext) in PLATFORMS {
            let b = member(fmu, &format!("binaries/{folder}/{id}.{ext}"));
            let magic: &[u8] = if ext == "dll" { b"MZ" } else { b"\x7fELF" };
            assert!(b.starts_with(magic), "{folder}");
            for f in FMI2_FUNCTIONS {
                assert!(
                    b.windows(f.len() + 1).any(|w| &w[..f.len()] == f.as_bytes() && w[f.len()] == 0),
                    "{folder}: {f}"
                );
            }
        }
    }
}

/// The DLL's export table and import table as mingw's objdump reads them: it exports the FMI
/// functions by name and needs only DLLs that every Windows 10 or later has — none of mingw's
/// runtime DLLs (libgcc_s_seh-1.dll, libwinpthread-1.dll), which Rust links in statically.
#[test]
fn the_win64_dll_exports_the_fmi_functions_and_needs_only_windows_system_dlls() {
    let (c, p) = all_platform_fmus();
    for (fmu, id) in [(c, "evsc_controller"), (p, "evsc_plant")] {
        let d = scratch(&format!("pe-{id}"));
        let dll = d.join(format!("{id}.dll"));
        std::fs::write(&dll, member(fmu, &format!("binaries/win64/{id}.dll"))).unwrap();
        let dump = run_tool(
            "x86_64-w64-mingw32-objdump",
            &["-p", dll.to_str().unwrap()],
            "apt-get install binutils-mingw-w64-x86-64",
        );
        assert!(dump.contains("file format pei-x86-64"), "{dump:.400}");
        let needed: Vec<&str> = dump.lines().filter_map(|l| l.trim().strip_prefix("DLL Name: ")).collect();
        println!("{id}.dll needs {}", needed.join(", "));
        assert!(needed.iter().any(|n| n.eq_ignore_ascii_case("kernel32.dll")), "{needed:?}");
        for n in &needed {
            assert!(
                !n.to_ascii_lowercase().starts_with("lib"),
                "{id}.dll needs mingw's {n}, which Windows lacks"
            );
        }
        // "[   3] fmi2DoStep" lines of the export name table.
        let exported: Vec<&str> = dump
            .lines()
            .filter_map(|l| l.trim().strip_prefix('[').and_then(|r| r.split_once(']')).map(|(_, n)| n.trim()))
            .collect();
        for f in FMI2_FUNCTIONS {
            assert!(exported.contains(&f), "{id}.dll does not export {f}");
        }
    }
}

/// The Linux binaries need glibc and libgcc only and search no folder for libraries (no RPATH
/// or RUNPATH into the build tree): copied alone to another machine, they load.
#[test]
fn the_linux_binaries_need_only_glibc_and_no_path_into_the_build_tree() {
    let (c, p) = all_platform_fmus();
    for (fmu, id) in [(c, "evsc_controller"), (p, "evsc_plant")] {
        for (folder, machine) in [("linux64", "Advanced Micro Devices X86-64"), ("aarch64-linux", "AArch64")]
        {
            let d = scratch(&format!("elf-{id}-{folder}"));
            let so = d.join(format!("{id}.so"));
            std::fs::write(&so, member(fmu, &format!("binaries/{folder}/{id}.so"))).unwrap();
            let so = so.to_str().unwrap();
            let header = run_tool("readelf", &["-h", so], "apt-get install binutils");
            assert!(
                header.contains("DYN (Shared object file)") && header.contains(machine),
                "{folder}: {header}"
            );
            let dynamic = run_tool("readelf", &["-d", so], "apt-get install binutils");
            let needed: Vec<&str> = dynamic
                .lines()
                .filter(|l| l.contains("(NEEDED)"))
                .filter_map(|l| l.split('[').nth(1)?.split(']').next())
                .collect();
            println!("{folder}/{id}.so needs {}", needed.join(", "));
            for n in &needed {
                let glibc = [
                    "libc.so.6",
                    "libm.so.6",
                    "libgcc_s.so.1",
                    "libpthread.so.0",
                    "libdl.so.2",
                    "librt.so.1",
                ];
                assert!(glibc.contains(n) || n.starts_with("ld-linux"), "{folder}: needs {n}");
            }
            assert!(!dynamic.contains("(RPATH)") && !dynamic.contains("(RUNPATH)"), "{folder}: {dynamic}");
        }
    }
}

#[test]
fn fmu_info_lists_the_platforms_and_the_model() {
    let (c, _) = all_platform_fmus();
    let o = evsc(&["fmu-info", c.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let out = text(&o.stdout);
    println!("{out}");
    assert!(out.contains("FMI 2.0 co-simulation, modelIdentifier evsc_controller"), "{out}");
    assert!(
        out.contains(&format!("version {}, GUID {}", env!("CARGO_PKG_VERSION"), Kind::Controller.guid())),
        "{out}"
    );
    assert!(out.contains("platforms: aarch64-linux, linux64, win64"), "{out}");
    for line in [
        "binaries/aarch64-linux/evsc_controller.so",
        "ELF 64-bit aarch64 shared library",
        "binaries/linux64/evsc_controller.so",
        "ELF 64-bit x86-64 shared library",
        "binaries/win64/evsc_controller.dll",
        "PE32+ x86-64 Windows DLL",
    ] {
        assert!(out.contains(line), "{line}: {out}");
    }
    assert!(!out.contains("not a") && !out.contains("not an"), "{out}");
    // Not an FMU: one line saying so.
    let d = tmp_dir("fmu-info");
    let f = d.join("x.fmu");
    std::fs::write(&f, "no zip").unwrap();
    let o = evsc(&["fmu-info", f.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(text(&o.stderr).contains("not an FMU (not a ZIP archive)"), "{}", text(&o.stderr));
}

/// `--platforms` chooses the binaries; an unknown name, or a `--lib` of a platform left out, is
/// refused before anything is built or written.
#[test]
fn export_fmu_platforms_chooses_the_binaries() {
    all_platform_fmus(); // the cross builds done (cargo finds them fresh here)
    let d = tmp_dir("platforms");
    let names = |f: &Path| -> Vec<String> {
        let zip = zip::ZipArchive::new(std::fs::File::open(f).unwrap()).unwrap();
        let mut n: Vec<String> = zip
            .file_names()
            .map(|n| n.unwrap().into_owned())
            .filter(|n| n.starts_with("binaries/"))
            .collect();
        n.sort();
        n
    };
    for (list, want) in [
        ("linux64", vec!["binaries/linux64/evsc_controller.so"]),
        (
            "aarch64,win64",
            vec!["binaries/aarch64-linux/evsc_controller.so", "binaries/win64/evsc_controller.dll"],
        ),
    ] {
        let f = d.join(format!("{}.fmu", list.replace(',', "-")));
        let o = evsc(&["export-fmu", "--platforms", list, "--out", f.to_str().unwrap()]);
        assert!(o.status.success(), "{}", text(&o.stderr));
        assert_eq!(names(&f), want);
        let folders = if list == "linux64" { "linux64" } else { "win64, aarch64-linux" };
        assert!(text(&o.stdout).contains(&format!("  platforms: {folders}\n")), "{}", text(&o.stdout));
    }
    let out = d.join("refused.fmu");
    let o = evsc(&["export-fmu", "--platforms", "linux64,darwin64", "--out", out.to_str().unwrap()]);
    assert!(!o.status.success());
    assert_eq!(
        text(&o.stderr).trim(),
        "error: --platforms: unknown platform \"darwin64\"; the platforms are linux64, win64, aarch64"
    );
    let lib = built_library();
    let o = evsc(&[
        "export-fmu",
        "--platforms",
        "win64",
        "--lib",
        lib.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(
        text(&o.stderr).contains("is the linux64 library, but --platforms win64 leaves linux64 out"),
        "{}",
        text(&o.stderr)
    );
    assert!(!out.exists());
}

/// A platform whose Rust target or linker is missing is refused — never dropped from the FMU —
/// with one message naming each missing tool and the command that installs it.
#[test]
fn export_fmu_refuses_a_platform_whose_toolchain_is_missing() {
    let d = tmp_dir("toolchain");
    let out = d.join("c.fmu");
    let o = Command::new(env!("CARGO_BIN_EXE_evsc"))
        .args(["export-fmu", "--platforms", "linux64,win64", "--out", out.to_str().unwrap()])
        .env("CARGO_TARGET_X86_64_PC_WINDOWS_GNU_LINKER", "/nonexistent/x86_64-w64-mingw32-gcc")
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = text(&o.stderr);
    assert_eq!(
        err.trim(),
        "error: cannot build the FMU library for win64:\n  win64: the linker /nonexistent/x86_64-w64-mingw32-gcc is \
         not installed; install it: apt-get install gcc-mingw-w64-x86-64"
    );
    assert!(!out.exists() && o.stdout.is_empty());
    // A rustc whose sysroot has neither target.
    let rustc = d.join("rustc");
    std::fs::write(&rustc, "#!/bin/sh\necho /nonexistent-sysroot\n").unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&rustc, std::fs::Permissions::from_mode(0o755)).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_evsc"))
        .args(["export-fmu", "--out", out.to_str().unwrap()])
        .env("RUSTC", &rustc)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = text(&o.stderr);
    assert!(err.starts_with("error: cannot build the FMU library for win64, aarch64:\n"), "{err}");
    for t in ["x86_64-pc-windows-gnu", "aarch64-unknown-linux-gnu"] {
        assert!(
            err.contains(&format!("the Rust target {t} is not installed; install it: rustup target add {t}")),
            "{err}"
        );
    }
    assert!(!out.exists());
}

// ---- the FMUs run where they run ----

/// How a host program runs on one platform.
struct Host {
    folder: &'static str,
    /// The host executable.
    exe: PathBuf,
    /// The emulator that runs it, with its arguments (none for linux64).
    runner: Vec<String>,
    env: Vec<(String, String)>,
}

fn have(program: &str) -> bool {
    Command::new(program).arg("--version").output().is_ok_and(|o| o.status.success())
}

fn compile(cc: &str, install: &str, args: &[&str], out: &Path) {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fmu/fmu_host.c");
    let o = Command::new(cc)
        .args(["-std=c99", "-O1", "-Wall", "-Wextra", "-Werror", "-o"])
        .arg(out)
        .arg(&src)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{cc} does not run ({e}); install it: {install} (scripts/test does)"));
    assert!(o.status.success(), "{cc} fmu_host.c: {}", text(&o.stderr));
}

/// Wine's 64-bit loader: `wine64` (Debian 12 installs it as /usr/lib/wine/wine64 only), or a
/// `wine` that runs 64-bit programs itself (Wine 9 and later).
fn wine() -> String {
    ["wine64", "/usr/lib/wine/wine64", "wine"]
        .into_iter()
        .find(|w| have(w))
        .unwrap_or_else(|| {
            panic!("Wine is not installed; install it: apt-get install wine64 (scripts/test does)")
        })
        .to_string()
}

/// Whether Wine has its own bcryptprimitives.dll (ProcessPrng). Rust's standard library imports
/// it, as every Windows 10 and later has it; Wine 8.0 (Debian 12) does not.
fn wine_has_bcryptprimitives() -> bool {
    [
        "/usr/lib/x86_64-linux-gnu/wine/x86_64-windows",
        "/usr/lib/wine/x86_64-windows",
        "/usr/lib64/wine/x86_64-windows",
        "/opt/wine-stable/lib64/wine/x86_64-windows",
    ]
    .iter()
    .any(|d| Path::new(d).join("bcryptprimitives.dll").is_file())
}

/// The host of `folder`, built once.
fn host(folder: &'static str) -> &'static Host {
    static HOSTS: OnceLock<BTreeMap<&'static str, Result<Host, String>>> = OnceLock::new();
    let hosts = HOSTS.get_or_init(|| {
        let d = scratch("hosts");
        let mut m = BTreeMap::new();
        let build = |folder: &str| -> Result<Host, String> {
            let r = std::panic::catch_unwind(|| match folder {
                "linux64" => {
                    let exe = d.join("fmu_host");
                    compile("cc", "apt-get install gcc", &["-ldl"], &exe);
                    Host { folder: "linux64", exe, runner: vec![], env: vec![] }
                }
                "win64" => {
                    let exe = d.join("fmu_host.exe");
                    let install = "apt-get install gcc-mingw-w64-x86-64";
                    compile("x86_64-w64-mingw32-gcc", install, &["-static"], &exe);
                    if !wine_has_bcryptprimitives() {
                        // Beside the host, where Windows looks for a DLL's imports first.
                        let stub = d.join("bcryptprimitives.c");
                        std::fs::write(&stub, BCRYPTPRIMITIVES_STUB).unwrap();
                        let o = Command::new("x86_64-w64-mingw32-gcc")
                            .args(["-O1", "-shared", "-static", "-o"])
                            .arg(d.join("bcryptprimitives.dll"))
                            .arg(&stub)
                            .arg("-ladvapi32")
                            .output()
                            .unwrap();
                        assert!(o.status.success(), "the bcryptprimitives stub: {}", text(&o.stderr));
                        eprintln!(
                            "note: this Wine has no bcryptprimitives.dll (Windows 10 and later do); the win64 \
                             host runs with a stub of its ProcessPrng beside it"
                        );
                    }
                    let prefix = scratch("wineprefix");
                    let env = [
                        ("WINEPREFIX", prefix.to_str().unwrap()),
                        ("WINEDEBUG", "-all"),
                        // No Mono or Gecko installer dialog when the prefix is created.
                        ("WINEDLLOVERRIDES", "mscoree,mshtml="),
                    ];
                    let env = env.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
                    Host { folder: "win64", exe, runner: vec![wine()], env }
                }
                "aarch64-linux" => {
                    let exe = d.join("fmu_host_aarch64");
                    let install = "apt-get install gcc-aarch64-linux-gnu libc6-dev-arm64-cross";
                    compile("aarch64-linux-gnu-gcc", install, &["-ldl"], &exe);
                    assert!(have("qemu-aarch64"), "qemu-aarch64 is not installed; install it: apt-get install qemu-user (scripts/test does)");
                    let runner = ["qemu-aarch64", "-L", "/usr/aarch64-linux-gnu"].map(String::from).to_vec();
                    Host { folder: "aarch64-linux", exe, runner, env: vec![] }
                }
                _ => unreachable!(),
            });
            r.map_err(|e| {
                e.downcast_ref::<String>().cloned().or(e.downcast_ref::<&str>().map(|s| s.to_string())).unwrap_or_default()
            })
        };
        for (folder, _) in PLATFORMS {
            m.insert(folder, build(folder));
        }
        m
    });
    hosts[folder].as_ref().unwrap_or_else(|e| panic!("the {folder} host: {e}"))
}

/// A stand-in for Windows' bcryptprimitives.dll where Wine lacks it: ProcessPrng (what Rust's
/// standard library imports from it) on RtlGenRandom.
const BCRYPTPRIMITIVES_STUB: &str = r#"#include <windows.h>
#define SystemFunction036 NTAPI SystemFunction036
#include <ntsecapi.h>
#undef SystemFunction036
__declspec(dllexport) BOOL WINAPI ProcessPrng(PBYTE data, SIZE_T len) {
    while (len > 0) {
        ULONG n = len > 0x10000000 ? 0x10000000 : (ULONG)len;
        if (!RtlGenRandom(data, n)) return FALSE;
        data += n;
        len -= n;
    }
    return TRUE;
}
"#;

/// The hex bit pattern of `x`.
fn bits(x: f64) -> String {
    format!("{:016x}", x.to_bits())
}

/// A recorded run for the host: the parameters, the Real inputs of each step, the outputs to print.
struct Recording {
    kind: Kind,
    integers: Vec<(&'static str, i32)>,
    strings: Vec<(&'static str, String)>,
    reals: Vec<(&'static str, f64)>,
    inputs: Vec<&'static str>,
    rows: Vec<Vec<f64>>,
}

impl Recording {
    fn write(&self, f: &Path) {
        let table = vars::table(self.kind);
        let vr = |n: &str| table.iter().find(|v| v.name == n).unwrap_or_else(|| panic!("no variable {n}")).vr;
        let outputs = |ty: Type| -> Vec<u32> {
            table
                .iter()
                .filter(|v| v.causality == Causality::Output && v.ty == ty && v.name != "upper_solve_time")
                .map(|v| v.vr)
                .collect()
        };
        let list = |v: Vec<u32>| {
            format!("{} {}", v.len(), v.iter().map(u32::to_string).collect::<Vec<_>>().join(" "))
        };
        let mut s = format!("guid {}\nintegers {}\n", self.kind.guid(), self.integers.len());
        for (n, x) in &self.integers {
            s += &format!("{} {x}\n", vr(n));
        }
        s += &format!("strings {}\n", self.strings.len());
        for (n, x) in &self.strings {
            assert!(!x.contains(char::is_whitespace));
            s += &format!("{} {x}\n", vr(n));
        }
        s += &format!("reals {}\n", self.reals.len());
        for (n, x) in &self.reals {
            s += &format!("{} {}\n", vr(n), bits(*x));
        }
        s += &format!("inputs {}\n", list(self.inputs.iter().map(|n| vr(n)).collect()));
        s += &format!("outputs {}\n", list(outputs(Type::Real)));
        s += &format!("int_outputs {}\n", list(outputs(Type::Integer)));
        s += &format!("step {}\nsteps {}\n", bits(0.01), self.rows.len());
        for r in &self.rows {
            assert_eq!(r.len(), self.inputs.len());
            s += &r.iter().map(|x| bits(*x)).collect::<Vec<_>>().join(" ");
            s += "\n";
        }
        std::fs::write(f, s).unwrap();
    }
}

/// `evsc simulate dlc-decel --controller adaptive` with the upper layer's wall-clock cap lifted:
/// its time series as columns by name, read once.
fn native_run() -> &'static BTreeMap<String, Vec<f64>> {
    static RUN: OnceLock<BTreeMap<String, Vec<f64>>> = OnceLock::new();
    RUN.get_or_init(|| {
        let d = scratch("native");
        let cfg = d.join("det.toml");
        std::fs::write(&cfg, "[upper]\nmax_time = 1.0\n").unwrap();
        let out = d.join("run");
        let _ = std::fs::remove_dir_all(&out);
        let o = evsc(&[
            "simulate",
            "dlc-decel",
            "--controller",
            "adaptive",
            "--params",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", text(&o.stderr));
        let run = std::fs::read_dir(&out).unwrap().next().unwrap().unwrap().path();
        let csv = std::fs::read_to_string(run.join("timeseries.csv")).unwrap();
        let mut lines = csv.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let mut cols: BTreeMap<String, Vec<f64>> =
            header.iter().map(|h| (h.to_string(), Vec::new())).collect();
        for l in lines {
            for (h, x) in header.iter().zip(l.split(',')) {
                cols.get_mut(*h).unwrap().push(x.parse().unwrap_or(f64::NAN));
            }
        }
        cols
    })
}

/// The first controller period recorded (4.5 s: the braking starts) and how many.
const CONTROLLER_FROM: usize = 450;
const CONTROLLER_PERIODS: usize = 300;

/// The controller (mode 2, controller A; states in) on 300 periods of `dlc-decel` from 4.5 s —
/// the braking and the lane change — fed each period the native run's measurements of t_k and
/// the steering and driver torque that start at t_k (as docs/fmu.md's FMPy example).
fn controller_recording() -> Recording {
    let r = native_run();
    let col = |n: &str, k: usize| r[n][k];
    let rows = (CONTROLLER_FROM..CONTROLLER_FROM + CONTROLLER_PERIODS)
        .map(|k| {
            let mu = ["fl", "fr", "rl", "rr"]
                .iter()
                .map(|w| col(&format!("mu_{w}"), k))
                .fold(f64::INFINITY, f64::min);
            let mut row = vec![
                col("vx_mps", k),
                col("vy_mps", k),
                col("yaw_rate_radps", k),
                col("ax_mps2", k),
                col("ay_mps2", k),
                col("delta_f_rad", k + 1),
            ];
            row.extend(["fl", "fr", "rl", "rr"].map(|w| col(&format!("omega_{w}_radps"), k)));
            row.extend([col("torque_driver_nm", k + 1), mu]);
            row
        })
        .collect();
    Recording {
        kind: Kind::Controller,
        integers: vec![("mode", 2), ("inputs", 0)],
        // Relative: read from the host's working directory, the same path on every platform.
        strings: vec![("config_file", "det.toml".into())],
        reals: vec![],
        // The measurement's fields but the time, which the FMU takes from the step.
        inputs: evsc_core::plausibility::SIGNALS[1..].to_vec(),
        rows,
    }
}

const PLANT_PERIODS: usize = 700;

/// The plant on the native run's commands over its first 7 s (the braking and the lane change):
/// the additional torques, the driver's torque and the handwheel angle of each period.
fn plant_recording() -> Recording {
    let r = native_run();
    let rows = (0..PLANT_PERIODS)
        .map(|k| {
            let mut row: Vec<f64> =
                ["fl", "fr", "rl", "rr"].iter().map(|w| r[&format!("torque_add_{w}_nm")][k + 1]).collect();
            row.extend([r["torque_driver_nm"][k + 1], r["handwheel_rad"][k + 1]]);
            row
        })
        .collect();
    Recording {
        kind: Kind::Plant,
        integers: vec![],
        strings: vec![],
        reals: vec![("vx0", r["vx_mps"][0]), ("mu_road", 0.6)],
        inputs: vec![
            "torque_add_fl",
            "torque_add_fr",
            "torque_add_rl",
            "torque_add_rr",
            "torque_driver",
            "handwheel",
        ],
        rows,
    }
}

/// Runs `fmu`'s binary for `host` in a folder of its own holding the FMU unpacked alone and
/// `recording`: the printed lines (k, status, outputs), and how long it took.
fn run_host(host: &Host, fmu: &Path, recording: &Recording, extra: &[(&str, &str)]) -> (Vec<String>, f64) {
    let id = recording.kind.model_identifier();
    let d = scratch(&format!("run-{id}-{}", host.folder));
    unpack(fmu, &d.join("fmu"));
    recording.write(&d.join("inputs.txt"));
    for (name, content) in extra {
        std::fs::write(d.join(name), content).unwrap();
    }
    let ext = PLATFORMS.iter().find(|(f, _)| *f == host.folder).unwrap().1;
    let lib = if host.folder == "win64" {
        format!("fmu\\binaries\\win64\\{id}.dll")
    } else {
        format!("fmu/binaries/{}/{id}.{ext}", host.folder)
    };
    let (program, args) = match host.runner.split_first() {
        Some((r, rest)) => {
            (r.clone(), rest.iter().map(String::as_str).chain([host.exe.to_str().unwrap()]).collect())
        }
        None => (host.exe.to_str().unwrap().to_string(), Vec::<&str>::new()),
    };
    let t0 = std::time::Instant::now();
    let o = Command::new(&program)
        .args(&args)
        .args([lib.as_str(), "inputs.txt"])
        .current_dir(&d)
        .envs(host.env.iter().map(|(k, v)| (k.as_str(), v.as_str())))
        .env_remove("DISPLAY")
        .output()
        .unwrap_or_else(|e| panic!("{program} does not run: {e}"));
    let secs = t0.elapsed().as_secs_f64();
    let stdout = text(&o.stdout);
    std::fs::write(d.join("outputs.txt"), &stdout).unwrap();
    assert!(
        o.status.success() && stdout.trim_end().ends_with("done"),
        "the {} host ({program} {args:?}) failed ({}):\nstderr: {}\nstdout: {:.2000}",
        host.folder,
        o.status,
        text(&o.stderr),
        stdout
    );
    // Windows' C runtime ends lines with \r\n.
    let lines: Vec<String> =
        stdout.lines().map(|l| l.trim_end().to_string()).filter(|l| l != "done").collect();
    assert_eq!(lines.len(), recording.rows.len(), "{}", host.folder);
    (lines, secs)
}

/// How far `other`'s Real outputs are from `reference`'s: the largest difference relative to
/// that output's largest magnitude over the run (values that cross zero make a pointwise relative
/// difference meaningless), the output it is in, and how many values differ at all. The step
/// numbers, statuses and Integer outputs must be equal.
fn compare(reference: &[String], other: &[String], kind: Kind, what: &str) -> (f64, &'static str, usize) {
    let names: Vec<&'static str> = vars::table(kind)
        .iter()
        .filter(|v| v.causality == Causality::Output && v.ty == Type::Real && v.name != "upper_solve_time")
        .map(|v| v.name)
        .collect();
    let n = names.len();
    let f = |h: &str| f64::from_bits(u64::from_str_radix(h, 16).unwrap());
    let split = |l: &String| l.split(' ').map(str::to_string).collect::<Vec<String>>();
    let (a, b): (Vec<Vec<String>>, Vec<Vec<String>>) =
        (reference.iter().map(split).collect(), other.iter().map(split).collect());
    let mut scale = vec![0.0f64; n];
    for (ra, rb) in a.iter().zip(&b) {
        assert!(ra.len() >= 2 + n && ra.len() == rb.len(), "{what}: {ra:?} {rb:?}");
        assert_eq!(ra[..2], rb[..2], "{what}: step and status");
        assert_eq!(ra[2 + n..], rb[2 + n..], "{what}: Integer outputs at step {}", ra[0]);
        for (j, x) in ra[2..2 + n].iter().enumerate() {
            scale[j] = scale[j].max(f(x).abs());
        }
    }
    let (mut worst, mut at, mut differ) = (0.0f64, "", 0);
    for (ra, rb) in a.iter().zip(&b) {
        for (j, (x, y)) in ra[2..2 + n].iter().zip(&rb[2..2 + n]).enumerate() {
            if x == y {
                continue;
            }
            differ += 1;
            let (x, y) = (f(x), f(y));
            let rel = if x.is_finite() && y.is_finite() { (x - y).abs() / scale[j] } else { f64::INFINITY };
            if rel > worst {
                (worst, at) = (rel, names[j]);
            }
        }
    }
    (worst, at, differ)
}

/// The controller FMU's outputs on win64 (Wine) and aarch64 (qemu) are those of linux64 bit for
/// bit: the controller's arithmetic is evsc-core's, whose functions (the `libm` crate) are the
/// same Rust code on every platform, and Rust contracts no multiply-add.
#[test]
fn the_controller_fmu_computes_the_same_bits_on_linux64_win64_and_aarch64() {
    let (c, _) = all_platform_fmus();
    let rec = controller_recording();
    let det = [("det.toml", "[upper]\nmax_time = 1.0\n")];
    let (reference, t) = run_host(host("linux64"), c, &rec, &det);
    println!("linux64: {} periods in {t:.2} s", reference.len());
    // The controller acted: some additional torque over 50 N·m.
    let torque = |l: &String| f64::from_bits(u64::from_str_radix(l.split(' ').nth(2).unwrap(), 16).unwrap());
    assert!(reference.iter().any(|l| torque(l).abs() > 50.0), "the controller did not act");
    for folder in ["win64", "aarch64-linux"] {
        let (lines, t) = run_host(host(folder), c, &rec, &det);
        let (worst, at, differ) = compare(&reference, &lines, Kind::Controller, folder);
        println!("{folder}: {} periods in {t:.2} s; {differ} values differ from linux64", lines.len());
        assert_eq!(
            differ, 0,
            "{folder}: the controller's outputs differ from linux64's (largest {worst:e} in {at})"
        );
    }
}

/// The plant FMU on win64 and aarch64 against linux64: its tires and kinematics call the
/// platform's libm (sin, cos, atan, exp…), so the bits may differ where the libms round
/// differently; the test demands every output of every step within 1e-12 of that output's
/// largest magnitude over the run.
#[test]
fn the_plant_fmu_agrees_on_linux64_win64_and_aarch64() {
    let (_, p) = all_platform_fmus();
    let rec = plant_recording();
    let (reference, t) = run_host(host("linux64"), p, &rec, &[]);
    println!("linux64: {} periods in {t:.2} s", reference.len());
    for folder in ["win64", "aarch64-linux"] {
        let (lines, t) = run_host(host(folder), p, &rec, &[]);
        let (worst, at, differ) = compare(&reference, &lines, Kind::Plant, folder);
        let values = lines.len() * (lines[0].split(' ').count() - 2);
        println!(
            "{folder}: {} periods in {t:.2} s; {differ} of {values} values differ from linux64, the largest by {worst:.2e} of its output's range ({at})",
            lines.len()
        );
        assert!(
            worst <= 1e-12,
            "{folder}: the plant's {at} differs from linux64's by {worst:e} of its largest magnitude"
        );
    }
}

/// An FMU's binary of another platform: the loader refuses it with its usual error, and the
/// host says so (docs/fmu.md quotes these messages).
#[test]
fn a_binary_of_another_platform_is_refused_by_the_loader() {
    let (c, _) = all_platform_fmus();
    let rec = controller_recording();
    for (host_folder, foreign) in [
        ("aarch64-linux", "fmu/binaries/linux64/evsc_controller.so"),
        ("win64", "fmu\\binaries\\linux64\\evsc_controller.so"),
    ] {
        let h = host(host_folder);
        let d = scratch(&format!("foreign-{host_folder}"));
        unpack(c, &d.join("fmu"));
        rec.write(&d.join("inputs.txt"));
        let (program, mut args) = (h.runner[0].clone(), h.runner[1..].to_vec());
        args.push(h.exe.to_str().unwrap().to_string());
        let o = Command::new(&program)
            .args(&args)
            .args([foreign, "inputs.txt"])
            .current_dir(&d)
            .envs(h.env.iter().map(|(k, v)| (k.as_str(), v.as_str())))
            .env_remove("DISPLAY")
            .output()
            .unwrap();
        let err = text(&o.stderr);
        println!("{host_folder}: {}", err.trim());
        assert_eq!(o.status.code(), Some(3), "{host_folder}: {err}");
        let want =
            if host_folder == "win64" { "failed: error 193" } else { "cannot open shared object file" };
        assert!(err.contains(want), "{host_folder}: {err}");
    }
}

/// A DLL given with `--lib` is packed as it is (no cross build); one that is not a 64-bit DLL,
/// or that needs a mingw runtime DLL, is refused with the reason.
#[test]
fn export_fmu_packs_a_given_dll_and_refuses_a_wrong_one() {
    let (c, _) = all_platform_fmus();
    let d = tmp_dir("dll");
    let dll = member(c, "binaries/win64/evsc_controller.dll");
    let good = d.join("evsc_fmu.dll");
    std::fs::write(&good, &dll).unwrap();
    let out = d.join("c.fmu");
    let o = evsc(&[
        "export-fmu",
        "--platforms",
        "win64",
        "--lib",
        good.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        text(&o.stdout).contains(&format!("  binaries/win64/evsc_controller.dll from {}\n", good.display()))
    );
    assert!(!text(&o.stderr).contains("building"), "{}", text(&o.stderr));
    assert_eq!(member(&out, "binaries/win64/evsc_controller.dll"), dll);
    std::fs::remove_file(&out).unwrap();

    let pe = u32::from_le_bytes(dll[0x3c..0x40].try_into().unwrap()) as usize;
    let mut exe = dll.clone();
    exe[pe + 4 + 19] &= !0x20; // IMAGE_FILE_DLL (0x2000) off in Characteristics (its high byte)
    let mut pe32 = dll.clone();
    pe32[pe + 25] = 0x01; // optional header magic 0x20b (PE32+) made 0x10b (PE32)
                          // An import of mingw's runtime: msvcrt.dll renamed, in place, to a name of the same length.
    let mut mingw = dll.clone();
    let (from, to) = (b"msvcrt.dll\0", b"libgcc.dll\0");
    let mut renamed = 0;
    for i in 0..mingw.len() - from.len() {
        if &mingw[i..i + from.len()] == from {
            mingw[i..i + from.len()].copy_from_slice(to);
            renamed += 1;
        }
    }
    assert!(renamed > 0);
    for (bytes, why) in [
        (exe, "a Windows executable, not a DLL"),
        (pe32, "a 32-bit PE file; FMI's win64 needs a 64-bit one"),
        (mingw, "it needs libgcc.dll, which Windows does not have: link the mingw runtime statically"),
    ] {
        let f = d.join("bad.dll");
        std::fs::write(&f, bytes).unwrap();
        let o = evsc(&[
            "export-fmu",
            "--platforms",
            "win64",
            "--lib",
            f.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(!o.status.success(), "{why}: {}", text(&o.stdout));
        let err = text(&o.stderr);
        assert!(
            err.starts_with(&format!("error: {} is not an FMU library: {why}", f.display())),
            "{why}: {err}"
        );
        assert!(!out.exists());
    }
}
