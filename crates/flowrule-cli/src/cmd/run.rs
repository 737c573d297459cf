//! `flowrule run SCENE`: the stages of a scene one after another — DEM and
//! coarse-graining (`simulate`), `fit` and `export` — into the scene's output
//! directory, then a Markdown report (`report.md`) that links the figures and
//! tabulates the fits and the cost of the run.
//!
//! Each stage is invoked exactly as a user would from the command line (same
//! argument parsing, same defaults), so `run` cannot drift from the stages.
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use serde_json::Value;

use super::{path_str, stage};

#[derive(clap::Args)]
pub struct Args {
    /// Scene file (TOML), e.g. pipelines/sector30.toml.
    pub scene: PathBuf,
    /// Continue the DEM stage from its last checkpoint.
    #[arg(long)]
    pub resume: bool,
}


pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    // Validates the scene before anything runs, and says where it writes.
    let scene = flowrule_scene::Scene::load(&args.scene)?;
    let out = flowrule_scene::runner::Plan::new(scene, &args.scene)?.out_dir;
    let t0 = std::time::Instant::now();

    let scene_arg = path_str(&args.scene)?;
    let mut sim = vec![scene_arg];
    if args.resume {
        sim.push("--resume");
    }
    eprintln!("== 1/3 DEM stage: flowrule simulate {}", sim.join(" "));
    let code = super::simulate::run(stage(&sim)?)?;
    if code != ExitCode::SUCCESS {
        return Ok(code);
    }

    let samples = out.join("samples.parquet");
    let report = out.join("fit_report.json");
    let openfoam = out.join("openfoam");
    eprintln!("== 2/3 fit stage: flowrule fit {}", samples.display());
    let code = super::fit::run(stage(&[path_str(&samples)?, "--out", path_str(&report)?])?)?;
    if code != ExitCode::SUCCESS {
        return Ok(code);
    }
    eprintln!("== 3/3 export stage: flowrule export {}", report.display());
    let code = super::export::run(stage(&[path_str(&report)?, "--out", path_str(&openfoam)?, "--force"])?)?;
    if code != ExitCode::SUCCESS {
        return Ok(code);
    }

    let md = render_report(&out, scene_arg, t0.elapsed().as_secs_f64())?;
    let path = out.join("report.md");
    flowrule_scene::runner::atomic_write(&path, md.as_bytes())
        .with_context(|| format!("writing {}", path.display()))?;
    eprintln!("report: {}", path.display());
    Ok(ExitCode::SUCCESS)
}

fn read_json(path: &Path) -> anyhow::Result<Value> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_slice(&bytes).with_context(|| format!("parsing {}", path.display()))
}

fn num(v: &Value) -> String {
    v.as_f64().map_or_else(|| "–".to_string(), |x| format!("{x:.4}"))
}

/// The report: fits with their intervals, the figures the stages wrote, and
/// the cost of the run. Only reads files the stages wrote.
fn render_report(out: &Path, scene: &str, wall_s: f64) -> anyhow::Result<String> {
    // Figures first, so a stale one never survives a rerun.
    let _ = std::fs::remove_file(out.join("steady_state.png"));
    let fit = read_json(&out.join("fit_report.json"))?;
    let run = read_json(&out.join("run.json")).ok();
    let mut md = String::new();
    writeln!(md, "# flowrule report: `{scene}`\n")?;
    writeln!(md, "Pipeline wall time {wall_s:.1} s (DEM, coarse-graining, fit, export).\n")?;

    writeln!(md, "## Flow rules η = A·I^(−α)\n")?;
    writeln!(md, "| V_b (nl) | branch | rows | A (Pa·s) | ± se | α | ± se | 95 % interval of α | p median (Pa) |")?;
    writeln!(md, "|---|---|---|---|---|---|---|---|---|")?;
    let mut warnings = Vec::new();
    for g in fit["groups"].as_array().into_iter().flatten() {
        let vb = g["bridge_volume_nl"].as_f64().map_or("all".to_string(), |v| format!("{v}"));
        for b in g["branches"].as_array().into_iter().flatten() {
            let ci = &b["exponent_ci95"];
            writeln!(
                md,
                "| {vb} | {} | {} | {} | {} | {} | {} | [{}, {}] | {} |",
                b["side"].as_str().unwrap_or("?"),
                b["rows"],
                num(&b["prefactor"]),
                num(&b["prefactor_se"]),
                num(&b["exponent"]),
                num(&b["exponent_se"]),
                num(&ci[0]),
                num(&ci[1]),
                num(&b["pressure_median"]),
            )?;
        }
        for w in g["warnings"].as_array().into_iter().flatten() {
            warnings.push(format!("- V_b = {vb} nl: {}", w.as_str().unwrap_or("")));
        }
    }
    if !warnings.is_empty() {
        writeln!(md, "\nWarnings of the fit:\n\n{}", warnings.join("\n"))?;
    }
    writeln!(md, "\nFull report: [fit_report.json](fit_report.json); OpenFOAM files: [openfoam/manifest.json](openfoam/manifest.json).\n")?;
    if out.join("fit_report.png").is_file() {
        writeln!(md, "![η against I with the fitted branches](fit_report.png)\n")?;
    }

    wet_vs_dry(&mut md, &fit)?;

    band_table(&mut md, out)?;

    writeln!(md, "## Fields over (r, z), bridge volumes side by side\n")?;
    let mut maps: Vec<String> = std::fs::read_dir(out.join("maps"))
        .map(|d| d.filter_map(|e| e.ok()).map(|e| e.file_name().to_string_lossy().into_owned()).collect())
        .unwrap_or_default();
    maps.retain(|m| m.ends_with(".png"));
    maps.sort();
    // fields_vb<V>nl_<quantity>.png: one row per quantity, one column per volume.
    let parse = |m: &str| -> Option<(String, String)> {
        let rest = m.strip_prefix("fields_vb")?.strip_suffix(".png")?;
        let (vb, q) = rest.split_once("nl_")?;
        Some((vb.to_string(), q.to_string()))
    };
    let mut vbs: Vec<String> = maps.iter().filter_map(|m| parse(m)).map(|p| p.0).collect();
    vbs.sort_by(|a, b| a.parse::<f64>().unwrap_or(0.0).total_cmp(&b.parse::<f64>().unwrap_or(0.0)));
    vbs.dedup();
    let quantities = [("u_phi", "u_φ"), ("shear_rate", "γ̇"), ("pressure", "p"), ("viscosity", "η"), ("coordination", "n"), ("wet_coordination", "n_w")];
    if !vbs.is_empty() {
        writeln!(md, "| | {} |", vbs.iter().map(|v| format!("V_b = {v} nl")).collect::<Vec<_>>().join(" | "))?;
        writeln!(md, "|---|{}", "---|".repeat(vbs.len()))?;
        for (q, label) in quantities {
            let cells: Vec<String> = vbs.iter().map(|v| {
                let f = format!("fields_vb{v}nl_{q}.png");
                if maps.contains(&f) { format!("![{label}, {v} nl](maps/{f})") } else { "–".into() }
            }).collect();
            writeln!(md, "| {label} | {} |", cells.join(" | "))?;
        }
    }

    writeln!(md, "\n## Cost\n")?;
    match &run {
        Some(r) => cost(&mut md, r, out)?,
        None => writeln!(md, "(run.json missing)")?,
    }
    Ok(md)
}

/// η_wet / η_dry at the same I, per branch: both fits evaluated at the dry
/// branch's reference inertial number (the paper: wet 10–20 % above dry).
fn wet_vs_dry(md: &mut String, fit: &Value) -> anyhow::Result<()> {
    let groups: Vec<&Value> = fit["groups"].as_array().into_iter().flatten().collect();
    let Some(dry) = groups.iter().find(|g| g["bridge_volume_nl"].as_f64() == Some(0.0)) else { return Ok(()) };
    let eta = |b: &Value, i: f64| b["prefactor"].as_f64().unwrap_or(f64::NAN) * i.powf(-b["exponent"].as_f64().unwrap_or(f64::NAN));
    let mut rows = Vec::new();
    for g in groups.iter().filter(|g| g["bridge_volume_nl"].as_f64().is_some_and(|v| v > 0.0)) {
        for b in g["branches"].as_array().into_iter().flatten() {
            let side = b["side"].as_str().unwrap_or("?");
            let Some(d) = dry["branches"].as_array().into_iter().flatten().find(|d| d["side"].as_str() == Some(side)) else { continue };
            let i = d["reference_inertial_number"].as_f64().unwrap_or(f64::NAN);
            rows.push(format!("| {} | {side} | {i:.3e} | {:.4} | {:.4} | {:+.1} % |",
                g["bridge_volume_nl"], eta(d, i), eta(b, i), 100.0 * (eta(b, i) / eta(d, i) - 1.0)));
        }
    }
    if !rows.is_empty() {
        writeln!(md, "## Wet against dry at the same I\n")?;
        writeln!(md, "Both fits evaluated at the dry branch's reference I (paper: wet viscosity 10–20 % above dry).\n")?;
        writeln!(md, "| V_b (nl) | branch | I | η dry (Pa·s) | η wet (Pa·s) | wet ÷ dry − 1 |")?;
        writeln!(md, "|---|---|---|---|---|---|")?;
        writeln!(md, "{}\n", rows.join("\n"))?;
    }
    Ok(())
}

/// The cost table and the steady-state figure, from run.json.
fn cost(md: &mut String, r: &Value, out: &Path) -> anyhow::Result<()> {
    let n = r["flowing_particles"].as_u64().unwrap_or(0) + r["wall_particles"].as_u64().unwrap_or(0);
    let fill = &r["fill"];
    writeln!(md, "{} flowing + {} wall particles, dt = {:.4e} s. Fill: {} ({:.3} s simulated, {} steps, {:.0} s wall).",
        r["flowing_particles"], r["wall_particles"], r["time_step_s"].as_f64().unwrap_or(f64::NAN),
        if fill["cached"].as_bool() == Some(true) { "from the cache" } else { "computed now" },
        fill["settle_time_s"].as_f64().unwrap_or(f64::NAN), fill["steps"], fill["wall_s"].as_f64().unwrap_or(f64::NAN))?;
    let all_reused = r["volumes"].as_array().into_iter().flatten().all(|v| v["reused"].as_bool() == Some(true));
    writeln!(md, "Bridge volumes {} ({} cores).\n",
        if all_reused { "all reused from an earlier run (nothing simulated now)" }
        else if r["volumes_side_by_side"].as_bool() == Some(true) { "ran side by side, one thread pool each: the engine gains only ~2 % from a second thread, independent runs gain the whole core" }
        else { "ran one after another, all cores each" },
        r["threads"])?;
    writeln!(md, "| V_b (nl) | averaging window (s) | steady state | shear simulated (s) | steps | wall (s) | particle-steps/s | threads | reused |")?;
    writeln!(md, "|---|---|---|---|---|---|---|---|---|")?;
    for v in r["volumes"].as_array().into_iter().flatten() {
        let w = &v["window_s"];
        writeln!(md, "| {} | {:.2}–{:.2} | {} | {:.2} | {} | {:.0} | {:.3e} | {} | {} |",
            v["bridge_volume_nl"], w[0].as_f64().unwrap_or(f64::NAN), w[1].as_f64().unwrap_or(f64::NAN),
            match v["steady_detected"].as_bool() { Some(true) => "detected", Some(false) => "NOT detected (window forced to the end)", None => "fixed window" },
            v["shear_time_s"].as_f64().unwrap_or(f64::NAN), v["steps"], v["wall_s"].as_f64().unwrap_or(f64::NAN),
            v["particle_steps_per_s"].as_f64().unwrap_or(f64::NAN), v["threads"],
            if v["reused"].as_bool() == Some(true) { "yes (earlier run)" } else { "no" })?;
    }
    let total_steps: f64 = r["volumes"].as_array().into_iter().flatten().map(|v| v["steps"].as_f64().unwrap_or(0.0)).sum::<f64>()
        + fill["steps"].as_f64().unwrap_or(0.0);
    writeln!(md, "\nTotal {:.3e} particle-steps; wall time of this process {:.0} s.\n", total_steps * n as f64, r["wall_s_this_process"].as_f64().unwrap_or(f64::NAN))?;
    let png = out.join("steady_state.png");
    match plot_blocks(r, &png) {
        Ok(true) => writeln!(md, "![wall torque and band centre against time; the averaging windows shaded](steady_state.png)\n")?,
        Ok(false) => {}
        Err(e) => eprintln!("warning: no steady_state.png: {e}"),
    }
    writeln!(md, "<details><summary>run.json</summary>\n\n```json\n{}\n```\n</details>", serde_json::to_string_pretty(r)?)?;
    Ok(())
}

/// Wall torque and surface band centre per block for every volume, with the
/// averaging window marked; false when the run has no blocks.
fn plot_blocks(r: &Value, path: &Path) -> Result<bool, String> {
    use plotters::prelude::*;
    let vols: Vec<&Value> = r["volumes"].as_array().into_iter().flatten().filter(|v| v["blocks"].as_array().is_some_and(|b| !b.is_empty())).collect();
    if vols.is_empty() {
        return Ok(false);
    }
    let text = flowrule_fit::plot::font_available();
    let series = |v: &Value, key: &str, scale: f64| -> Vec<(f64, f64)> {
        v["blocks"].as_array().into_iter().flatten()
            .filter_map(|b| Some((b["t_end_s"].as_f64()?, b[key].as_f64()? * scale)))
            .collect()
    };
    // The encoder picks the format from the extension: keep .png on the temporary file.
    let tmp = path.with_extension("tmp.png");
    {
        let root = BitMapBackend::new(&tmp, (1200, 450)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let panels = root.split_evenly((1, 2));
        let colors = [RGBColor(20, 20, 20), RGBColor(30, 90, 200), RGBColor(200, 40, 40), RGBColor(20, 140, 60)];
        for (p, (key, scale, title)) in panels.iter().zip([("torque_nm", -1e3, "−torque on the rotating walls (mN·m)"), ("r_c_m", 1e3, "surface band centre R_c (mm)")]) {
            let all: Vec<(f64, f64)> = vols.iter().flat_map(|v| series(v, key, scale)).collect();
            if all.is_empty() {
                continue;
            }
            let t1 = all.iter().map(|q| q.0).fold(0.0, f64::max);
            let (y0, y1) = all.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), q| (a.min(q.1), b.max(q.1)));
            let pad = 0.05 * (y1 - y0).max(1e-9);
            let mut b = ChartBuilder::on(p);
            b.margin(15).x_label_area_size(if text { 40 } else { 5 }).y_label_area_size(if text { 60 } else { 5 });
            if text {
                b.caption(title, ("sans-serif", 20));
            }
            let mut chart = b.build_cartesian_2d(0.0..t1 * 1.02, (y0 - pad)..(y1 + pad)).map_err(|e| e.to_string())?;
            let mut mesh = chart.configure_mesh();
            if text {
                mesh.x_desc("t after the start of shear (s)");
            } else {
                mesh.x_labels(0).y_labels(0);
            }
            mesh.draw().map_err(|e| e.to_string())?;
            for (k, v) in vols.iter().enumerate() {
                let c = colors[k % colors.len()];
                let w0 = v["window_s"][0].as_f64().unwrap_or(0.0);
                let w1 = v["window_s"][1].as_f64().unwrap_or(0.0);
                chart.draw_series(std::iter::once(Rectangle::new([(w0, y0 - pad), (w1, y1 + pad)], c.mix(0.06).filled()))).map_err(|e| e.to_string())?;
                let s = chart.draw_series(LineSeries::new(series(v, key, scale), c.stroke_width(2))).map_err(|e| e.to_string())?;
                if text {
                    s.label(format!("V_b = {} nl", v["bridge_volume_nl"])).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
                }
            }
            if text {
                chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(|e| e.to_string())?;
            }
        }
        root.present().map_err(|e| e.to_string())?;
    }
    std::fs::rename(&tmp, path).map_err(|e| e.to_string())?;
    Ok(true)
}

/// The shear band per height and the coordination numbers, from shear_zone.json
/// (paper: the band moves inwards with height, n ≈ 6.5–7, n_w largest in the band and at the surface).
fn band_table(md: &mut String, out: &Path) -> anyhow::Result<()> {
    let Ok(sz) = read_json(&out.join("shear_zone.json")) else { return Ok(()) };
    let vols: Vec<&Value> = sz["volumes"].as_array().into_iter().flatten().collect();
    if vols.is_empty() {
        return Ok(());
    }
    writeln!(md, "## Shear band and coordination by height\n")?;
    writeln!(md, "R_c: radius where u_φ/r = Ω/2 in each row of bins; n over bins with φ > 0.45; n_w inside the band (0.1 < u_φ/(Ω r) < 0.9) / outside. \
        Surface fit: R_c = {}; Fenistein–van Hecke R_c = {:.1} mm for H = {:.1} mm.\n",
        vols.iter().map(|v| format!("{:.1} mm ({} nl)", v["r_c_m"].as_f64().unwrap_or(f64::NAN) * 1e3, v["bridge_volume_nl"])).collect::<Vec<_>>().join(", "),
        sz["fenistein_r_c_m"].as_f64().unwrap_or(f64::NAN) * 1e3, sz["bed_height_m"].as_f64().unwrap_or(f64::NAN) * 1e3)?;
    write!(md, "| z (mm) |")?;
    for v in &vols {
        write!(md, " R_c, {0} nl (mm) | n, {0} nl | n_w band / out, {0} nl |", v["bridge_volume_nl"])?;
    }
    writeln!(md, "\n|---|{}", "---|---|---|".repeat(vols.len()))?;
    let nz = vols[0]["by_height"].as_array().map_or(0, |a| a.len());
    let x = |v: &Value| v.as_f64().map_or("–".to_string(), |x| format!("{x:.2}"));
    for k in 0..nz {
        write!(md, "| {:.1} |", vols[0]["by_height"][k]["z"].as_f64().unwrap_or(f64::NAN) * 1e3)?;
        for v in &vols {
            let b = &v["by_height"][k];
            write!(md, " {} | {} | {} / {} |", b["r_c"].as_f64().map_or("–".to_string(), |r| format!("{:.1}", r * 1e3)), x(&b["n"]), x(&b["n_w_band"]), x(&b["n_w_outside"]))?;
        }
        writeln!(md)?;
    }
    writeln!(md)?;
    Ok(())
}
