//! `evsc export-fmu --fmi 3`: the FMI 3.0 FMUs' archives, validated and run by FMPy against the
//! FMI 2.0 FMUs on the same inputs (`tests/fmu/fmpy_fmi3_check.py`): the same outputs bit for bit.

mod common;

use common::{evsc, TmpDir};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::Command;

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// Exports one FMU for this platform only (no cross build): its path.
fn export(d: &Path, name: &str, args: &[&str]) -> PathBuf {
    let out = d.join(name);
    let mut a = vec!["export-fmu", "--platforms", "linux64", "--out", out.to_str().unwrap()];
    a.extend_from_slice(args);
    let o = evsc(&a);
    assert!(o.status.success(), "{}", text(&o.stderr));
    out
}

fn archive_names(fmu: &Path) -> Vec<String> {
    let zip = zip::ZipArchive::new(std::fs::File::open(fmu).unwrap()).unwrap();
    zip.file_names().map(|n| n.unwrap().into_owned()).collect()
}

fn model_description(fmu: &Path) -> String {
    let mut zip = zip::ZipArchive::new(std::fs::File::open(fmu).unwrap()).unwrap();
    let mut s = String::new();
    zip.by_name("modelDescription.xml").unwrap().read_to_string(&mut s).unwrap();
    s
}

#[test]
fn export_fmu_fmi_3_writes_an_fmi_3_archive_and_refuses_other_versions() {
    let d = TmpDir::new("evsc-fmi3", "archive");
    let c = export(&d, "c3.fmu", &["--fmi", "3"]);
    let names = archive_names(&c);
    assert!(names.contains(&"binaries/x86_64-linux/evsc_controller.so".to_string()), "{names:?}");
    assert!(!names.iter().any(|n| n.starts_with("binaries/linux64")), "{names:?}");
    let xml = model_description(&c);
    assert!(xml.contains(r#"fmiVersion="3.0""#), "{xml}");
    assert!(xml.contains("instantiationToken=") && !xml.contains(" guid="), "{xml}");
    assert!(xml.contains(r#"fixedInternalStepSize="0.01""#), "{xml}");
    assert!(xml.contains(r#"<Float64 name="torque_add_fl" valueReference="100""#), "{xml}");
    assert!(xml.contains(r#"<Int32 name="status" valueReference="200""#), "{xml}");
    assert!(xml.contains(r#"<String name="config_file" valueReference="500""#), "{xml}");
    let o = evsc(&["fmu-info", c.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let info = text(&o.stdout);
    assert!(info.contains("FMI 3.0 co-simulation") && info.contains("platforms: x86_64-linux"), "{info}");
    assert!(!info.contains("not a"), "{info}");
    let o = evsc(&["export-fmu", "--fmi", "4", "--out", d.join("x.fmu").to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(!d.join("x.fmu").exists());
}

/// FMPy validates the FMI 3.0 controller and plant FMUs and runs them with `simulate_fmu` on the
/// same inputs as the FMI 2.0 ones: every output the same bit for bit (the same model code).
#[test]
fn fmpy_validates_the_fmi_3_fmus_and_they_equal_the_fmi_2_ones_bit_for_bit() {
    let has_fmpy =
        Command::new("python3").args(["-c", "import fmpy"]).output().is_ok_and(|o| o.status.success());
    assert!(
        has_fmpy,
        "this test needs Python 3 with FMPy: python3 -m pip install fmpy (.ci/run installs it)"
    );
    let d = TmpDir::new("evsc-fmi3", "fmpy");
    let c2 = export(&d, "c2.fmu", &[]);
    let c3 = export(&d, "c3.fmu", &["--fmi", "3"]);
    let p2 = export(&d, "p2.fmu", &["--plant"]);
    let p3 = export(&d, "p3.fmu", &["--plant", "--fmi", "3"]);
    // The upper layer's wall-clock cap lifted, so that both runs take the same iterations.
    let cfg = d.join("cfg.toml");
    std::fs::write(&cfg, "[upper]\nmax_time = 1.0\n").unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fmu/fmpy_fmi3_check.py");
    // FMPy's temporary directories inside `d`, which goes with the test even when it fails.
    let o = Command::new("python3")
        .env("TMPDIR", &*d)
        .arg(&script)
        .args([&c2, &c3, &p2, &p3, &cfg])
        .output()
        .expect("python3 runs");
    let out = text(&o.stdout);
    println!("{out}");
    assert!(o.status.success(), "{out}\n{}", text(&o.stderr));
    let json = out.find("\n{").map_or(out.as_str(), |i| &out[i + 1..]);
    let report: serde_json::Value = serde_json::from_str(json).unwrap();
    assert_eq!(report["validate"], "no problems");
    assert_eq!(report["types"]["controller"]["vx"], "Float64");
    assert_eq!(report["types"]["controller"]["status"], "Int32");
    assert_eq!(report["types"]["controller"]["config_file"], "String");
    assert_eq!(report["controller"]["compared"].as_array().unwrap().len(), 15);
    assert_eq!(report["plant"]["compared"].as_array().unwrap().len(), 19);
    assert!(report["controller"]["max_abs_torque_add_fl"].as_f64().unwrap() > 0.0);
}
