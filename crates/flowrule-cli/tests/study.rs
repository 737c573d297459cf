//! `flowrule study` end to end on a tiny cell: two run variants (dt = t_c/50
//! as the reference, t_c/25), a shorter window and coarser bins cut from each
//! run. The table must measure errors against the reference (zero for the
//! reference itself, the fit reports' own difference for the others), count
//! cost in particle-steps, and a second invocation must reuse every run.
use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

const BASE: &str = r#"
name = "tinybase"
[cell]
r_inner_mm = 14.7
r_split_mm = 30.0
r_outer_mm = 40.0
sector_deg = 30.0
particles = 500
[wetting]
bridge_volumes_nl = [0.0, 42.0]
[run]
steady_state = true
shear_time_s = 0.5
average_duration_s = 0.2
steady_block_s = 0.05
steady_torque_tol = 0.5
steady_band_tol_d = 20.0
snapshot_interval_s = 0.025
steps_per_contact_time = 25
fill_steps_per_contact_time = 25
checkpoint_interval_s = 0.1
settle_kinetic_energy = 1e-5
settle_min_s = 0.1
settle_max_s = 0.5
[cg]
n_r = 6
n_z = 2
"#;

const STUDY: &str = r#"
base = "base.toml"
out_dir = "outputs/study"
bridge_volume_nl = 0.0
window_lengths_s = [0.1]
coarser_bins = [2]
[[variant]]
name = "reference"
description = "dt = t_c/50"
reference = true
set = { "run.steps_per_contact_time" = 50.0 }
[[variant]]
name = "cheap"
description = "dt = t_c/25"
"#;

fn setup(name: &str, study: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("flowrule-study-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("base.toml"), BASE).unwrap();
    std::fs::write(dir.join("study.toml"), study).unwrap();
    dir
}

fn study(dir: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_flowrule")).args(["study", "study.toml"]).current_dir(dir).output().unwrap()
}

fn json(p: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))).unwrap()
}

#[test]
fn study_measures_errors_against_the_reference_and_reuses_runs() {
    let dir = setup("ok", STUDY);
    let out = study(&dir);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "flowrule study failed:\n{stderr}");
    let od = dir.join("outputs/study");
    for f in ["study.md", "study.csv", "study.json", "study.png", "reference/scene.toml", "cheap/fit_report.json"] {
        assert!(od.join(f).is_file(), "missing {f}\n{stderr}");
    }
    let rows = json(&od.join("study.json"))["rows"].as_array().unwrap().clone();
    // Per variant: the full window, the first and the last 0.1 s, the 3 x 1 bins.
    assert_eq!(rows.len(), 8, "{rows:#?}");
    let refs: Vec<&Value> = rows.iter().filter(|r| r["reference"] == true).collect();
    assert_eq!(refs.len(), 1);
    let reference = refs[0];
    assert_eq!(reference["variant"], "reference");
    assert!(rows.iter().any(|r| r["bins"] == "3×1"));
    let short: Vec<&Value> = rows.iter().filter(|r| r["variant"] == "cheap" && (r["window_s"].as_f64().unwrap() - 0.1).abs() < 1e-3).collect();
    assert_eq!(short.len(), 2, "first and last 0.1 s");
    let ends: Vec<f64> = short.iter().map(|r| r["window_from_s"].as_f64().unwrap() + r["window_s"].as_f64().unwrap()).collect();
    let full = rows.iter().find(|r| r["variant"] == "cheap" && r["bins"] == "6×2" && r["window_s"].as_f64().unwrap() > 0.15).unwrap();
    // The last 0.1 s ends with the run and costs all of it; the first costs less.
    assert!((ends[1] - (full["window_from_s"].as_f64().unwrap() + full["window_s"].as_f64().unwrap())).abs() < 1e-9);
    assert!(short[0]["particle_steps"].as_f64().unwrap() < short[1]["particle_steps"].as_f64().unwrap());

    // The csv's errors: zero for the reference, the reports' own difference otherwise.
    let csv = std::fs::read_to_string(od.join("study.csv")).unwrap();
    let head: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    let ref_fit = json(&od.join("reference/fit_report.json"));
    let cheap_fit = json(&od.join("cheap/fit_report.json"));
    let alpha = |fit: &Value, side: &str| {
        fit["groups"][0]["branches"].as_array().unwrap().iter().find(|b| b["side"] == side).map(|b| b["exponent"].as_f64().unwrap())
    };
    let mut checked = 0;
    for line in csv.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let d_alpha: f64 = f[col("d_exponent")].parse().unwrap();
        let d_eta: f64 = f[col("viscosity_rel_err")].parse().unwrap();
        let side = f[col("branch")];
        if f[col("reference")] == "true" {
            assert!(d_alpha == 0.0 && d_eta.abs() < 1e-12, "{line}");
            checked += 1;
        } else if f[col("variant")] == "cheap" && f[col("bins")] == "6×2" && f[col("window_s")].parse::<f64>().unwrap() > 0.15 {
            if let (Some(a), Some(r)) = (alpha(&cheap_fit, side), alpha(&ref_fit, side)) {
                assert!((d_alpha - (a - r)).abs() < 1e-12, "{line}: {a} - {r}");
                checked += 1;
            }
        }
    }
    assert!(checked >= 2, "{csv}");
    // Cost: half the time step costs about twice the shear steps.
    let cheap = full;
    let ratio = reference["particle_steps"].as_f64().unwrap() / cheap["particle_steps"].as_f64().unwrap();
    let steady = |r: &Value| r["steady_at_s"].as_f64().unwrap() + r["window_s"].as_f64().unwrap();
    let expected = 2.0 * steady(reference) / steady(cheap);
    assert!((ratio / expected - 1.0).abs() < 0.01, "cost ratio {ratio} vs {expected}");

    // Again: every run is reused, the table is the same.
    let again = study(&dir);
    let stderr2 = String::from_utf8_lossy(&again.stderr);
    assert!(again.status.success(), "{stderr2}");
    assert_eq!(stderr2.matches("reusing the finished run").count(), 2, "{stderr2}");
    assert_eq!(std::fs::read_to_string(od.join("study.csv")).unwrap(), csv);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn study_without_exactly_one_reference_is_refused_before_running() {
    let dir = setup("bad", &STUDY.replace("description = \"dt = t_c/25\"", "description = \"dt = t_c/25\"\nreference = true"));
    let out = study(&dir);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("exactly one [[variant]] needs reference = true (found 2)"), "{stderr}");
    assert!(!dir.join("outputs").exists(), "nothing may be written");
    let _ = std::fs::remove_dir_all(&dir);
}
