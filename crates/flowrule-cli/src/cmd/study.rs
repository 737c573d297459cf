//! `flowrule study STUDY.toml`: the speed-against-error study. Runs variants of
//! a base scene that cost different amounts (sector angle, time step; each
//! set in the study file as overrides of scene keys), cuts shorter averaging
//! windows out of each run (no extra simulation), fits every one of them and
//! reports, against the most expensive run (the variant marked `reference`),
//! the error of the fitted exponent and of the viscosity at a reference
//! inertial number, next to the reference fit's own 95 % interval and the
//! cost. Writes `study.md`, `study.csv`, `study.json` and `study.png` into the
//! study's output directory, each variant into a subdirectory of it.
//!
//! Variants reuse everything that is still valid: the settled packings (fill
//! cache), and finished runs, including the base scene's own run of the same
//! bridge volume when its settings are identical.
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context};
use flowrule_scene::runner::{atomic_write, Plan, VolumeDone};
use flowrule_scene::Scene;
use serde::Deserialize;
use serde_json::Value;

use super::{path_str, stage};

#[derive(clap::Args)]
pub struct Args {
    /// Study file (TOML), e.g. pipelines/study.toml.
    pub study: PathBuf,
}

/// The study file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct StudyFile {
    /// Base scene, relative to the study file.
    base: PathBuf,
    /// Output directory (relative to the working directory). Default outputs/study.
    #[serde(default)]
    out_dir: Option<PathBuf>,
    /// The bridge volume every variant runs, nl. Default 0 (dry).
    #[serde(default)]
    bridge_volume_nl: f64,
    /// Shorter averaging windows cut from each run, s (each a multiple of the
    /// steady-state block length and shorter than the run's window).
    #[serde(default)]
    window_lengths_s: Vec<f64>,
    /// Coarser bins cut from each run's full window: factor f merges f × f
    /// bins (bin kernel only; f must divide both bin counts).
    #[serde(default)]
    coarser_bins: Vec<usize>,
    /// Cutoff pressure of the fits, Pa. Default 200 (the paper's).
    #[serde(default = "d_cutoff")]
    cutoff_pressure_pa: f64,
    #[serde(rename = "variant")]
    variants: Vec<Variant>,
}

fn d_cutoff() -> f64 {
    200.0
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Variant {
    /// Directory name and table label.
    name: String,
    #[serde(default)]
    description: String,
    /// The most expensive run, against which errors are measured (exactly one).
    #[serde(default)]
    reference: bool,
    /// Scene keys to override, dotted ("cell.sector_deg" = 30).
    #[serde(default)]
    set: toml::Table,
}


/// One fitted branch of one row of the study.
#[derive(Debug, Clone, serde::Serialize)]
struct BranchFit {
    side: String,
    rows: u64,
    prefactor: f64,
    exponent: f64,
    exponent_ci95: [f64; 2],
    viscosity_at_reference: f64,
    viscosity_at_reference_ci95: [f64; 2],
    reference_inertial_number: f64,
}

/// One row: a run variant with one averaging window.
#[derive(Debug, Clone, serde::Serialize)]
struct Row {
    variant: String,
    description: String,
    reference: bool,
    sector_deg: f64,
    steps_per_contact_time: f64,
    particles: usize,
    steady_at_s: f64,
    steady_detected: Option<bool>,
    window_s: f64,
    /// Start of the window, s after the start of shear.
    window_from_s: f64,
    /// Bin layout n_r × n_z.
    bins: String,
    snapshots: u64,
    /// Shear particle-steps up to the end of this window.
    particle_steps: f64,
    /// Wall time of the shear up to the end of this window, s (measured run, scaled by steps).
    wall_s: f64,
    branches: Vec<BranchFit>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let text = std::fs::read_to_string(&args.study).with_context(|| format!("reading {}", args.study.display()))?;
    let study: StudyFile = toml::from_str(&text).with_context(|| format!("parsing {}", args.study.display()))?;
    let refs = study.variants.iter().filter(|v| v.reference).count();
    if refs != 1 {
        bail!("{}: exactly one [[variant]] needs reference = true (found {refs})", args.study.display());
    }
    for (i, v) in study.variants.iter().enumerate() {
        if v.name.is_empty() || v.name.contains(['/', '\\']) || study.variants[..i].iter().any(|w| w.name == v.name) {
            bail!("{}: variant name {:?} must be non-empty, unique and without path separators", args.study.display(), v.name);
        }
    }
    for w in &study.window_lengths_s {
        if !(w.is_finite() && *w > 0.0) {
            bail!("{}: window_lengths_s must be positive times in s, got {w}", args.study.display());
        }
    }
    let base_path = args.study.parent().unwrap_or(Path::new(".")).join(&study.base);
    let base_text = std::fs::read_to_string(&base_path).with_context(|| format!("reading base scene {}", base_path.display()))?;
    let base_scene = Scene::from_toml_str(&base_text, &base_path)?;
    let base_plan = Plan::new(base_scene.clone(), &base_path)?;
    let out_dir = study.out_dir.clone().unwrap_or_else(|| PathBuf::from("outputs/study"));
    let vb = study.bridge_volume_nl;

    // 1. Every variant's scene, validated before anything runs.
    let mut plans = Vec::new();
    for v in &study.variants {
        let mut t: toml::Table = toml::from_str(&base_text).with_context(|| format!("parsing {}", base_path.display()))?;
        for (key, value) in &v.set {
            set_dotted(&mut t, key, value.clone()).with_context(|| format!("variant {}: set {key}", v.name))?;
        }
        let dir = out_dir.join(&v.name);
        t.insert("name".into(), toml::Value::String(format!("study-{}", v.name)));
        set_dotted(&mut t, "wetting.bridge_volumes_nl", toml::Value::Array(vec![toml::Value::Float(vb)]))?;
        set_dotted(&mut t, "output.dir", toml::Value::String(path_str(&dir)?.to_string()))?;
        set_dotted(&mut t, "output.fill_cache_dir", toml::Value::String(path_str(&base_scene.fill_cache_dir())?.to_string()))?;
        let text = format!("# Generated by `flowrule study {}` (variant {}: {}).\n{}", args.study.display(), v.name, v.description, toml::to_string(&t)?);
        let scene_path = dir.join("scene.toml");
        let scene = Scene::from_toml_str(&text, &scene_path)?;
        let plan = Plan::new(scene, &scene_path).with_context(|| format!("variant {}", v.name))?;
        if plan.derived.steady.is_none() {
            bail!("variant {}: the study needs run.steady_state = true (its windows are cut from the steady-state window)", v.name);
        }
        plans.push((plan, text, scene_path));
    }

    // 2. Run (or reuse) and fit each variant, and each shorter window.
    let mut rows = Vec::new();
    for (v, (plan, text, scene_path)) in study.variants.iter().zip(&plans) {
        eprintln!("== study variant {} ({}) -> {}", v.name, v.description, plan.out_dir.display());
        atomic_write(scene_path, text.as_bytes())?;
        // The base scene's own run of this volume, when identical, saves a run.
        let mine = plan.volume_path(vb);
        if !mine.is_file() {
            let theirs = base_plan.volume_path(vb);
            if let Ok(bytes) = std::fs::read(&theirs) {
                if serde_json::from_slice::<VolumeDone>(&bytes).is_ok_and(|d| d.key == plan.volume_key(vb)) {
                    eprintln!("reusing the base scene's run {}", theirs.display());
                    atomic_write(&mine, &bytes)?;
                }
            }
        }
        let code = super::simulate::run(stage(&[path_str(scene_path)?, "--resume"])?)?;
        if code != ExitCode::SUCCESS {
            return Ok(code);
        }
        let done: VolumeDone = serde_json::from_slice(&std::fs::read(&mine).with_context(|| format!("reading {}", mine.display()))?)
            .with_context(|| format!("parsing {}", mine.display()))?;
        let g = &plan.derived;
        let block = g.steady.map_or(0.5, |s| s.block);
        let particles = plan.derived.particles as usize;
        let all = done.window_blocks.len();
        let run_json: Value = serde_json::from_slice(&std::fs::read(plan.out_dir.join("run.json"))?)?;
        let n_total = run_json["flowing_particles"].as_u64().unwrap_or(0) + run_json["wall_particles"].as_u64().unwrap_or(0);
        // (first block, blocks, bin coarsening): the run as it is first. A
        // shorter window is cut from the start of the window (what a shorter
        // run would have given) and from its end (same length, all of the
        // run's cost: comparing the two tests the steady-state detection).
        let mut cuts: Vec<(usize, usize, usize)> = vec![(0, all, 1)];
        for &w in &study.window_lengths_s {
            let k = (w / block).round() as usize;
            if k == 0 || (k as f64 * block - w).abs() > 1e-9 {
                bail!("window length {w} s is not a multiple of the block length {block} s");
            }
            if k < all {
                cuts.push((0, k, 1));
                cuts.push((all - k, k, 1));
            }
        }
        for &c in &study.coarser_bins {
            cuts.push((0, all, c));
        }
        for (first, k, c) in cuts {
            let cg = done.accumulator.config();
            let bins = format!("{}×{}", cg.n_r / c, cg.n_z / c);
            let t0 = done.window[0] + first as f64 * block;
            let t1 = if first + k == all { done.window[1] } else { t0 + k as f64 * block };
            let w = t1 - t0;
            let (report, samples_pq) = if k == all && c == 1 {
                (plan.out_dir.join("fit_report.json"), plan.out_dir.join("samples.parquet"))
            } else {
                let mut acc = done.window_blocks[first].clone();
                for b in &done.window_blocks[first + 1..first + k] {
                    acc.merge(b)?;
                }
                if c > 1 {
                    acc = acc.coarsen(c, c).with_context(|| format!("coarser_bins = {c}"))?;
                }
                let fields = acc.finish_with(2.0 * g.radius, plan.scene.material.density_kg_m3)?;
                let tag = if c > 1 { format!("bins{bins}") } else if first > 0 { format!("window{w:.2}s_last") } else { format!("window{w:.2}s") };
                let pq = plan.out_dir.join(format!("samples_{tag}.parquet"));
                let csv = plan.out_dir.join(format!("samples_{tag}.csv"));
                super::simulate::write_samples(plan, &[(vb, fields)], &pq, &csv)?;
                (plan.out_dir.join(format!("fit_report_{tag}.json")), pq)
            };
            let cutoff = study.cutoff_pressure_pa.to_string();
            let code = super::fit::run(stage(&[path_str(&samples_pq)?, "--out", path_str(&report)?, "--cutoff-pressure", &cutoff])?)?;
            if code != ExitCode::SUCCESS {
                return Ok(code);
            }
            let fit: Value = serde_json::from_slice(&std::fs::read(&report)?)?;
            let steps_to_end = (t1 / g.dt).round();
            let frac = steps_to_end / done.steps.max(1) as f64;
            rows.push(Row {
                variant: v.name.clone(),
                description: v.description.clone(),
                reference: v.reference && k == all && c == 1,
                sector_deg: plan.scene.cell.sector_deg,
                steps_per_contact_time: g.contact_time / g.dt,
                particles,
                steady_at_s: done.window[0],
                steady_detected: done.steady_detected,
                window_s: w,
                window_from_s: t0,
                bins,
                snapshots: done.window_blocks[first..first + k].iter().map(|a| a.snapshots()).sum(),
                particle_steps: steps_to_end * n_total as f64,
                wall_s: done.wall_s * frac,
                branches: branches(&fit),
            });
        }
    }

    // 3. Errors against the reference, the table, the plot.
    let reference = rows.iter().find(|r| r.reference).cloned().context("the reference run produced no row")?;
    let md = render(&study, &rows, &reference, &args.study)?;
    std::fs::create_dir_all(&out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    atomic_write(&out_dir.join("study.md"), md.as_bytes())?;
    atomic_write(&out_dir.join("study.csv"), csv(&rows, &reference).as_bytes())?;
    atomic_write(&out_dir.join("study.json"), serde_json::to_string_pretty(&serde_json::json!({ "rows": rows }))?.as_bytes())?;
    if let Err(e) = plot(&rows, &reference, &out_dir.join("study.png")) {
        eprintln!("warning: no study.png: {e}");
    }
    print!("{md}");
    eprintln!("study: {}", out_dir.join("study.md").display());
    Ok(ExitCode::SUCCESS)
}

fn set_dotted(t: &mut toml::Table, key: &str, value: toml::Value) -> anyhow::Result<()> {
    let mut parts: Vec<&str> = key.split('.').collect();
    let last = parts.pop().filter(|s| !s.is_empty()).with_context(|| format!("empty key {key:?}"))?;
    let mut cur = t;
    for p in parts {
        cur = cur
            .entry(p)
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .with_context(|| format!("{p} in {key} is not a table"))?;
    }
    cur.insert(last.to_string(), value);
    Ok(())
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

fn branches(fit: &Value) -> Vec<BranchFit> {
    let mut out = Vec::new();
    for g in fit["groups"].as_array().into_iter().flatten() {
        for b in g["branches"].as_array().into_iter().flatten() {
            out.push(BranchFit {
                side: b["side"].as_str().unwrap_or("?").to_string(),
                rows: b["rows"].as_u64().unwrap_or(0),
                prefactor: f(&b["prefactor"]),
                exponent: f(&b["exponent"]),
                exponent_ci95: [f(&b["exponent_ci95"][0]), f(&b["exponent_ci95"][1])],
                viscosity_at_reference: f(&b["viscosity_at_reference"]),
                viscosity_at_reference_ci95: [f(&b["viscosity_at_reference_ci95"][0]), f(&b["viscosity_at_reference_ci95"][1])],
                reference_inertial_number: f(&b["reference_inertial_number"]),
            });
        }
    }
    out
}

/// Error of one branch against the reference's branch of the same side:
/// (Δα, 95 % half-width of the reference α, relative error of η at the
/// reference's I_ref, relative 95 % half-width of the reference η there).
fn errors(b: &BranchFit, r: &BranchFit) -> (f64, f64, f64, f64) {
    let d_alpha = b.exponent - r.exponent;
    let hw_alpha = 0.5 * (r.exponent_ci95[1] - r.exponent_ci95[0]);
    let i = r.reference_inertial_number;
    let eta = b.prefactor * i.powf(-b.exponent);
    let d_eta = eta / r.viscosity_at_reference - 1.0;
    // The interval is multiplicative (log space): take the larger side.
    let hw_eta = (r.viscosity_at_reference_ci95[1] / r.viscosity_at_reference - 1.0)
        .max(1.0 - r.viscosity_at_reference_ci95[0] / r.viscosity_at_reference);
    (d_alpha, hw_alpha, d_eta, hw_eta)
}

fn within(b: &BranchFit, r: &BranchFit) -> bool {
    let (da, ha, de, he) = errors(b, r);
    da.abs() <= ha && de.abs() <= he
}

fn passes(row: &Row, reference: &Row) -> bool {
    !reference.branches.is_empty()
        && reference.branches.iter().all(|rb| row.branches.iter().find(|b| b.side == rb.side).is_some_and(|b| within(b, rb)))
}

fn render(study: &StudyFile, rows: &[Row], reference: &Row, path: &Path) -> anyhow::Result<String> {
    let mut md = String::new();
    writeln!(md, "# Speed against error: `{}`\n", path.display())?;
    writeln!(md, "Base scene `{}`, V_b = {} nl, cutoff {} Pa. Errors are against the reference run `{}` ({}): \
        Δα of each branch, and the relative error of η at the reference's I_ref (η from the variant's A·I_ref^(−α)). \
        \"95 %\" is the reference fit's own interval (half-width). A row passes when every branch is inside both.\n",
        study.base.display(), study.bridge_volume_nl, study.cutoff_pressure_pa, reference.variant, reference.description)?;
    writeln!(md, "| variant | sector (°) | dt | steady at (s) | window (s) | bins | shear particle-steps | wall (s) | cost ÷ ref | branch | α | Δα | ±95 % α | Δη/η at I_ref | ±95 % η | passes |")?;
    writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")?;
    for row in rows {
        let ok = passes(row, reference);
        for b in &row.branches {
            let (da, ha, de, he) = match reference.branches.iter().find(|r| r.side == b.side) {
                Some(r) => errors(b, r),
                None => (f64::NAN, f64::NAN, f64::NAN, f64::NAN),
            };
            writeln!(md, "| {}{} | {} | t_c/{:.0} | {:.2}{} | {:.2}–{:.2} | {} | {:.3e} | {:.0} | {:.3} | {} ({} rows) | {:.3} | {:+.3} | {:.3} | {:+.3} | {:.3} | {} |",
                row.variant, if row.reference { " (ref)" } else { "" }, row.sector_deg, row.steps_per_contact_time,
                row.steady_at_s, if row.steady_detected == Some(false) { " (not detected)" } else { "" },
                row.window_from_s, row.window_from_s + row.window_s, row.bins, row.particle_steps, row.wall_s, row.particle_steps / reference.particle_steps,
                b.side, b.rows, b.exponent, da, ha, de, he, if ok { "yes" } else { "no" })?;
        }
    }
    let cheapest = rows.iter().filter(|r| passes(r, reference)).min_by(|a, b| a.particle_steps.total_cmp(&b.particle_steps));
    writeln!(md)?;
    match cheapest {
        Some(c) => writeln!(md, "Cheapest passing settings: `{}` ({}) with the window {:.2}–{:.2} s and {} bins, {:.3}× the reference's cost.",
            c.variant, c.description, c.window_from_s, c.window_from_s + c.window_s, c.bins, c.particle_steps / reference.particle_steps)?,
        None => writeln!(md, "No variant passes: every cheaper setting moves a fitted parameter outside the reference's 95 % interval.")?,
    }
    writeln!(md, "\n![error against cost](study.png)")?;
    Ok(md)
}

fn csv(rows: &[Row], reference: &Row) -> String {
    let mut s = String::from("variant,reference,sector_deg,steps_per_contact_time,steady_at_s,window_from_s,window_s,bins,snapshots,particle_steps,wall_s,branch,rows,exponent,d_exponent,ref_exponent_hw95,viscosity_rel_err,ref_viscosity_rel_hw95,passes\n");
    for row in rows {
        for b in &row.branches {
            let (da, ha, de, he) = reference.branches.iter().find(|r| r.side == b.side).map_or((f64::NAN, f64::NAN, f64::NAN, f64::NAN), |r| errors(b, r));
            let _ = writeln!(s, "{},{},{},{},{},{},{},{},{},{:e},{},{},{},{},{},{},{},{},{}",
                row.variant, row.reference, row.sector_deg, row.steps_per_contact_time, row.steady_at_s, row.window_from_s, row.window_s, row.bins, row.snapshots,
                row.particle_steps, row.wall_s, b.side, b.rows, b.exponent, da, ha, de, he, passes(row, reference));
        }
    }
    s
}

/// |Δα| and |Δη/η| of each row and branch against its cost, with the
/// reference's 95 % half-widths as dashed lines.
fn plot(rows: &[Row], reference: &Row, path: &Path) -> Result<(), String> {
    use plotters::prelude::*;
    let text = flowrule_fit::plot::font_available();
    // The encoder picks the format from the extension: keep .png on the temporary file.
    let tmp = path.with_extension("tmp.png");
    {
        let root = BitMapBackend::new(&tmp, (1200, 500)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let panels = root.split_evenly((1, 2));
        let xs: Vec<f64> = rows.iter().map(|r| r.particle_steps / reference.particle_steps).collect();
        let (x0, x1) = (xs.iter().cloned().fold(f64::INFINITY, f64::min) * 0.7, xs.iter().cloned().fold(0.0, f64::max) * 1.4);
        let colors = [RGBColor(200, 40, 40), RGBColor(30, 90, 200)];
        for (p, (title, which)) in panels.iter().zip([("|Δα| against cost", 0usize), ("|Δη/η| at I_ref against cost", 1)]) {
            let mut ys = Vec::new();
            for (row, x) in rows.iter().zip(&xs) {
                for (ci, rb) in reference.branches.iter().enumerate() {
                    if let Some(b) = row.branches.iter().find(|b| b.side == rb.side) {
                        let (da, ha, de, he) = errors(b, rb);
                        let (y, hw) = if which == 0 { (da.abs(), ha) } else { (de.abs(), he) };
                        ys.push((*x, y.max(1e-4), hw, ci, row.reference));
                    }
                }
            }
            let ymax = ys.iter().map(|v| v.1.max(v.2)).fold(1e-3, f64::max) * 2.0;
            let mut b = ChartBuilder::on(p);
            b.margin(15).x_label_area_size(if text { 40 } else { 5 }).y_label_area_size(if text { 60 } else { 5 });
            if text {
                b.caption(title, ("sans-serif", 20));
            }
            let mut chart = b.build_cartesian_2d((x0..x1).log_scale(), (1e-4..ymax).log_scale()).map_err(|e| e.to_string())?;
            let mut mesh = chart.configure_mesh();
            if text {
                mesh.x_desc("cost ÷ reference (particle-steps)");
            } else {
                mesh.disable_x_mesh().disable_y_mesh().x_labels(0).y_labels(0);
            }
            mesh.draw().map_err(|e| e.to_string())?;
            for (ci, rb) in reference.branches.iter().enumerate() {
                let hw = ys.iter().find(|v| v.3 == ci).map_or(f64::NAN, |v| v.2);
                if hw.is_finite() && hw > 0.0 {
                    let c = colors[ci % 2];
                    let s = chart.draw_series(DashedLineSeries::new(vec![(x0, hw), (x1, hw)], 6, 4, c.stroke_width(1))).map_err(|e| e.to_string())?;
                    if text {
                        s.label(format!("{} branch: reference 95 %", rb.side)).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
                    }
                }
                chart
                    .draw_series(ys.iter().filter(|v| v.3 == ci && !v.4).map(|v| Circle::new((v.0, v.1), 5, colors[ci % 2].filled())))
                    .map_err(|e| e.to_string())?;
            }
            if text {
                chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(|e| e.to_string())?;
            }
        }
        root.present().map_err(|e| e.to_string())?;
    }
    std::fs::rename(&tmp, path).map_err(|e| e.to_string())
}
