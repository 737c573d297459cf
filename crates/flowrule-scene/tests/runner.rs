//! The protocol end to end on a tiny cell: fill, settle, shear two volumes;
//! an interrupted and resumed run must match an uninterrupted one bit for bit.
use std::path::{Path, PathBuf};

use flowrule_scene::progress::Silent;
use flowrule_scene::runner::{run, Outcome, Plan, RunOptions, RunResult};
use flowrule_scene::Scene;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("flowrule-scene-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn tiny(dir: &Path) -> Plan {
    tiny_with(dir, "[0.0, 42.0]", "average_from_s = 0.02\n")
}

/// The tiny scene with bridge volumes `volumes` (TOML array) and `run` lines
/// added to its [run] table (time control other than the step and snapshots).
fn tiny_with(dir: &Path, volumes: &str, run: &str) -> Plan {
    let text = format!(r#"
name = "tiny"
[cell]
r_inner_mm = 14.7
r_split_mm = 21.0
r_outer_mm = 27.0
sector_deg = 30.0
particles = 120
[wetting]
bridge_volumes_nl = {volumes}
[run]
{run}
snapshot_interval_s = 0.01
time_step_s = 2.45e-5
checkpoint_interval_s = 0.01
settle_kinetic_energy = 1e-4
settle_min_s = 0.05
settle_max_s = 0.15
[cg]
n_r = 3
n_z = 1
[output]
dir = "{}"
fill_cache_dir = "{}"
"#, dir.join("out").display(), dir.join("cache").display());
    let text = if run.contains("shear_time_s") { text } else { text.replace("[run]\n", "[run]\nshear_time_s = 0.04\n") };
    let p = dir.join("tiny.toml");
    std::fs::write(&p, &text).unwrap();
    Plan::new(Scene::load(&p).unwrap(), &p).unwrap()
}

fn finished(o: Outcome) -> Box<RunResult> {
    match o {
        Outcome::Finished(r) => r,
        Outcome::Stopped { .. } => panic!("stopped"),
    }
}

#[test]
fn resumed_run_matches_uninterrupted_bitwise() {
    // Uninterrupted.
    let a_dir = tmp("a");
    let plan = tiny(&a_dir);
    let a = finished(run(&plan, &RunOptions::default(), &mut Silent).unwrap());
    assert!(!a.fill_cached);
    assert_eq!(a.volumes.len(), 2);
    assert_eq!(a.flowing, 120);
    // Window 0.02..0.04 s every 0.01 s: 3 snapshots per volume.
    for v in &a.volumes {
        assert_eq!(v.accumulator.snapshots(), 3);
    }
    assert!(a.settled.bed_height > 0.0 && a.settled.bed_height < 0.02);

    // Interrupted during the fill, then during each shear run, resumed each time.
    let b_dir = tmp("b");
    let plan_b = tiny(&b_dir);
    let fill_steps = a.settled.steps;
    let mut stops = 0;
    let mut opts = RunOptions { resume: false, stop_after_steps: Some(fill_steps / 2 + 7) };
    let b = loop {
        match run(&plan_b, &opts, &mut Silent).unwrap() {
            Outcome::Finished(r) => break r,
            Outcome::Stopped { .. } => {
                stops += 1;
                assert!(stops < 20);
                opts = RunOptions { resume: true, stop_after_steps: Some(977) };
            }
        }
    };
    assert!(stops >= 3, "interrupted only {stops} times");
    // Same settled packing (all but the wall-clock time).
    assert!(a.settled.particles == b.settled.particles, "settled particles differ");
    assert_eq!((a.settled.steps, a.settled.roles.clone()), (b.settled.steps, b.settled.roles.clone()));
    for (x, y) in a.volumes.iter().zip(&b.volumes) {
        assert_eq!(x.final_state_hash, y.final_state_hash, "V_b = {} nl", x.bridge_volume_nl);
        assert!(x.accumulator == y.accumulator, "accumulators differ");
        assert!(x.profile == y.profile, "surface profiles differ");
    }

    // A rerun starts from the cached packing and gives the same result.
    let c = finished(run(&plan, &RunOptions::default(), &mut Silent).unwrap());
    assert!(c.fill_cached);
    for (x, y) in a.volumes.iter().zip(&c.volumes) {
        assert_eq!(x.final_state_hash, y.final_state_hash);
    }
    let _ = std::fs::remove_dir_all(a_dir);
    let _ = std::fs::remove_dir_all(b_dir);
}

#[test]
fn shipped_scenes_are_valid() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../pipelines");
    for name in ["quick", "sector24", "sector30", "paper"] {
        let p = dir.join(format!("{name}.toml"));
        let plan = Plan::new(Scene::load(&p).unwrap(), &p).unwrap_or_else(|e| panic!("{name}: {e}"));
        let g = &plan.derived;
        match name {
            "paper" => {
                assert!(!g.periodic && g.particles == 210_000);
                // SPEC: about 38 mm at φ = 0.6.
                assert!((g.fill_height * 1e3 - 39.0).abs() < 1.0);
            }
            "sector24" => {
                assert!(g.periodic && g.particles == 14_000);
                assert!((g.fill_height * 1e3 - 39.0).abs() < 1.0, "same height as the paper cell");
                assert!((g.contact_time / g.dt - 25.0).abs() < 1e-9, "t_c/25");
                let st = g.steady.expect("steady-state detection");
                assert_eq!((st.block, st.duration), (0.5, 2.0));
            }
            "sector30" => {
                assert!(g.periodic && g.particles == 17_500);
                assert!((g.fill_height * 1e3 - 39.0).abs() < 1.0, "same height as the paper cell");
                assert!((g.dt - 1.2274e-5).abs() < 1e-8, "default t_c/50");
            }
            _ => {}
        }
    }
}

#[test]
fn steady_state_test_on_synthetic_blocks() {
    use flowrule_scene::runner::{is_steady, Block};
    let b = |torque: f64, r_c: Option<f64>| Block { t_end: 0.0, torque, r_c, w: None };
    let d = 2e-3;
    // Stationary within 5 % and one diameter.
    let flat = [b(-1.0, Some(0.080)), b(-1.02, Some(0.081)), b(-0.99, Some(0.0805)), b(-1.01, Some(0.0808))];
    assert!(is_steady(&flat, 0.05, d));
    // Fewer than four blocks: no verdict.
    assert!(!is_steady(&flat[..3], 0.05, d));
    // Torque still rising by 10 % between the two halves.
    let rising = [b(-1.0, Some(0.08)), b(-1.0, Some(0.08)), b(-1.1, Some(0.08)), b(-1.1, Some(0.08))];
    assert!(!is_steady(&rising, 0.05, d));
    assert!(is_steady(&rising, 0.11, d));
    // Band centre still moving by 3 mm = 1.5 d.
    let moving = [b(-1.0, Some(0.077)), b(-1.0, Some(0.077)), b(-1.0, Some(0.080)), b(-1.0, Some(0.080))];
    assert!(!is_steady(&moving, 0.05, d));
    assert!(is_steady(&moving, 0.05, 2.0 * d));
    // A block without a band fit cannot vouch for a steady band.
    let unknown = [b(-1.0, Some(0.08)), b(-1.0, None), b(-1.0, Some(0.08)), b(-1.0, Some(0.08))];
    assert!(!is_steady(&unknown, 0.05, d));
}

#[test]
fn steady_state_window_is_forced_to_the_end_when_not_reached() {
    // Tolerances no noisy run can meet: the window must be the last
    // average_duration_s of the run, on the block grid.
    let dir = tmp("steady");
    let plan = tiny_with(&dir, "[0.0]", "shear_time_s = 0.12\nsteady_state = true\naverage_duration_s = 0.03\nsteady_block_s = 0.01\nsteady_torque_tol = 1e-12\nsteady_band_tol_d = 1e-12\n");
    let r = finished(run(&plan, &RunOptions::default(), &mut Silent).unwrap());
    let v = &r.volumes[0];
    assert_eq!(v.steady_detected, Some(false));
    // Event times sit on the step grid (dt = 2.45e-5 s): within a few steps.
    assert!((v.window[0] - 0.09).abs() < 1e-4 && (v.window[1] - 0.12).abs() < 1e-4, "{:?}", v.window);
    // Blocks of 0.01 s over the whole 0.12 s; torque resists the rotation.
    assert_eq!(v.blocks.len(), 12);
    assert!((v.blocks[11].t_end - 0.12).abs() < 1e-4);
    assert!(v.blocks.iter().all(|b| b.torque != 0.0), "the walls must feel a torque");
    // 3 window blocks of one snapshot each (0.10, 0.11, 0.12 s) whose merge is the window's accumulator.
    assert_eq!(v.window_blocks.len(), 3);
    assert_eq!(v.accumulator.snapshots(), 3);
    let mut m = v.window_blocks[0].clone();
    for b in &v.window_blocks[1..] {
        m.merge(b).unwrap();
    }
    let (fa, fb) = (m.finish().unwrap(), v.accumulator.finish().unwrap());
    for (x, y) in fa.solid_fraction.iter().zip(&fb.solid_fraction) {
        assert!((x - y).abs() <= 1e-12 * y.abs().max(1e-300), "{x} vs {y}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn finished_volumes_are_reused_and_side_by_side_is_bitwise_sequential() {
    let (a_dir, b_dir) = (tmp("seq"), tmp("sbs"));
    let seq = tiny_with(&a_dir, "[0.0, 42.0]", "average_from_s = 0.02\nvolumes_side_by_side = false\n");
    let sbs = tiny_with(&b_dir, "[0.0, 42.0]", "average_from_s = 0.02\nvolumes_side_by_side = true\n");
    let a = finished(run(&seq, &RunOptions::default(), &mut Silent).unwrap());
    let b = finished(run(&sbs, &RunOptions::default(), &mut Silent).unwrap());
    assert!(!a.side_by_side && b.side_by_side);
    for (x, y) in a.volumes.iter().zip(&b.volumes) {
        assert_eq!(x.final_state_hash, y.final_state_hash, "V_b = {} nl", x.bridge_volume_nl);
        assert!(x.accumulator == y.accumulator);
    }
    // A volume added to the scene: only it runs, the others are reused bit for bit.
    let more = tiny_with(&a_dir, "[0.0, 42.0, 4.2]", "average_from_s = 0.02\nvolumes_side_by_side = false\n");
    let c = finished(run(&more, &RunOptions::default(), &mut Silent).unwrap());
    assert_eq!(c.reused, vec![true, true, false]);
    assert!(c.fill_cached);
    for (x, y) in a.volumes.iter().zip(&c.volumes) {
        assert_eq!(x.final_state_hash, y.final_state_hash);
    }
    // A changed shear setting invalidates every volume (but not the packing).
    let longer = tiny_with(&a_dir, "[0.0, 42.0, 4.2]", "shear_time_s = 0.05\naverage_from_s = 0.02\nvolumes_side_by_side = false\n");
    let d = finished(run(&longer, &RunOptions::default(), &mut Silent).unwrap());
    assert_eq!(d.reused, vec![false, false, false]);
    assert!(d.fill_cached);
    let _ = std::fs::remove_dir_all(a_dir);
    let _ = std::fs::remove_dir_all(b_dir);
}
