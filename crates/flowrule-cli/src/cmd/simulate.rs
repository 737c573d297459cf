//! `flowrule simulate SCENE`: the DEM stage of a scene. Validates the scene
//! file (nothing is written for an invalid one), fills and settles the cell
//! (cached), shears once per bridge volume, and writes into the output
//! directory: the samples table (`samples.parquet`, `samples.csv`, all volumes),
//! the coarse-grained field maps (`maps/`), the shear-zone check
//! (`shear_zone.json`, also printed) and the cost of the run (`run.json`).
//! `--resume` continues from `checkpoint.json` after an interruption.
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use flowrule_scene::runner::{self, atomic_write, Outcome, Plan, RunOptions};
use flowrule_scene::shear_zone::{band_by_height, fenistein_rc, fit_erf};
use flowrule_scene::Scene;

#[derive(clap::Args)]
pub struct Args {
    /// Scene file (TOML), e.g. pipelines/quick.toml.
    pub scene: PathBuf,
    /// Continue from the last checkpoint in the output directory.
    #[arg(long)]
    pub resume: bool,
    /// Only check the scene file and print what would run.
    #[arg(long)]
    pub check: bool,
    /// Testing aid: stop (as if killed, exit code 3) after this many time steps.
    #[arg(long, hide = true)]
    pub stop_after_steps: Option<u64>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let scene = Scene::load(&args.scene)?;
    let plan = Plan::new(scene, &args.scene)?;
    let g = &plan.derived;
    eprintln!(
        "scene {} ({}): {} flowing particles, sector {}°{}, r_i/r_s/r_o = {}/{}/{} mm, nominal fill {:.2} mm, Ω = {:.5} rad/s",
        plan.scene.name(), args.scene.display(), g.particles, plan.scene.cell.sector_deg,
        if g.periodic { " periodic" } else { " (full cell)" },
        g.r_inner * 1e3, g.r_split * 1e3, g.r_outer * 1e3, g.fill_height * 1e3, g.omega);
    let window = match g.steady {
        Some(s) => format!("averaging {} s from the detected steady state (blocks of {} s, torque within {}, band centre within {} mm), at most {} s of shear",
            s.duration, s.block, s.torque_tol, s.band_tol * 1e3, plan.scene.run.shear_time_s),
        None => format!("shear {} s, fixed window {}..{} s", plan.scene.run.shear_time_s, g.window.0, g.window.1),
    };
    eprintln!(
        "time step {:.4e} s = t_c/{:.1} (t_c = {:.4e} s, limit t_c/10; fill t_c/{:.1}), {window}, V_b = {:?} nl -> {}",
        g.dt, g.contact_time / g.dt, g.contact_time, g.contact_time / g.fill_dt,
        plan.scene.wetting.bridge_volumes_nl, plan.out_dir.display());
    if args.check {
        eprintln!("scene is valid");
        return Ok(ExitCode::SUCCESS);
    }
    let opts = RunOptions { resume: args.resume, stop_after_steps: args.stop_after_steps };
    let mut rep = flowrule_scene::progress::Reporter::new();
    let t0 = std::time::Instant::now();
    let res = match runner::run(&plan, &opts, &mut rep)? {
        Outcome::Stopped { steps } => {
            eprintln!("stopped after {steps} steps as requested; continue with --resume");
            return Ok(ExitCode::from(3));
        }
        Outcome::Finished(r) => r,
    };
    let out = &plan.out_dir;

    // Samples table (all bridge volumes in one file).
    let fields = res.fields(&plan)?;
    let (pq, csv) = (out.join("samples.parquet"), out.join("samples.csv"));
    let rows = write_samples(&plan, &fields, &pq, &csv)?;
    eprintln!("samples table: {rows} rows -> {} and {}", pq.display(), csv.display());
    let mut maps = 0;
    for (vb, f) in &fields {
        maps += flowrule_cg::write_field_maps(f, *vb, &out.join("maps"))?.len();
    }
    eprintln!("field maps: {maps} PNG files in {}", out.join("maps").display());

    // Shear-zone check (SPEC section 6).
    let h = res.settled.bed_height;
    let rc_pred = fenistein_rc(g.r_split, h);
    println!("shear zone at the surface (fit of u_phi/(Omega r) = 1/2 + 1/2 erf((r - R_c)/W)), bed height H = {:.2} mm:", h * 1e3);
    println!("  Fenistein-van Hecke: (r_s - R_c)/r_s = (H/r_s)^(5/2) -> R_c = {:.2} mm; W grows like H^(2/3)", rc_pred * 1e3);
    let mut zones = Vec::new();
    for v in &res.volumes {
        let pts: Vec<(f64, f64, f64)> = v.profile.points().into_iter().map(|(r, y, n)| (r, y, n as f64)).collect();
        let fit = fit_erf(&pts);
        match &fit {
            Some(f) => println!(
                "  V_b = {:>5} nl: R_c = {:.2} mm (predicted {:.2}, (r_s - R_c)/r_s = {:.3} vs {:.3}), W = {:.2} mm = {:.2} d, W/H^(2/3) = {:.3} mm^(1/3), rms {:.3}",
                v.bridge_volume_nl, f.r_c * 1e3, rc_pred * 1e3, (g.r_split - f.r_c) / g.r_split, (h / g.r_split).powf(2.5),
                f.w * 1e3, f.w / (2.0 * g.radius), f.w * 1e3 / (h * 1e3).powf(2.0 / 3.0), f.rms),
            None => println!("  V_b = {:>5} nl: too few surface samples to fit", v.bridge_volume_nl),
        }
        let rows = fields.iter().find(|(vb, _)| *vb == v.bridge_volume_nl).map(|(_, f)| band_by_height(f, g.omega)).unwrap_or_default();
        println!("    by height (bins): z mm -> band centre R_c mm (u_phi/r = Omega/2), n, n_w in band / outside");
        for b in &rows {
            println!("      z = {:5.1}: R_c = {:>6}, n = {:.2}, n_w = {:.2} / {:.2}", b.z * 1e3,
                b.r_c.map_or("-".to_string(), |r| format!("{:.1}", r * 1e3)), b.n, b.n_w_band, b.n_w_outside);
        }
        zones.push(serde_json::json!({
            "bridge_volume_nl": v.bridge_volume_nl,
            "r_c_m": fit.map(|f| f.r_c), "w_m": fit.map(|f| f.w), "rms": fit.map(|f| f.rms),
            "by_height": rows,
            "profile": v.profile.points().iter().map(|(r, y, n)| serde_json::json!([r, y, n])).collect::<Vec<_>>(),
        }));
    }
    let sz = serde_json::json!({
        "bed_height_m": h, "r_split_m": g.r_split, "fenistein_r_c_m": rc_pred,
        "note": "profile rows are [r m, mean u_phi/(Omega r), samples] of the top 1.5 d layer",
        "volumes": zones,
    });
    atomic_write(&out.join("shear_zone.json"), serde_json::to_string_pretty(&sz)?.as_bytes())?;

    // Cost.
    // Wall time of what ran in this process (cached fill and reused volumes excluded).
    let wall: f64 = res.settled.wall_s * (!res.fill_cached as u8 as f64)
        + res.volumes.iter().zip(&res.reused).filter(|(_, r)| !**r).map(|(v, _)| v.wall_s).sum::<f64>();
    let run_info = serde_json::json!({
        "scene": plan.scene.name(), "scene_hash": plan.scene_hash, "fill_hash": plan.fill_hash,
        "flowing_particles": res.flowing, "wall_particles": res.walls,
        "time_step_s": g.dt, "fill": {
            "cached": res.fill_cached, "settle_time_s": res.settled.settle_time, "converged": res.settled.converged,
            "kinetic_energy_ratio": res.settled.kinetic_energy_ratio, "steps": res.settled.steps, "wall_s": res.settled.wall_s,
            "bed_height_m": h },
        "volumes_side_by_side": res.side_by_side,
        "volumes": res.volumes.iter().zip(&res.reused).map(|(v, reused)| serde_json::json!({
            "bridge_volume_nl": v.bridge_volume_nl, "reused": reused, "threads": v.threads,
            "window_s": v.window, "steady_detected": v.steady_detected,
            "shear_time_s": v.steps as f64 * g.dt, "steps": v.steps, "wall_s": v.wall_s,
            "particle_steps_per_s": v.steps as f64 * (res.flowing + res.walls) as f64 / v.wall_s.max(1e-9),
            "snapshots": v.accumulator.snapshots(), "wall_torque_nm": v.wall_torque,
            "final_state_hash": v.final_state_hash,
            "blocks": v.blocks.iter().map(|b| serde_json::json!({"t_end_s": b.t_end, "torque_nm": b.torque, "r_c_m": b.r_c, "w_m": b.w})).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
        "wall_s_this_process": t0.elapsed().as_secs_f64(), "wall_s_total": wall,
        "threads": rayon_threads(),
    });
    atomic_write(&out.join("run.json"), serde_json::to_string_pretty(&run_info)?.as_bytes())?;
    eprintln!(
        "done: {} flowing + {} wall particles, {:.1} s wall in this process; run.json, shear_zone.json in {}",
        res.flowing, res.walls, t0.elapsed().as_secs_f64(), out.display());
    Ok(ExitCode::SUCCESS)
}

/// Writes the samples table of `fields` (one entry per bridge volume) with
/// the scene's provenance to `pq` and `csv`; returns the row count.
pub fn write_samples(plan: &Plan, fields: &[(f64, flowrule_cg::Fields)], pq: &std::path::Path, csv: &std::path::Path) -> anyhow::Result<usize> {
    let g = &plan.derived;
    let runs: Vec<(f64, &flowrule_cg::Fields)> = fields.iter().map(|(v, f)| (*v, f)).collect();
    let prov = flowrule_cg::Provenance { scene: plan.scene.name().to_string(), scene_hash: plan.scene_hash.clone() };
    let cols = flowrule_cg::samples_columns(&runs, &prov)?;
    let mut metadata = cols.metadata;
    metadata.insert("fill_hash".into(), plan.fill_hash.clone());
    metadata.insert("time_step".into(), format!("{:e} s", g.dt));
    metadata.insert("sector_angle_deg".into(), plan.scene.cell.sector_deg.to_string());
    let table = flowrule_table::Table {
        columns: cols.columns.into_iter().map(|(name, values)| flowrule_table::Column { name, values }).collect(),
        metadata,
    };
    flowrule_table::write(&table, pq, csv).with_context(|| format!("writing {}", pq.display()))?;
    Ok(table.n_rows())
}

fn rayon_threads() -> usize {
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
}
