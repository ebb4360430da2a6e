//! `evsc export-fmu`: the archives it writes, and the FMUs run by FMPy against the native run.

mod common;

use common::{evsc, TmpDir};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::Command;

fn tmp_dir(name: &str) -> TmpDir {
    TmpDir::new("evsc-fmu", name)
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn export(dir: &Path, plant: bool) -> PathBuf {
    let f = dir.join(if plant { "plant.fmu" } else { "controller.fmu" });
    let mut args = vec!["export-fmu", "--out", f.to_str().unwrap()];
    if plant {
        args.push("--plant");
    }
    let o = evsc(&args);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(text(&o.stdout).contains("FMI 2.0 co-simulation"));
    f
}

#[test]
fn export_fmu_writes_an_archive_of_description_binary_and_documentation() {
    let d = tmp_dir("archive");
    for (plant, kind) in [(false, evsc_fmu::Kind::Controller), (true, evsc_fmu::Kind::Plant)] {
        let f = export(&d, plant);
        let mut zip = zip::ZipArchive::new(std::fs::File::open(&f).unwrap()).unwrap();
        let mut names: Vec<String> = zip.file_names().map(|n| n.unwrap().into_owned()).collect();
        names.sort();
        let id = kind.model_identifier();
        assert_eq!(
            names,
            [
                "binaries/linux64/".to_string() + id + ".so",
                "documentation/index.html".into(),
                "modelDescription.xml".into()
            ]
        );
        let mut xml = String::new();
        zip.by_name("modelDescription.xml").unwrap().read_to_string(&mut xml).unwrap();
        assert_eq!(xml, evsc_fmu::xml::model_description(kind));
        assert!(xml.contains(&format!("modelIdentifier=\"{id}\"")) && xml.contains(kind.guid()));
        let mut so = Vec::new();
        zip.by_name(&format!("binaries/linux64/{id}.so")).unwrap().read_to_end(&mut so).unwrap();
        assert_eq!(&so[..4], b"\x7fELF");
        // The binary exports every FMI 2.0 co-simulation function by name.
        for f in [
            "fmi2Instantiate",
            "fmi2DoStep",
            "fmi2GetRealOutputDerivatives",
            "fmi2GetStringStatus",
            "fmi2DeSerializeFMUstate",
        ] {
            assert!(so.windows(f.len() + 1).any(|w| &w[..f.len()] == f.as_bytes() && w[f.len()] == 0), "{f}");
        }
    }
}

#[test]
fn export_fmu_refuses_a_missing_library_and_writes_nothing() {
    let d = tmp_dir("nolib");
    let out = d.join("c.fmu");
    let o = evsc(&["export-fmu", "--lib", "/nonexistent/libevsc_fmu.so", "--out", out.to_str().unwrap()]);
    assert!(!o.status.success());
    let err = text(&o.stderr);
    assert!(err.starts_with("error: --lib /nonexistent/libevsc_fmu.so: no such file"), "{err}");
    assert!(!out.exists());
}

/// FMPy validates both FMUs, co-simulates them against the native `evsc simulate` run and runs
/// the controller with `simulate_fmu` on an input file (`tests/fmu/fmpy_check.py`).
#[test]
fn fmpy_validates_the_fmus_and_they_reproduce_the_native_run() {
    let has_fmpy =
        Command::new("python3").args(["-c", "import fmpy"]).output().is_ok_and(|o| o.status.success());
    assert!(
        has_fmpy,
        "this test needs Python 3 with FMPy: python3 -m pip install fmpy (.ci/run installs it)"
    );
    let d = tmp_dir("fmpy");
    let (c, p) = (export(&d, false), export(&d, true));
    // The upper layer's wall-clock cap lifted, so that both runs take the same iterations.
    let cfg = d.join("cfg.toml");
    std::fs::write(&cfg, "[upper]\nmax_time = 1.0\n").unwrap();
    let o = evsc(&[
        "simulate",
        "dlc-decel",
        "--controller",
        "adaptive",
        "--params",
        cfg.to_str().unwrap(),
        "--out",
        d.join("native").to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let run = std::fs::read_dir(d.join("native")).unwrap().next().unwrap().unwrap().path();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fmu/fmpy_check.py");
    let o = Command::new("python3")
        .arg(&script)
        .args([&c, &p, &run, &cfg, &d.to_path_buf()])
        .output()
        .expect("python3 runs");
    println!("{}", text(&o.stdout));
    assert!(o.status.success(), "{}\n{}", text(&o.stdout), text(&o.stderr));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(report["validate"], "no problems");
    assert!(report["native"]["p_vy"].as_f64().unwrap() > 0.0);
}

/// The library of this build that `evsc export-fmu` packs by default.
fn built_library() -> PathBuf {
    let exe = Path::new(env!("CARGO_BIN_EXE_evsc"));
    let dir = exe.parent().unwrap();
    [dir.join("libevsc_fmu.so"), dir.join("deps/libevsc_fmu.so")]
        .into_iter()
        .find(|p| p.is_file())
        .expect("the evsc-fmu library is built beside evsc")
}

#[test]
fn export_fmu_refuses_a_library_that_is_not_an_fmu_shared_object_and_writes_nothing() {
    let d = tmp_dir("badlib");
    let text_file = d.join("notes.txt");
    std::fs::write(&text_file, "not a library\n").unwrap();
    let real = std::fs::read(built_library()).unwrap();
    let mut elf32 = real[..64].to_vec();
    elf32[4] = 1;
    let elf32_file = d.join("lib32.so");
    std::fs::write(&elf32_file, &elf32).unwrap();
    let mut object = real.clone();
    object[16] = 1; // e_type ET_REL
    let object_file = d.join("object.so");
    std::fs::write(&object_file, &object).unwrap();
    let truncated_file = d.join("truncated.so");
    std::fs::write(&truncated_file, &real[..4096]).unwrap();
    // The evsc executable is an ELF shared object too (position-independent) but exports no FMI.
    let exe = PathBuf::from(env!("CARGO_BIN_EXE_evsc"));
    let cases: [(&Path, &str); 6] = [
        (&text_file, "not an ELF file"),
        (&elf32_file, "a 32-bit ELF file"),
        (&object_file, "a relocatable object (.o), not a shared library"),
        (&truncated_file, "damaged"),
        (&exe, "it does not export fmi2Instantiate"),
        (Path::new("/dev/zero"), "/dev/zero: not a regular file"),
    ];
    let out = d.join("c.fmu");
    for (lib, why) in cases {
        let o = evsc(&["export-fmu", "--lib", lib.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        assert!(!o.status.success(), "{}", lib.display());
        let err = text(&o.stderr);
        assert!(err.starts_with(&format!("error: {}", lib.display())), "{err}");
        assert!(err.contains(why) && err.lines().count() == 1, "{why}: {err}");
        assert!(!out.exists() && !d.join("c.fmu.part").exists(), "{err}");
        assert!(o.stdout.is_empty(), "{}", text(&o.stdout));
    }
    // The real library, named by --lib, is packed.
    let o = evsc(&["export-fmu", "--lib", built_library().to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(out.is_file());
}
