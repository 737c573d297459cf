//! The protocol of SPEC section 2: build the rough walls, fill and settle
//! (cached), then shear once per bridge volume with snapshots inside the
//! averaging window fed to the coarse-graining accumulator and the surface
//! profile. Periodic checkpoints make the run resumable bit-identically.
//!
//! Life of a run (all in simulated time, integer step counts so that event
//! times never drift):
//! 1. Fill: walls (all fixed while settling) + random loose particles, dry law,
//!    at the fill time step, until the settling criterion holds (see
//!    [`crate::config::RunControl`]). The settled particle list is cached
//!    under a hash of everything it depends on (geometry, material, count,
//!    seed, fill time step, settling criterion), not of the bridge volumes or
//!    shear settings.
//! 2. For each bridge volume: a fresh simulation from the settled list with
//!    the rotating walls switched on (dry law for V_b = 0, wet law otherwise).
//!    Snapshots every `snapshot_interval_s` feed a per-block surface profile
//!    and wall torque (the steady-state test and its report) and, inside the
//!    averaging window, the accumulator. The window is fixed
//!    ([average_from_s, average_to_s]) or starts at the detected steady state
//!    and lasts `average_duration_s`. Tangential spring history of the
//!    settled packing is not carried over (each volume starts alike).
//! 3. Each finished volume is written to `volumes/vb<V>nl.json` with a hash
//!    of everything it depends on ([`Plan::volume_key`]); later runs reuse it,
//!    so editing a scene recomputes only what the edit touched. Volumes still
//!    to run go side by side, one thread pool each, or one after another.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use flowrule_cg::{Accumulator, CgConfig, ContactSample, Fields, ParticleSample, Snapshot};
use flowrule_dem::{Config as DemConfig, ContactLaw, DryLaw, Kind, Particle, Simulation, State, Vec3, WetLaw, NANOLITRE};
use serde::{Deserialize, Serialize};

use crate::config::{Derived, Scene, SceneError, GRAVITY};
use crate::geometry::{self, Role};
use crate::hash::{fnv1a, hash_of};
use crate::progress::{Phase, Progress};
use crate::shear_zone::SurfaceProfile;

/// Errors while running (after validation).
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error("filling: {0}")]
    Fill(#[from] geometry::FillError),
    #[error("DEM engine: {0}")]
    Dem(#[from] flowrule_dem::DemError),
    #[error("coarse-graining: {0}")]
    Cg(#[from] flowrule_cg::CgError),
    #[error("{path}: {message}")]
    File { path: PathBuf, message: String },
    #[error("{0}")]
    Resume(String),
}

fn file_err(path: &Path, e: impl std::fmt::Display) -> RunError {
    RunError::File { path: path.to_owned(), message: e.to_string() }
}

/// Writes `bytes` to `path` atomically (temporary sibling, fsync, rename).
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), RunError> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| file_err(dir, e))?;
    flowrule_fs::write_atomic(path, bytes).map_err(|e| file_err(path, e))
}

/// A validated scene with everything derived from it.
#[derive(Debug, Clone)]
pub struct Plan {
    pub scene: Scene,
    pub derived: Derived,
    /// Coarse-graining layout in SI units.
    pub cg: CgConfig,
    /// Hash of the whole scene (tags checkpoints and the samples table).
    pub scene_hash: String,
    /// Hash of what the settled packing depends on (cache key).
    pub fill_hash: String,
    pub out_dir: PathBuf,
    pub cache_dir: PathBuf,
}

#[derive(Serialize)]
struct FillKey<'a> {
    cell: &'a crate::config::Cell,
    material: &'a crate::config::Material,
    particles: u64,
    seed: u64,
    dt: f64,
    settle: (f64, f64, f64),
    layout: u32,
}

/// Version of the wall/fill layout code; bump when geometry.rs changes what it builds.
const LAYOUT_VERSION: u32 = 2;
/// Version of the shear protocol; bump when `shear` changes what it computes.
const VOLUME_VERSION: u32 = 2;

impl Plan {
    /// Validates `scene` (read from `path`) and derives the run plan. Nothing is written.
    pub fn new(scene: Scene, path: &Path) -> Result<Plan, SceneError> {
        let derived = scene.validate(path)?;
        let cg = scene.cg.to_cg_config(&derived, scene.cell.sector_deg).map_err(|problems| SceneError::Invalid { path: path.to_owned(), problems })?;
        let scene_hash = hash_of(&scene);
        let r = &scene.run;
        let fill_hash = hash_of(&FillKey {
            cell: &scene.cell,
            material: &scene.material,
            particles: derived.particles,
            seed: r.seed,
            dt: derived.fill_dt,
            settle: (r.settle_kinetic_energy, r.settle_min_s, r.settle_max_s),
            layout: LAYOUT_VERSION,
        });
        let out_dir = scene.output_dir();
        let cache_dir = scene.fill_cache_dir();
        Ok(Plan { scene, derived, cg, scene_hash, fill_hash, out_dir, cache_dir })
    }

    /// Path of the checkpoint file.
    pub fn checkpoint_path(&self) -> PathBuf {
        self.out_dir.join("checkpoint.json")
    }

    /// Path of the cached settled packing.
    pub fn fill_cache_path(&self) -> PathBuf {
        self.cache_dir.join(format!("fill-{}.json", self.fill_hash))
    }

    /// Hash of everything a bridge volume's result depends on: the settled
    /// packing, the cell, material, wetting, time control and coarse-graining
    /// (not the other volumes, the output settings or how volumes are scheduled).
    pub fn volume_key(&self, vb_nl: f64) -> String {
        let mut run = self.scene.run.clone();
        run.volumes_side_by_side = None;
        hash_of(&(VOLUME_VERSION, &self.fill_hash, &self.scene.cell, &self.scene.material,
            self.scene.wetting.surface_tension_n_per_m, self.scene.wetting.contact_angle_deg, vb_nl.to_bits(), &run, &self.cg))
    }

    /// Finished result of bridge volume `vb_nl`.
    pub fn volume_path(&self, vb_nl: f64) -> PathBuf {
        self.out_dir.join("volumes").join(format!("vb{vb_nl}nl.json"))
    }

    fn volume_partial_path(&self, vb_nl: f64) -> PathBuf {
        self.out_dir.join("volumes").join(format!("vb{vb_nl}nl.partial.json"))
    }

    fn dem_config_dt(&self, dt: f64) -> DemConfig {
        let c = DemConfig::new(dt);
        if self.derived.periodic { c.with_sector(self.derived.sector) } else { c }
    }

    fn dem_config(&self) -> DemConfig {
        self.dem_config_dt(self.derived.dt)
    }

    fn material(&self) -> flowrule_dem::Material {
        let m = &self.scene.material;
        flowrule_dem::Material {
            density: m.density_kg_m3,
            kn: m.kn_n_per_m,
            kt: m.kt_n_per_m,
            gamma_n: m.gamma_n_kg_s,
            gamma_t: m.gamma_t_kg_s,
            mu: m.friction,
            surface_tension: self.scene.wetting.surface_tension_n_per_m,
            contact_angle: self.derived.contact_angle,
        }
    }

    fn steps(&self, t: f64) -> u64 {
        (t / self.derived.dt).round() as u64
    }
}

/// The settled packing: all particles (walls fixed) and what each one is.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Settled {
    pub fill_hash: String,
    pub particles: Vec<Particle>,
    pub roles: Vec<Role>,
    /// Simulated settling time, s.
    pub settle_time: f64,
    /// Mean kinetic energy per flowing particle at the end, in units of m g d.
    pub kinetic_energy_ratio: f64,
    /// Whether the criterion was met (false: stopped at `settle_max_s`).
    pub converged: bool,
    /// Height of the settled bed: mean top of the highest flowing particles
    /// (top 5 %), m.
    pub bed_height: f64,
    /// Steps and wall time of the fill.
    pub steps: u64,
    pub wall_s: f64,
}

/// One block of the shear time series (steady-state test, report).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Block {
    /// End of the block, s after the start of shear.
    pub t_end: f64,
    /// Mean torque about z on the rotating walls, N·m.
    pub torque: f64,
    /// Surface shear-band centre and width from the erf fit of this block's
    /// surface profile, m (None: too few samples).
    pub r_c: Option<f64>,
    pub w: Option<f64>,
}

/// What one bridge-volume run produced; stored in `volumes/` of the output
/// directory and reused by later runs whose [`Plan::volume_key`] matches.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct VolumeDone {
    pub bridge_volume_nl: f64,
    /// Hash of everything the result depends on (see [`Plan::volume_key`]).
    pub key: String,
    pub accumulator: Accumulator,
    pub profile: SurfaceProfile,
    /// Mean torque about z on the rotating walls in the window, N·m.
    pub wall_torque: f64,
    pub steps: u64,
    pub wall_s: f64,
    /// FNV-1a hash of the bits of the final positions, velocities and spins
    /// (compares runs bit for bit).
    pub final_state_hash: String,
    /// Averaging window used, s after the start of shear.
    pub window: [f64; 2],
    /// Steady state: Some(true) detected at `window[0]`, Some(false) not
    /// detected (averaging forced to the end of the run); None: fixed window.
    pub steady_detected: Option<bool>,
    /// Torque and band centre per block of the whole shear run.
    pub blocks: Vec<Block>,
    /// The averaging window's accumulator cut into blocks (their merge is
    /// `accumulator`): shorter windows for the speed-against-error study.
    pub window_blocks: Vec<Accumulator>,
    /// Threads this volume ran on.
    pub threads: usize,
}

/// One bridge-volume run in progress.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(bound(serialize = "H: Serialize", deserialize = "H: serde::de::DeserializeOwned"))]
pub struct VolumeRun<H> {
    pub index: usize,
    /// The engine state (None while the run is live in memory).
    pub state: Option<State<H>>,
    /// Created at the first snapshot (an empty accumulator holds ±∞ times, which JSON cannot carry).
    pub accumulator: Option<Accumulator>,
    pub profile: SurfaceProfile,
    /// Shear steps done.
    pub step: u64,
    /// Next snapshot index k (time phase + k · interval).
    pub next_snapshot: u64,
    pub torque_sum: f64,
    pub torque_samples: u64,
    pub wall_s: f64,
    /// Surface profile, torque sum and samples of the block in progress.
    pub block_profile: SurfaceProfile,
    pub block_torque: (f64, u64),
    pub blocks: Vec<Block>,
    /// Averaging window in steps [start, end] once known.
    pub avg: Option<(u64, u64)>,
    pub steady_detected: Option<bool>,
    /// Window accumulator of the block in progress, and the finished ones.
    pub block_acc: Option<Accumulator>,
    pub window_blocks: Vec<Accumulator>,
}

type DryH = <DryLaw as ContactLaw>::History;
type WetH = <WetLaw as ContactLaw>::History;

/// What a checkpoint holds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub enum Stage {
    /// Filling in progress: the dry state, the roles, wall time so far.
    Filling { state: State<DryH>, roles: Vec<Role>, wall_s: f64 },
    /// Shearing a dry volume.
    Dry(VolumeRun<DryH>),
    /// Shearing a wet volume.
    Wet(VolumeRun<WetH>),
    /// Between stages (or all done).
    Idle,
}

/// The fill checkpoint (`checkpoint.json`); each volume checkpoints into
/// `volumes/vb<V>nl.partial.json` on its own so volumes can run side by side.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Checkpoint {
    pub scene_hash: String,
    pub stage: Stage,
    /// Bridge volumes finished (nl), for people reading the file.
    pub done: Vec<f64>,
}

/// A volume's checkpoint.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct VolumeCheckpoint {
    key: String,
    stage: Stage,
}

/// Options of a run.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Continue from the checkpoints in the output directory if there are any.
    pub resume: bool,
    /// Stop (as if killed) once this many steps have been taken in this process;
    /// for testing resume. The checkpoint on disk is whatever was written last.
    /// Volumes run one after another when this is set.
    pub stop_after_steps: Option<u64>,
}

/// Result of a finished run.
#[derive(Debug, Clone)]
pub struct RunResult {
    pub settled: Settled,
    pub volumes: Vec<VolumeDone>,
    /// Whether the fill came from the cache.
    pub fill_cached: bool,
    /// Per volume: whether it was reused from an earlier run (not simulated now).
    pub reused: Vec<bool>,
    /// Whether the volumes simulated now ran side by side.
    pub side_by_side: bool,
    /// Particle count (flowing, walls).
    pub flowing: usize,
    pub walls: usize,
    /// Particle-steps of the fill and all volumes (whether cached or not).
    pub particle_steps: u64,
}

impl RunResult {
    /// Coarse-grained fields of each volume, with the scene's d and ρ_P.
    pub fn fields(&self, plan: &Plan) -> Result<Vec<(f64, Fields)>, RunError> {
        let d = 2.0 * plan.derived.radius;
        let rho = plan.scene.material.density_kg_m3;
        self.volumes.iter().map(|v| Ok((v.bridge_volume_nl, v.accumulator.finish_with(d, rho)?))).collect()
    }
}

/// How a run ended.
#[derive(Debug)]
pub enum Outcome {
    Finished(Box<RunResult>),
    /// Stopped by `stop_after_steps`.
    Stopped { steps: u64 },
}

fn v3(a: [f64; 3]) -> Vec3 {
    Vec3::new(a[0], a[1], a[2])
}
fn arr(v: Vec3) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// Hash of the bits of positions, velocities and spins.
pub fn state_hash<L: ContactLaw>(sim: &Simulation<L>) -> String {
    let mut bytes = Vec::with_capacity(sim.len() * 72);
    for arrs in [sim.positions(), sim.velocities(), sim.spins()] {
        for v in arrs {
            for c in [v.x, v.y, v.z] {
                bytes.extend_from_slice(&c.to_bits().to_le_bytes());
            }
        }
    }
    format!("{:016x}", fnv1a(&bytes))
}

/// Converts the engine state to a coarse-graining snapshot.
pub fn snapshot<L: ContactLaw>(sim: &Simulation<L>, roles: &[Role], time: f64) -> Snapshot {
    let (pos, vel, rad, mass) = (sim.positions(), sim.velocities(), sim.radii(), sim.masses());
    let particles = (0..sim.len())
        .map(|i| ParticleSample { position: arr(pos[i]), velocity: arr(vel[i]), radius: rad[i], mass: mass[i], wall: roles[i] != Role::Free })
        .collect();
    let contacts = sim
        .contacts()
        .filter(|c| roles[c.i] == Role::Free || roles[c.j] == Role::Free)
        .map(|c| ContactSample {
            i: c.i,
            j: c.j,
            force: arr(c.force),
            branch: arr(c.branch),
            contact_point: arr(c.point),
            mechanical: c.mechanical,
            wet: c.bridge,
        })
        .collect();
    Snapshot { time, particles, contacts }
}

fn free_arrays<L: ContactLaw>(sim: &Simulation<L>, roles: &[Role]) -> (Vec<[f64; 3]>, Vec<[f64; 3]>, Vec<f64>) {
    let (mut p, mut v, mut r) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..sim.len() {
        if roles[i] == Role::Free {
            p.push(arr(sim.positions()[i]));
            v.push(arr(sim.velocities()[i]));
            r.push(sim.radii()[i]);
        }
    }
    (p, v, r)
}

struct Ctx<'a> {
    plan: &'a Plan,
    opts: &'a RunOptions,
    progress: &'a mut (dyn Progress + Send),
    /// Steps taken in this process (all volumes), for `stop_after_steps`.
    steps_this_process: &'a AtomicU64,
}

impl Ctx<'_> {
    /// Steps to take now: at most `n`, less if the stop-after budget ends first.
    fn budget(&self, n: u64) -> Option<u64> {
        let done = self.steps_this_process.load(Ordering::Relaxed);
        match self.opts.stop_after_steps {
            Some(lim) if done >= lim => None,
            Some(lim) => Some(n.min(lim - done)),
            None => Some(n),
        }
    }

    fn took(&self, k: u64) {
        self.steps_this_process.fetch_add(k, Ordering::Relaxed);
    }
}

fn save_json<T: Serialize>(path: &Path, value: &T) -> Result<(), RunError> {
    let bytes = serde_json::to_vec(value).map_err(|e| file_err(path, e))?;
    atomic_write(path, &bytes)
}

/// Mean top z of the highest 5 % of flowing particles, m.
fn bed_height(parts: &[Particle], roles: &[Role]) -> f64 {
    let mut tops: Vec<f64> = parts.iter().zip(roles).filter(|(_, r)| **r == Role::Free).map(|(p, _)| p.position.z + p.radius).collect();
    if tops.is_empty() {
        return 0.0;
    }
    tops.sort_by(|a, b| b.total_cmp(a));
    let k = (tops.len() / 20).max(1);
    tops[..k].iter().sum::<f64>() / k as f64
}

/// Runs the whole protocol. `progress` receives status updates.
pub fn run(plan: &Plan, opts: &RunOptions, progress: &mut (dyn Progress + Send)) -> Result<Outcome, RunError> {
    std::fs::create_dir_all(&plan.out_dir).map_err(|e| file_err(&plan.out_dir, e))?;
    let ck_path = plan.checkpoint_path();
    let mut stage = Stage::Idle;
    if opts.resume {
        match std::fs::read(&ck_path) {
            Ok(bytes) => {
                let c: Checkpoint = serde_json::from_slice(&bytes).map_err(|e| file_err(&ck_path, format!("unreadable checkpoint: {e}")))?;
                if c.scene_hash != plan.scene_hash {
                    return Err(RunError::Resume(format!(
                        "{} belongs to a different scene (hash {} vs {}): the scene file changed since; run without --resume to start over",
                        ck_path.display(), c.scene_hash, plan.scene_hash)));
                }
                progress.message(&format!("resuming from {}", ck_path.display()));
                stage = c.stage;
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => progress.message("no checkpoint to resume from: starting fresh"),
            Err(e) => return Err(file_err(&ck_path, e)),
        }
    }
    let steps = AtomicU64::new(0);
    let stopped = |steps: &AtomicU64| Ok(Outcome::Stopped { steps: steps.load(Ordering::Relaxed) });

    // 1. Fill (cached).
    let cache = plan.fill_cache_path();
    let (settled, fill_cached) = match std::fs::read(&cache) {
        Ok(bytes) if !matches!(stage, Stage::Filling { .. }) => {
            let s: Settled = serde_json::from_slice(&bytes).map_err(|e| file_err(&cache, format!("unreadable fill cache (delete it): {e}")))?;
            if s.fill_hash != plan.fill_hash {
                return Err(file_err(&cache, "fill cache holds another packing (delete it)"));
            }
            progress.message(&format!("settled packing from cache {}", cache.display()));
            (s, true)
        }
        _ => {
            let mut cx = Ctx { plan, opts, progress: &mut *progress, steps_this_process: &steps };
            match fill(&mut cx, stage)? {
                Some(s) => {
                    save_json(&cache, &s)?;
                    (s, false)
                }
                None => return stopped(&steps),
            }
        }
    };

    // 2. One shear run per bridge volume: reuse finished ones, run the rest.
    let volumes = plan.scene.wetting.bridge_volumes_nl.clone();
    let mut done: Vec<Option<VolumeDone>> = vec![None; volumes.len()];
    let mut reused = vec![false; volumes.len()];
    for (i, &vb) in volumes.iter().enumerate() {
        let path = plan.volume_path(vb);
        if let Ok(bytes) = std::fs::read(&path) {
            match serde_json::from_slice::<VolumeDone>(&bytes) {
                Ok(v) if v.key == plan.volume_key(vb) => {
                    progress.message(&format!("V_b = {vb} nl: reusing the finished run in {}", path.display()));
                    done[i] = Some(v);
                    reused[i] = true;
                }
                Ok(_) => progress.message(&format!("V_b = {vb} nl: {} is from other settings: running again", path.display())),
                Err(e) => progress.message(&format!("V_b = {vb} nl: {} unreadable ({e}): running again", path.display())),
            }
        }
    }
    let pending: Vec<usize> = (0..volumes.len()).filter(|&i| done[i].is_none()).collect();
    let cores = rayon::current_num_threads().max(1);
    let side_by_side = opts.stop_after_steps.is_none()
        && pending.len() >= 2
        && plan.scene.run.volumes_side_by_side.unwrap_or(cores >= 2);
    let workers = if side_by_side { pending.len().min(cores) } else { 1 };
    let threads = (cores / workers).max(1);
    if !pending.is_empty() {
        progress.message(&format!(
            "{} volume(s) to run {}: {workers} at a time on {threads} thread(s) each",
            pending.len(), if side_by_side { "side by side" } else { "one after another" }));
    }
    let next = AtomicUsize::new(0);
    let shared = Mutex::new(Shared { inner: &mut *progress, phases: vec![None; workers] });
    let results: Mutex<Vec<(usize, Result<Option<VolumeDone>, RunError>)>> = Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for slot in 0..workers {
            let (next, shared, results, pending, steps, settled) = (&next, &shared, &results, &pending, &steps, &settled);
            scope.spawn(move || {
                let pool = match rayon::ThreadPoolBuilder::new().num_threads(threads).build() {
                    Ok(p) => p,
                    Err(e) => {
                        results.lock().unwrap_or_else(|p| p.into_inner()).push((usize::MAX, Err(RunError::Resume(format!("thread pool: {e}")))));
                        return;
                    }
                };
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&index) = pending.get(k) else { break };
                    let mut prog = Slot { shared, slot };
                    let mut cx = Ctx { plan, opts, progress: &mut prog, steps_this_process: steps };
                    let r = pool.install(|| run_volume(&mut cx, settled, index, threads));
                    let failed = !matches!(r, Ok(Some(_)));
                    results.lock().unwrap_or_else(|p| p.into_inner()).push((index, r));
                    if failed {
                        // Stop handing out work; the other workers finish what they hold.
                        next.store(usize::MAX / 2, Ordering::Relaxed);
                        break;
                    }
                }
            });
        }
    });
    drop(shared);
    let mut first_err = None;
    let mut any_stopped = false;
    for (index, r) in results.into_inner().unwrap_or_else(|p| p.into_inner()) {
        match r {
            Ok(Some(v)) => done[index] = Some(v),
            Ok(None) => any_stopped = true,
            Err(e) => {
                first_err.get_or_insert(e);
            }
        }
    }
    if let Some(e) = first_err {
        return Err(e);
    }
    let finished: Vec<f64> = done.iter().flatten().map(|v| v.bridge_volume_nl).collect();
    save_json(&ck_path, &Checkpoint { scene_hash: plan.scene_hash.clone(), stage: Stage::Idle, done: finished })?;
    if any_stopped || done.iter().any(|d| d.is_none()) {
        return stopped(&steps);
    }
    let volumes: Vec<VolumeDone> = done.into_iter().flatten().collect();
    let walls = settled.roles.iter().filter(|r| **r != Role::Free).count();
    let n = settled.roles.len() as u64;
    let particle_steps = n * (settled.steps + volumes.iter().map(|v| v.steps).sum::<u64>());
    Ok(Outcome::Finished(Box::new(RunResult {
        flowing: settled.roles.len() - walls,
        walls,
        settled,
        volumes,
        fill_cached,
        reused,
        side_by_side,
        particle_steps,
    })))
}

/// Progress of volumes running side by side, merged into one line: the
/// slowest volume's simulated time, the particles of all of them.
struct Shared<'a> {
    inner: &'a mut (dyn Progress + Send),
    /// One slot per worker; a single worker passes its phases straight through.
    phases: Vec<Option<Phase>>,
}

struct Slot<'a, 'b> {
    shared: &'a Mutex<Shared<'b>>,
    slot: usize,
}

impl Progress for Slot<'_, '_> {
    fn update(&mut self, p: &Phase) {
        let mut sh = self.shared.lock().unwrap_or_else(|e| e.into_inner());
        if sh.phases.len() == 1 {
            sh.inner.update(p);
            return;
        }
        sh.phases[self.slot] = Some(p.clone());
        let active: Vec<&Phase> = sh.phases.iter().flatten().collect();
        let slowest = active.iter().min_by(|a, b| (a.t / a.t_end).total_cmp(&(b.t / b.t_end))).copied().cloned();
        let Some(slowest) = slowest else { return };
        let merged = Phase {
            label: format!("shear, {} volumes side by side", active.len()),
            t: slowest.t,
            t_end: slowest.t_end,
            particles: active.iter().map(|q| q.particles).sum(),
            dt: slowest.dt,
            note: active.iter().map(|q| format!("{} at {:.2} s", q.label.split(" (").next().unwrap_or(""), q.t)).collect::<Vec<_>>().join(", "),
        };
        sh.inner.update(&merged);
    }
    fn message(&mut self, msg: &str) {
        self.shared.lock().unwrap_or_else(|e| e.into_inner()).inner.message(msg);
    }
    fn finish_phase(&mut self) {
        let mut sh = self.shared.lock().unwrap_or_else(|e| e.into_inner());
        sh.phases[self.slot] = None;
        if sh.phases.len() == 1 || sh.phases.iter().all(|p| p.is_none()) {
            sh.inner.finish_phase();
        }
    }
}

/// Runs (or resumes) bridge volume `index` and stores its result.
fn run_volume(cx: &mut Ctx, settled: &Settled, index: usize, threads: usize) -> Result<Option<VolumeDone>, RunError> {
    let plan = cx.plan;
    let vb = plan.scene.wetting.bridge_volumes_nl[index];
    let key = plan.volume_key(vb);
    let partial = plan.volume_partial_path(vb);
    let mut stage = Stage::Idle;
    if cx.opts.resume {
        if let Ok(bytes) = std::fs::read(&partial) {
            let c: VolumeCheckpoint = serde_json::from_slice(&bytes).map_err(|e| file_err(&partial, format!("unreadable checkpoint: {e}")))?;
            if c.key == key {
                cx.progress.message(&format!("V_b = {vb} nl: resuming from {}", partial.display()));
                stage = c.stage;
            }
        }
    }
    let done = if vb == 0.0 {
        let resume = match stage {
            Stage::Dry(r) if r.index == index => Some(r),
            _ => None,
        };
        shear(cx, settled, index, plan.material().dry_law(), resume, Stage::Dry, &key, threads)?
    } else {
        let resume = match stage {
            Stage::Wet(r) if r.index == index => Some(r),
            _ => None,
        };
        shear(cx, settled, index, plan.material().wet_law(vb * NANOLITRE), resume, Stage::Wet, &key, threads)?
    };
    if let Some(d) = &done {
        save_json(&plan.volume_path(vb), d)?;
        let _ = std::fs::remove_file(&partial);
    }
    Ok(done)
}

/// Chunk of steps between progress reports and stop checks (≈ 2 ms simulated).
fn chunk(dt: f64) -> u64 {
    ((2e-3 / dt).round() as u64).max(1)
}

fn fill(cx: &mut Ctx, stage: Stage) -> Result<Option<Settled>, RunError> {
    let plan = cx.plan;
    let g = &plan.derived;
    let rc = &plan.scene.run;
    let dt = g.fill_dt;
    let steps = |t: f64| (t / dt).round() as u64;
    let (mut sim, roles, mut wall_s) = match stage {
        Stage::Filling { state, roles, wall_s } => (Simulation::from_state(plan.material().dry_law(), state)?, roles, wall_s),
        _ => {
            let walls = geometry::walls(g);
            let (free, _) = geometry::fill(g, plan.scene.material.polydispersity, rc.seed)?;
            let mut parts = Vec::with_capacity(walls.len() + free.len());
            let mut roles = Vec::with_capacity(parts.capacity());
            for p in walls.iter().chain(free.iter()) {
                // Everything rests while settling.
                let q = if p.role == Role::Free { Particle::free(v3(p.pos), p.radius, plan.scene.material.density_kg_m3) } else { Particle::fixed(v3(p.pos), p.radius, plan.scene.material.density_kg_m3) };
                parts.push(q);
                roles.push(p.role);
            }
            cx.progress.message(&format!("filling: {} flowing + {} wall particles, dt = t_c/{:.0}", free.len(), walls.len(), g.contact_time / dt));
            (Simulation::new(&parts, plan.dem_config_dt(dt), plan.material().dry_law())?, roles, 0.0)
        }
    };
    let n_free = roles.iter().filter(|r| **r == Role::Free).count().max(1) as f64;
    let ke_unit = g.mass * GRAVITY * 2.0 * g.radius;
    let max_steps = steps(rc.settle_max_s);
    let min_steps = steps(rc.settle_min_s);
    let ck_every = steps(rc.checkpoint_interval_s).max(1);
    let t0 = Instant::now();
    let wall0 = wall_s;
    let ck_path = plan.checkpoint_path();
    let ratio = loop {
        let done = sim.steps();
        let ratio = sim.kinetic_energy() / n_free / ke_unit;
        if (done >= min_steps && ratio < rc.settle_kinetic_energy) || done >= max_steps {
            break ratio;
        }
        let want = chunk(dt).min(max_steps - done);
        // Land exactly on checkpoint steps.
        let want = want.min(ck_every - done % ck_every);
        let Some(k) = cx.budget(want) else { return Ok(None) };
        if k == 0 {
            return Ok(None);
        }
        sim.step(k as usize);
        cx.took(k);
        wall_s = wall0 + t0.elapsed().as_secs_f64();
        cx.progress.update(&Phase {
            label: "fill".into(),
            t: sim.time(),
            t_end: rc.settle_max_s,
            particles: sim.len(),
            dt,
            note: format!("KE/(N m g d) = {ratio:.2e} (target {:.0e})", rc.settle_kinetic_energy),
        });
        if sim.steps() % ck_every == 0 {
            let stage = Stage::Filling { state: sim.state().clone(), roles: roles.clone(), wall_s };
            save_json(&ck_path, &Checkpoint { scene_hash: plan.scene_hash.clone(), stage, done: vec![] })?;
        }
    };
    let converged = ratio < rc.settle_kinetic_energy;
    cx.progress.finish_phase();
    if !converged {
        cx.progress.message(&format!(
            "warning: settling stopped at settle_max_s = {} s with KE/(N m g d) = {ratio:.2e} above run.settle_kinetic_energy = {:.1e}",
            rc.settle_max_s, rc.settle_kinetic_energy));
    }
    let particles = sim.particles();
    // Any flowing particle outside the cell means a hole in the walls.
    let lost = particles.iter().zip(&roles).filter(|(p, r)| {
        **r == Role::Free && (p.position.z < -g.radius || p.position.x.hypot(p.position.y) > g.r_outer + 2.0 * g.radius)
    }).count();
    if lost > 0 {
        return Err(RunError::Resume(format!("{lost} particle(s) left the cell while settling (hole in the rough walls?)")));
    }
    let settled = Settled {
        fill_hash: plan.fill_hash.clone(),
        bed_height: bed_height(&particles, &roles),
        particles,
        roles,
        settle_time: sim.time(),
        kinetic_energy_ratio: ratio,
        converged,
        steps: sim.steps(),
        wall_s,
    };
    cx.progress.message(&format!(
        "settled after {:.3} s: KE/(N m g d) = {:.2e}, bed height {:.2} mm (nominal {:.2} mm at φ = 0.6)",
        settled.settle_time, ratio, settled.bed_height * 1e3, g.fill_height * 1e3));
    Ok(Some(settled))
}

/// Whether the last four blocks show a stationary torque and band centre:
/// the means of blocks (k−3, k−2) and (k−1, k) agree within the tolerances.
pub fn is_steady(blocks: &[Block], torque_tol: f64, band_tol: f64) -> bool {
    let n = blocks.len();
    if n < 4 {
        return false;
    }
    let (a, b) = (&blocks[n - 4..n - 2], &blocks[n - 2..]);
    let mean = |x: &[Block], f: &dyn Fn(&Block) -> Option<f64>| -> Option<f64> {
        let v: Option<Vec<f64>> = x.iter().map(f).collect();
        v.map(|v| v.iter().sum::<f64>() / v.len() as f64)
    };
    let (ta, tb) = (mean(a, &|k| Some(k.torque)).unwrap_or(0.0), mean(b, &|k| Some(k.torque)).unwrap_or(0.0));
    let (Some(ra), Some(rb)) = (mean(a, &|k| k.r_c), mean(b, &|k| k.r_c)) else { return false };
    tb != 0.0 && (tb - ta).abs() <= torque_tol * tb.abs() && (rb - ra).abs() <= band_tol
}

#[allow(clippy::too_many_arguments)]
fn shear<L: ContactLaw>(
    cx: &mut Ctx,
    settled: &Settled,
    index: usize,
    law: L,
    resume: Option<VolumeRun<L::History>>,
    wrap: fn(VolumeRun<L::History>) -> Stage,
    key: &str,
    threads: usize,
) -> Result<Option<VolumeDone>, RunError> {
    let plan = cx.plan;
    let g = &plan.derived;
    let rc = &plan.scene.run;
    let vb = plan.scene.wetting.bridge_volumes_nl[index];
    let roles = &settled.roles;
    let nb = ((g.r_outer - g.r_inner) / (2.0 * g.radius)).round().max(3.0) as usize;
    let new_profile = || SurfaceProfile::new(g.r_inner, g.r_outer, nb, 3.0 * g.radius);
    let (mut sim, mut vr) = match resume {
        Some(mut vr) => {
            let state = vr.state.take().ok_or_else(|| RunError::Resume("checkpoint of a shear run without engine state".into()))?;
            (Simulation::from_state(law, state)?, vr)
        }
        None => {
            let parts: Vec<Particle> = settled.particles.iter().zip(roles).map(|(p, r)| {
                let mut q = *p;
                q.kind = match r {
                    Role::Free => Kind::Free,
                    Role::Fixed => Kind::Fixed,
                    Role::Rotating => Kind::Kinematic { omega: g.omega },
                };
                if *r != Role::Free {
                    q.velocity = Vec3::ZERO;
                    q.spin = Vec3::ZERO;
                }
                q
            }).collect();
            let sim = Simulation::new(&parts, plan.dem_config(), law)?;
            let avg = if g.steady.is_none() { Some((plan.steps(g.window.0), plan.steps(g.window.1))) } else { None };
            let vr = VolumeRun {
                index,
                state: None,
                accumulator: None,
                profile: new_profile(),
                step: 0,
                next_snapshot: 0,
                torque_sum: 0.0,
                torque_samples: 0,
                wall_s: 0.0,
                block_profile: new_profile(),
                block_torque: (0.0, 0),
                blocks: vec![],
                avg,
                steady_detected: None,
                block_acc: None,
                window_blocks: vec![],
            };
            (sim, vr)
        }
    };
    let total = plan.steps(rc.shear_time_s);
    // Snapshots on one grid from the start of shear, through the window start
    // when it is fixed: profiles for the steady-state test, and the window's averages.
    let phase = if g.steady.is_none() { g.window.0 % rc.snapshot_interval_s } else { rc.snapshot_interval_s };
    let snap_step = |k: u64| plan.steps(phase + k as f64 * rc.snapshot_interval_s);
    let block = plan.steps(g.steady.map_or(0.5, |s| s.block)).max(1);
    let ck_every = plan.steps(rc.checkpoint_interval_s).max(1);
    let vtu_every = plan.steps(plan.scene.output.vtu_interval_s).max(1);
    let partial = plan.volume_partial_path(vb);
    let t0 = Instant::now();
    let wall0 = vr.wall_s;
    let label = format!("shear V_b = {vb} nl ({}/{})", index + 1, plan.scene.wetting.bridge_volumes_nl.len());
    let end = |vr: &VolumeRun<L::History>| vr.avg.map_or(total, |a| a.1);
    loop {
        // Events at the current step (after it has been reached).
        let in_window = |vr: &VolumeRun<L::History>| vr.avg.is_some_and(|(a, b)| vr.step >= a && vr.step <= b);
        if vr.step == snap_step(vr.next_snapshot) {
            let (p, v, r) = free_arrays(&sim, roles);
            vr.block_profile.add(&p, &v, &r, g.omega);
            if in_window(&vr) {
                let t = vr.step as f64 * g.dt;
                let snap = snapshot(&sim, roles, t);
                for acc in [&mut vr.accumulator, &mut vr.block_acc] {
                    match acc.as_mut() {
                        Some(a) => a.add(&snap)?,
                        None => {
                            let mut a = Accumulator::new(plan.cg.clone())?;
                            a.add(&snap)?;
                            *acc = Some(a);
                        }
                    }
                }
                vr.profile.add(&p, &v, &r, g.omega);
            }
            vr.next_snapshot += 1;
        }
        if vr.step > 0 && (vr.step % block == 0 || vr.step == end(&vr)) {
            // The last block may be short (event times are rounded to steps): keep it too.
            if vr.step % block == 0 || vr.block_torque.1 > 0 {
                let pts: Vec<(f64, f64, f64)> = vr.block_profile.points().into_iter().map(|(r, y, n)| (r, y, n as f64)).collect();
                let fit = crate::shear_zone::fit_erf(&pts);
                let (ts, tn) = vr.block_torque;
                vr.blocks.push(Block { t_end: vr.step as f64 * g.dt, torque: ts / tn.max(1) as f64, r_c: fit.map(|f| f.r_c), w: fit.map(|f| f.w) });
                vr.block_profile = new_profile();
                vr.block_torque = (0.0, 0);
            }
            if let Some(a) = vr.block_acc.take() {
                vr.window_blocks.push(a);
            }
            if let (Some(st), None) = (g.steady, vr.avg) {
                let dur = plan.steps(st.duration);
                let steady = is_steady(&vr.blocks, st.torque_tol, st.band_tol);
                // Too late to wait for another block: average over the end of the run.
                let forced = !steady && vr.step + block + dur > total;
                if steady || forced {
                    vr.avg = Some((vr.step, (vr.step + dur).min(total)));
                    vr.steady_detected = Some(steady);
                    let t = vr.step as f64 * g.dt;
                    cx.progress.message(&if steady {
                        format!("V_b = {vb} nl: steady at t = {t:.2} s (torque and band centre stationary); averaging {t:.2}..{:.2} s", t + st.duration)
                    } else {
                        format!("warning: V_b = {vb} nl: no steady state by t = {t:.2} s; averaging over the last {:.2} s anyway (raise run.shear_time_s)", st.duration)
                    });
                }
            }
        }
        if plan.scene.output.vtu && vr.step % vtu_every == 0 {
            let path = plan.out_dir.join("vtu").join(format!("vb{vb}nl_{:08}.vtu", vr.step));
            atomic_write(&path, crate::vtu::render(&sim, roles).as_bytes())?;
        }
        if vr.step > 0 && vr.step % ck_every == 0 && vr.step < end(&vr) {
            vr.wall_s = wall0 + t0.elapsed().as_secs_f64();
            let mut copy = vr.clone();
            copy.state = Some(sim.state().clone());
            save_json(&partial, &VolumeCheckpoint { key: key.to_string(), stage: wrap(copy) })?;
        }
        if vr.step >= end(&vr) {
            break;
        }
        // Next event step.
        let mut next = end(&vr).min(vr.step + chunk(g.dt));
        next = next.min(snap_step(vr.next_snapshot).max(vr.step + 1));
        next = next.min((vr.step / block + 1) * block);
        next = next.min((vr.step / ck_every + 1) * ck_every);
        if plan.scene.output.vtu {
            next = next.min((vr.step / vtu_every + 1) * vtu_every);
        }
        let Some(k) = cx.budget(next - vr.step) else { return Ok(None) };
        if k == 0 {
            return Ok(None);
        }
        sim.step(k as usize);
        vr.step += k;
        cx.took(k);
        let torque = sim.kinematic_torque_z();
        vr.block_torque.0 += torque;
        vr.block_torque.1 += 1;
        if in_window(&vr) {
            vr.torque_sum += torque;
            vr.torque_samples += 1;
        }
        cx.progress.update(&Phase {
            label: label.clone(),
            t: vr.step as f64 * g.dt,
            t_end: vr.avg.map_or(rc.shear_time_s, |a| a.1 as f64 * g.dt),
            particles: sim.len(),
            dt: g.dt,
            note: format!("{} snapshot(s)", vr.accumulator.as_ref().map_or(0, |a| a.snapshots())),
        });
    }
    cx.progress.finish_phase();
    let accumulator = vr.accumulator.take().ok_or(flowrule_cg::CgError::Empty)?;
    let (a, b) = vr.avg.unwrap_or((0, total));
    Ok(Some(VolumeDone {
        bridge_volume_nl: vb,
        key: key.to_string(),
        accumulator,
        profile: vr.profile,
        wall_torque: vr.torque_sum / vr.torque_samples.max(1) as f64,
        steps: vr.step,
        wall_s: wall0 + t0.elapsed().as_secs_f64(),
        final_state_hash: state_hash(&sim),
        window: [a as f64 * g.dt, b as f64 * g.dt],
        steady_detected: vr.steady_detected,
        blocks: vr.blocks,
        window_blocks: vr.window_blocks,
        threads,
    }))
}
