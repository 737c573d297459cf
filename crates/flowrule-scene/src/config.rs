//! The scene file (TOML): what a user writes to describe one numerical rheometer.
//!
//! Every key carries its unit in its name (`_mm`, `_s`, `_deg`, `_nl`, SI
//! otherwise as spelled out). Unknown keys are errors. [`Scene::from_toml_str`]
//! parses, [`Scene::validate`] checks every value against the physics before any
//! work starts and reports *all* problems, each naming key, value and what is
//! allowed.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// Gravity along −z, m/s² (SPEC section 2).
pub const GRAVITY: f64 = 9.81;

/// Solid fraction used to turn a fill height into a particle count and back
/// (SPEC: "210k particles at solid fraction 0.6 fill about 38 mm").
pub const FILL_SOLID_FRACTION: f64 = 0.6;

/// Stability limit on the time step, as a fraction of the contact time t_c.
/// The explicit integrator is stable for a single linear contact up to
/// dt = 2/ω0 ≈ 0.64 t_c; many simultaneous contacts, rotation and the tangential
/// spring lower that, so we allow at most t_c/10 (the usual DEM rule of thumb).
pub const MAX_DT_FRACTION_OF_TC: f64 = 0.1;

/// Minimum arc length of the sector at the inner cylinder, in particle diameters.
/// Below this a particle interacts with its own periodic image's neighbours
/// across the sector and the "sector = slice of the full cell" assumption fails.
pub const MIN_ARC_DIAMETERS: f64 = 3.0;

/// A whole scene file.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Scene name, used for the default output directory `outputs/<name>/`.
    /// Default: the file stem.
    #[serde(default)]
    pub name: Option<String>,
    /// Cell geometry.
    pub cell: Cell,
    /// Particle material (defaults: the paper's values).
    #[serde(default)]
    pub material: Material,
    /// Liquid bridges (capillary force).
    #[serde(default)]
    pub wetting: Wetting,
    /// Time control of fill and shear.
    #[serde(default)]
    pub run: RunControl,
    /// Coarse-graining bin layout over (r, z).
    #[serde(default)]
    pub cg: CgBins,
    /// What is written where.
    #[serde(default)]
    pub output: Output,
}

/// Coarse-graining bins (ring bins over r and z, see `flowrule-cg`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct CgBins {
    /// Radial bins. Default: bins of about 2 d over [r_min_mm, r_max_mm].
    #[serde(default)]
    pub n_r: Option<usize>,
    /// Vertical bins. Default: bins of about 2 d over [z_min_mm, z_max_mm].
    #[serde(default)]
    pub n_z: Option<usize>,
    /// Binned radial range, mm. Default r_inner_mm .. r_outer_mm.
    #[serde(default)]
    pub r_min_mm: Option<f64>,
    #[serde(default)]
    pub r_max_mm: Option<f64>,
    /// Binned height range above the bottom, mm. Default 0 .. fill height.
    #[serde(default)]
    pub z_min_mm: Option<f64>,
    #[serde(default)]
    pub z_max_mm: Option<f64>,
    /// Averaging kernel: "bin" (the paper's centre-in-bin, default), "gaussian" or "lucy".
    #[serde(default)]
    pub kernel: Option<String>,
    /// Kernel size, mm: standard deviation (gaussian) or support radius (lucy). Default d (gaussian), 2.5 d (lucy).
    #[serde(default)]
    pub kernel_width_mm: Option<f64>,
}

impl CgBins {
    /// The flowrule-cg layout (SI) for a validated scene, or the problems found.
    pub fn to_cg_config(&self, g: &Derived, sector_deg: f64) -> Result<flowrule_cg::CgConfig, Vec<Invalid>> {
        let mut p = Vec::new();
        let d = 2.0 * g.radius;
        let r0 = self.r_min_mm.map_or(g.r_inner, |v| v * 1e-3);
        let r1 = self.r_max_mm.map_or(g.r_outer, |v| v * 1e-3);
        let z0 = self.z_min_mm.map_or(0.0, |v| v * 1e-3);
        let z1 = self.z_max_mm.map_or(g.fill_height, |v| v * 1e-3);
        if !(r0.is_finite() && r0 >= 0.0) {
            p.push(Invalid { key: "cg.r_min_mm".into(), value: format!("{}", r0 * 1e3), allowed: "a radius >= 0 in mm".into() });
        }
        if !(r1.is_finite() && r1 > r0) {
            p.push(Invalid { key: "cg.r_max_mm".into(), value: format!("{}", r1 * 1e3), allowed: format!("a radius above cg.r_min_mm = {}", r0 * 1e3) });
        }
        if !(z0.is_finite() && z1.is_finite() && z1 > z0) {
            p.push(Invalid { key: "cg.z_max_mm".into(), value: format!("{}", z1 * 1e3), allowed: format!("a height above cg.z_min_mm = {}", z0 * 1e3) });
        }
        let n_r = self.n_r.unwrap_or_else(|| ((r1 - r0) / (2.0 * d)).round().max(1.0) as usize);
        let n_z = self.n_z.unwrap_or_else(|| ((z1 - z0) / (2.0 * d)).round().max(1.0) as usize);
        for (k, n) in [("cg.n_r", n_r), ("cg.n_z", n_z)] {
            if n == 0 || n > 100_000 {
                p.push(Invalid { key: k.into(), value: n.to_string(), allowed: "a bin count in 1..=100000".into() });
            }
        }
        let width = self.kernel_width_mm.map(|w| w * 1e-3);
        if let Some(w) = width {
            if !(w.is_finite() && w > 0.0) {
                p.push(Invalid { key: "cg.kernel_width_mm".into(), value: format!("{}", w * 1e3), allowed: "a positive length in mm".into() });
            }
        }
        let kernel = match self.kernel.as_deref().unwrap_or("bin") {
            "bin" => flowrule_cg::Kernel::Bin,
            "gaussian" => flowrule_cg::Kernel::Gaussian { width: width.unwrap_or(d) },
            "lucy" => flowrule_cg::Kernel::Lucy { cutoff: width.unwrap_or(2.5 * d) },
            other => {
                p.push(Invalid { key: "cg.kernel".into(), value: format!("{other:?}"), allowed: "\"bin\", \"gaussian\" or \"lucy\"".into() });
                flowrule_cg::Kernel::Bin
            }
        };
        if !p.is_empty() {
            return Err(p);
        }
        let mut c = flowrule_cg::CgConfig::new(r0, r1, n_r, z0, z1, n_z);
        c.sector_angle_deg = sector_deg;
        c.kernel = kernel;
        c.validate().map_err(|e| vec![Invalid { key: "cg".into(), value: "(layout)".into(), allowed: e.to_string() }])?;
        Ok(c)
    }
}

/// Geometry of the split-bottom ring shear cell (SPEC section 2).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Cell {
    /// Inner (static) cylinder radius r_i, mm. Paper: 14.7.
    #[serde(default = "d_r_inner")]
    pub r_inner_mm: f64,
    /// Split radius r_s, mm: the bottom is static for r < r_s and rotates for r > r_s. Paper: 85.
    #[serde(default = "d_r_split")]
    pub r_split_mm: f64,
    /// Outer (rotating) cylinder radius r_o, mm. Paper: 110.
    #[serde(default = "d_r_outer")]
    pub r_outer_mm: f64,
    /// Sector angle Δφ, degrees, in (0, 360]. Below 360 the φ boundaries are periodic.
    #[serde(default = "d_sector")]
    pub sector_deg: f64,
    /// Number of flowing particles. Give this or `fill_height_mm`, not both.
    #[serde(default)]
    pub particles: Option<u64>,
    /// Fill height H, mm, converted to a particle count at solid fraction 0.6.
    #[serde(default)]
    pub fill_height_mm: Option<f64>,
    /// Speed of the outer cylinder U_o, mm/s; Ω = U_o / r_o. Paper: 6.9.
    #[serde(default = "d_u_outer")]
    pub wall_speed_mm_s: f64,
    /// Height of the cylinder walls above the bottom, mm. Default: fill height + 4 d.
    #[serde(default)]
    pub wall_height_mm: Option<f64>,
}

/// Particle material and contact law parameters (SPEC section 2, paper defaults).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Material {
    /// Mean particle diameter d, mm. Paper: 2.
    #[serde(default = "d_diameter")]
    pub diameter_mm: f64,
    /// Polydispersity w: radii uniform in [R(1−w), R(1+w)], dimensionless, 0 ≤ w < 0.5. Default 0.
    #[serde(default)]
    pub polydispersity: f64,
    /// Particle density ρ_P, kg/m³. Paper: 2000.
    #[serde(default = "d_density")]
    pub density_kg_m3: f64,
    /// Normal spring stiffness k_n, N/m. Paper: 110.
    #[serde(default = "d_kn")]
    pub kn_n_per_m: f64,
    /// Tangential spring stiffness k_t, N/m. Paper: 12.
    #[serde(default = "d_kt")]
    pub kt_n_per_m: f64,
    /// Normal damping γ_n, kg/s. Paper: 2e-3.
    #[serde(default = "d_gn")]
    pub gamma_n_kg_s: f64,
    /// Tangential damping γ_t, kg/s. Paper: 0.5e-3.
    #[serde(default = "d_gt")]
    pub gamma_t_kg_s: f64,
    /// Coulomb friction coefficient μ_C, dimensionless. Paper: 0.01.
    #[serde(default = "d_mu")]
    pub friction: f64,
}

/// Capillary bridges (Willett), one shear run per bridge volume.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Wetting {
    /// Surface tension γ, N/m. Paper: 0.0206 (20.6 mN/m).
    #[serde(default = "d_gamma")]
    pub surface_tension_n_per_m: f64,
    /// Contact angle θ, degrees, 0 ≤ θ < 90. Paper: 0.
    #[serde(default)]
    pub contact_angle_deg: f64,
    /// Bridge volumes V_b, nl (1 nl = 1e-12 m³); 0 = dry. One run per value. Paper: [0, 4.2, 42].
    #[serde(default = "d_volumes")]
    pub bridge_volumes_nl: Vec<f64>,
}

/// Time control (all simulated time).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RunControl {
    /// Shear time t_end, s, counted from the start of shearing. Paper: 20.
    #[serde(default = "d_shear_time")]
    pub shear_time_s: f64,
    /// Start of the fixed averaging window, s after the start of shearing.
    /// Paper: 15 (the default when `steady_state` is off).
    #[serde(default)]
    pub average_from_s: Option<f64>,
    /// End of the averaging window, s. Default: `shear_time_s`.
    #[serde(default)]
    pub average_to_s: Option<f64>,
    /// Snapshot interval inside the window, s. Paper: 0.05.
    #[serde(default = "d_snap")]
    pub snapshot_interval_s: f64,
    /// Time step, s. Default t_c/50 (1.23e-5 s for the paper's material); at most t_c/10.
    #[serde(default)]
    pub time_step_s: Option<f64>,
    /// Time step as a fraction of the contact time, dt = t_c / N (instead of
    /// `time_step_s`), N >= 10.
    #[serde(default)]
    pub steps_per_contact_time: Option<f64>,
    /// Time step of the fill, dt = t_c / N. Default: the shear time step.
    /// Scenes that differ only in their shear time step set it alike so they
    /// share one settled packing.
    #[serde(default)]
    pub fill_steps_per_contact_time: Option<f64>,
    /// Start averaging once the flow is stationary instead of at a fixed
    /// time: the shear time is cut into blocks of `steady_block_s`; the flow
    /// is steady at the end of block k when the mean wall torque of blocks
    /// k−1, k and of blocks k−3, k−2 differ by less than `steady_torque_tol`
    /// (relative) and the surface shear-band centre R_c by less than
    /// `steady_band_tol_d` particle diameters. Averaging then runs for
    /// `average_duration_s`; `shear_time_s` is the most the run may take.
    #[serde(default)]
    pub steady_state: bool,
    /// Length of the averaging window after the detected steady state, s
    /// (steady_state only). Default 5 (the paper's 15–20 s window length).
    #[serde(default)]
    pub average_duration_s: Option<f64>,
    /// Block length of the steady-state test, s. Default 0.5.
    #[serde(default = "d_block")]
    pub steady_block_s: f64,
    /// Relative torque change allowed between consecutive 2-block means. Default 0.05.
    #[serde(default = "d_torque_tol")]
    pub steady_torque_tol: f64,
    /// Band-centre change allowed between consecutive 2-block means, in d. Default 1.
    #[serde(default = "d_band_tol")]
    pub steady_band_tol_d: f64,
    /// Run the bridge volumes side by side (one thread pool each, the cores
    /// split between them) instead of one after another with all cores.
    /// Default: side by side whenever there are at least two volumes to run
    /// and two cores, because the engine's second thread adds only ~2 %
    /// (README, DEM benchmark) while independent runs scale with the cores.
    /// Results are bit-identical either way. Not part of any cache key.
    #[serde(default)]
    pub volumes_side_by_side: Option<bool>,
    /// Checkpoint interval, s of simulated time (also written at the end of the fill
    /// and of each bridge volume). Default 0.5.
    #[serde(default = "d_ckpt")]
    pub checkpoint_interval_s: f64,
    /// Seed of the random filling (positions, radii). Same seed → same packing.
    #[serde(default = "d_seed")]
    pub seed: u64,
    /// Settling criterion: mean kinetic energy per flowing particle below this
    /// fraction of m g d (m mean mass, d mean diameter). Default 1e-6, i.e.
    /// v_rms ≈ 0.2 mm/s, 3 % of U_o.
    #[serde(default = "d_settle_ke")]
    pub settle_kinetic_energy: f64,
    /// Minimum settling time, s, > 0 (the packing starts at rest and must fall first). Default 0.2.
    #[serde(default = "d_settle_min")]
    pub settle_min_s: f64,
    /// Maximum settling time, s; if the criterion is not met by then the run goes on
    /// with a warning. Default 3.
    #[serde(default = "d_settle_max")]
    pub settle_max_s: f64,
}

/// Outputs.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Output {
    /// Output directory. Default `outputs/<name>/` relative to the working directory.
    #[serde(default)]
    pub dir: Option<PathBuf>,
    /// Write VTU (ParaView) particle snapshots. Default false.
    #[serde(default)]
    pub vtu: bool,
    /// Interval between VTU snapshots, s of simulated time (fill and shear). Default 0.5.
    #[serde(default = "d_vtu_interval")]
    pub vtu_interval_s: f64,
    /// Directory of the settled-packing cache. Default `<output dir>/../.fill-cache`,
    /// shared by all scenes under `outputs/`.
    #[serde(default)]
    pub fill_cache_dir: Option<PathBuf>,
}

fn d_r_inner() -> f64 { 14.7 }
fn d_r_split() -> f64 { 85.0 }
fn d_r_outer() -> f64 { 110.0 }
fn d_sector() -> f64 { 30.0 }
fn d_u_outer() -> f64 { 6.9 }
fn d_diameter() -> f64 { 2.0 }
fn d_density() -> f64 { 2000.0 }
fn d_kn() -> f64 { 110.0 }
fn d_kt() -> f64 { 12.0 }
fn d_gn() -> f64 { 2e-3 }
fn d_gt() -> f64 { 0.5e-3 }
fn d_mu() -> f64 { 0.01 }
fn d_gamma() -> f64 { 20.6e-3 }
fn d_volumes() -> Vec<f64> { vec![0.0, 4.2, 42.0] }
fn d_shear_time() -> f64 { 20.0 }
fn d_avg_from() -> f64 { 15.0 }
fn d_block() -> f64 { 0.5 }
fn d_torque_tol() -> f64 { 0.05 }
fn d_band_tol() -> f64 { 1.0 }
fn d_snap() -> f64 { 0.05 }
fn d_ckpt() -> f64 { 0.5 }
fn d_seed() -> u64 { 1 }
fn d_settle_ke() -> f64 { 1e-6 }
fn d_settle_min() -> f64 { 0.2 }
fn d_settle_max() -> f64 { 3.0 }
fn d_vtu_interval() -> f64 { 0.5 }

impl Default for Material {
    fn default() -> Self {
        Material {
            diameter_mm: d_diameter(),
            polydispersity: 0.0,
            density_kg_m3: d_density(),
            kn_n_per_m: d_kn(),
            kt_n_per_m: d_kt(),
            gamma_n_kg_s: d_gn(),
            gamma_t_kg_s: d_gt(),
            friction: d_mu(),
        }
    }
}
impl Default for Wetting {
    fn default() -> Self {
        Wetting { surface_tension_n_per_m: d_gamma(), contact_angle_deg: 0.0, bridge_volumes_nl: d_volumes() }
    }
}
impl Default for RunControl {
    fn default() -> Self {
        RunControl {
            shear_time_s: d_shear_time(),
            average_from_s: None,
            average_to_s: None,
            snapshot_interval_s: d_snap(),
            time_step_s: None,
            steps_per_contact_time: None,
            fill_steps_per_contact_time: None,
            steady_state: false,
            average_duration_s: None,
            steady_block_s: d_block(),
            steady_torque_tol: d_torque_tol(),
            steady_band_tol_d: d_band_tol(),
            volumes_side_by_side: None,
            checkpoint_interval_s: d_ckpt(),
            seed: d_seed(),
            settle_kinetic_energy: d_settle_ke(),
            settle_min_s: d_settle_min(),
            settle_max_s: d_settle_max(),
        }
    }
}
impl Default for Output {
    fn default() -> Self {
        Output { dir: None, vtu: false, vtu_interval_s: d_vtu_interval(), fill_cache_dir: None }
    }
}

/// One invalid value: the key, the value found and what is allowed.
#[derive(Debug, Clone, PartialEq)]
pub struct Invalid {
    /// Dotted key, e.g. `cell.r_inner_mm`.
    pub key: String,
    /// The value as found in the file (or derived from it).
    pub value: String,
    /// What would be accepted.
    pub allowed: String,
}

impl fmt::Display for Invalid {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "`{}` = {}: {}", self.key, self.value, self.allowed)
    }
}

/// Why a scene file was rejected.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file could not be read. (`cause`, not `source`: the message
    /// already carries it, and a source would print it twice in a chain.)
    #[error("cannot read scene file {path}: {cause}")]
    Io { path: PathBuf, cause: std::io::Error },
    /// Not valid TOML or not the scene schema (unknown key, wrong type, ...).
    #[error("scene file {path} is not a valid scene: {message}")]
    Parse { path: PathBuf, message: String },
    /// Values that parse but are physically or numerically not allowed.
    #[error("scene file {path} has {} invalid value(s):\n{}", .problems.len(),
        .problems.iter().map(|p| format!("  - {p}")).collect::<Vec<_>>().join("\n"))]
    Invalid { path: PathBuf, problems: Vec<Invalid> },
}

/// Values derived from a valid scene, in SI units.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Derived {
    /// r_i, r_s, r_o, m.
    pub r_inner: f64,
    pub r_split: f64,
    pub r_outer: f64,
    /// Sector angle Δφ, rad.
    pub sector: f64,
    /// Whether φ is periodic (Δφ < 2π).
    pub periodic: bool,
    /// Mean particle radius R, m.
    pub radius: f64,
    /// Mean particle mass (mass of a particle of radius R), kg.
    pub mass: f64,
    /// Contact time of two of the smallest particles, s.
    pub contact_time: f64,
    /// Time step in use, s.
    pub dt: f64,
    /// Stability limit on dt, s (t_c · MAX_DT_FRACTION_OF_TC).
    pub dt_limit: f64,
    /// Angular velocity of the moving parts Ω = U_o / r_o, rad/s.
    pub omega: f64,
    /// Number of flowing particles.
    pub particles: u64,
    /// Nominal fill height, m (from the count at solid fraction 0.6 if not given).
    pub fill_height: f64,
    /// Wall height, m.
    pub wall_height: f64,
    /// Fixed averaging window [from, to], s after the start of shear; with
    /// steady-state detection, [0, shear time] (the window is found at run time).
    pub window: (f64, f64),
    /// Steady-state detection, when the scene asks for it.
    pub steady: Option<SteadyTest>,
    /// Time step of the fill, s.
    pub fill_dt: f64,
    /// Contact angle, rad.
    pub contact_angle: f64,
}

/// Steady-state test of a scene (see [`RunControl::steady_state`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SteadyTest {
    /// Block length, s.
    pub block: f64,
    /// Relative torque tolerance.
    pub torque_tol: f64,
    /// Band-centre tolerance, m.
    pub band_tol: f64,
    /// Averaging window length after steady state, s.
    pub duration: f64,
}

/// Contact time t_c = π / sqrt(ω0² − η0²) of a pair with reduced mass `m_r` (kg),
/// stiffness `kn` (N/m), damping `gn` (kg/s). `None` when over-damped.
pub fn contact_time(kn: f64, gn: f64, m_r: f64) -> Option<f64> {
    let w0 = kn / m_r;
    let eta = gn / (2.0 * m_r);
    let w2 = w0 - eta * eta;
    (w2 > 0.0).then(|| std::f64::consts::PI / w2.sqrt())
}

/// Mass of a sphere of radius `r` (m) and density `rho` (kg/m³), kg.
pub fn sphere_mass(r: f64, rho: f64) -> f64 {
    rho * 4.0 / 3.0 * std::f64::consts::PI * r * r * r
}

impl Scene {
    /// Parses a scene from TOML text; `path` is only used in messages and for the default name.
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Scene, SceneError> {
        let mut scene: Scene = toml::from_str(text)
            .map_err(|e| SceneError::Parse { path: path.to_owned(), message: e.to_string() })?;
        if scene.name.is_none() {
            scene.name = Some(path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "scene".into()));
        }
        Ok(scene)
    }

    /// Reads and parses a scene file (no validation yet: see [`Scene::validate`]).
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|cause| SceneError::Io { path: path.to_owned(), cause })?;
        Scene::from_toml_str(&text, path)
    }

    /// Scene name (file stem when not given).
    pub fn name(&self) -> &str {
        self.name.as_deref().unwrap_or("scene")
    }

    /// Output directory (`output.dir` or `outputs/<name>`).
    pub fn output_dir(&self) -> PathBuf {
        self.output.dir.clone().unwrap_or_else(|| Path::new("outputs").join(self.name()))
    }

    /// Directory of the settled-packing cache.
    pub fn fill_cache_dir(&self) -> PathBuf {
        self.output.fill_cache_dir.clone().unwrap_or_else(|| {
            let out = self.output_dir();
            match out.parent() {
                Some(p) if !p.as_os_str().is_empty() => p.join(".fill-cache"),
                _ => PathBuf::from(".fill-cache"),
            }
        })
    }

    /// Checks every value; returns the derived SI quantities or the list of problems.
    pub fn validate(&self, path: &Path) -> Result<Derived, SceneError> {
        let mut p: Vec<Invalid> = Vec::new();
        let mut bad = |key: &str, value: String, allowed: String| p.push(Invalid { key: key.into(), value, allowed });
        let c = &self.cell;
        let m = &self.material;
        let w = &self.wetting;
        let r = &self.run;

        let finite_pos = |v: f64| v.is_finite() && v > 0.0;
        if let Some(n) = &self.name {
            if n.is_empty() || n.contains(['/', '\\']) || n == "." || n == ".." {
                bad("name", format!("{n:?}"), "a non-empty name without path separators".into());
            }
        }
        // Geometry.
        for (k, v) in [("cell.r_inner_mm", c.r_inner_mm), ("cell.r_split_mm", c.r_split_mm), ("cell.r_outer_mm", c.r_outer_mm)] {
            if !finite_pos(v) {
                bad(k, v.to_string(), "a positive radius in mm".into());
            }
        }
        let d = m.diameter_mm;
        if !finite_pos(d) {
            bad("material.diameter_mm", d.to_string(), "a positive diameter in mm".into());
        }
        let geom_ok = finite_pos(c.r_inner_mm) && finite_pos(c.r_split_mm) && finite_pos(c.r_outer_mm) && finite_pos(d);
        if geom_ok {
            // Two diameters: room for at least one wall ring on each side of the split.
            if c.r_inner_mm + 2.0 * d > c.r_split_mm {
                bad("cell.r_inner_mm", c.r_inner_mm.to_string(),
                    format!("must be at least two particle diameters ({} mm) below cell.r_split_mm = {}", 2.0 * d, c.r_split_mm));
            }
            if c.r_split_mm + 2.0 * d > c.r_outer_mm {
                bad("cell.r_split_mm", c.r_split_mm.to_string(),
                    format!("must be at least two particle diameters ({} mm) below cell.r_outer_mm = {}", 2.0 * d, c.r_outer_mm));
            }
        }
        if !(c.sector_deg.is_finite() && c.sector_deg > 0.0 && c.sector_deg <= 360.0) {
            bad("cell.sector_deg", c.sector_deg.to_string(), "an angle in (0, 360] degrees".into());
        } else if c.sector_deg > 180.0 && c.sector_deg < 360.0 {
        // The engine's periodic images reach one sector either way: Δφ ≤ 180°.
        bad("cell.sector_deg", c.sector_deg.to_string(), "a periodic sector of at most 180 degrees, or 360 for the full cell".into());
    } else if geom_ok && c.sector_deg < 360.0 {
            let arc = c.r_inner_mm * c.sector_deg.to_radians();
            if arc < MIN_ARC_DIAMETERS * d {
                let min_deg = (MIN_ARC_DIAMETERS * d / c.r_inner_mm).to_degrees();
                bad("cell.sector_deg", c.sector_deg.to_string(), format!(
                    "leaves an arc of {arc:.2} mm = {:.2} particle diameters at r_inner; at least {MIN_ARC_DIAMETERS} diameters are needed, i.e. sector_deg >= {min_deg:.2}",
                    arc / d));
            }
        }
        if !finite_pos(c.wall_speed_mm_s) {
            bad("cell.wall_speed_mm_s", c.wall_speed_mm_s.to_string(), "a positive speed in mm/s".into());
        }
        // Material.
        let poly = m.polydispersity;
        if !(poly.is_finite() && (0.0..0.5).contains(&poly)) {
            bad("material.polydispersity", poly.to_string(), "a number in [0, 0.5)".into());
        }
        for (k, v) in [("material.density_kg_m3", m.density_kg_m3), ("material.kn_n_per_m", m.kn_n_per_m)] {
            if !finite_pos(v) {
                bad(k, v.to_string(), "a positive number".into());
            }
        }
        for (k, v) in [("material.kt_n_per_m", m.kt_n_per_m), ("material.gamma_n_kg_s", m.gamma_n_kg_s),
            ("material.gamma_t_kg_s", m.gamma_t_kg_s), ("material.friction", m.friction)] {
            if !(v.is_finite() && v >= 0.0) {
                bad(k, v.to_string(), "a number >= 0".into());
            }
        }
        // Wetting.
        if !(w.surface_tension_n_per_m.is_finite() && w.surface_tension_n_per_m >= 0.0) {
            bad("wetting.surface_tension_n_per_m", w.surface_tension_n_per_m.to_string(), "a number >= 0 in N/m".into());
        }
        if !(w.contact_angle_deg.is_finite() && (0.0..90.0).contains(&w.contact_angle_deg)) {
            bad("wetting.contact_angle_deg", w.contact_angle_deg.to_string(), "an angle in [0, 90) degrees (wetting liquid)".into());
        }
        if w.bridge_volumes_nl.is_empty() {
            bad("wetting.bridge_volumes_nl", "[]".into(), "at least one volume (0 = dry)".into());
        }
        for (i, v) in w.bridge_volumes_nl.iter().enumerate() {
            if !(v.is_finite() && *v >= 0.0) {
                bad(&format!("wetting.bridge_volumes_nl[{i}]"), v.to_string(), "a volume >= 0 in nl".into());
            }
            if w.bridge_volumes_nl[..i].contains(v) {
                bad(&format!("wetting.bridge_volumes_nl[{i}]"), v.to_string(), "each volume once".into());
            }
        }
        // Time control.
        let t_end = r.shear_time_s;
        if !finite_pos(t_end) {
            bad("run.shear_time_s", t_end.to_string(), "a positive time in s".into());
        }
        let (from, to) = if r.steady_state {
            for (k, given) in [("run.average_from_s", r.average_from_s), ("run.average_to_s", r.average_to_s)] {
                if let Some(v) = given {
                    bad(k, v.to_string(), "not given with run.steady_state = true (the window starts at the detected steady state; set run.average_duration_s)".into());
                }
            }
            let dur = r.average_duration_s.unwrap_or(5.0);
            if !(finite_pos(dur) && dur < t_end) {
                bad("run.average_duration_s", dur.to_string(), format!("a positive time in s below run.shear_time_s = {t_end}"));
            }
            if !(finite_pos(r.steady_block_s) && 4.0 * r.steady_block_s + dur <= t_end + 1e-12) {
                bad("run.steady_block_s", r.steady_block_s.to_string(), format!(
                    "a positive time in s with 4 blocks + run.average_duration_s <= run.shear_time_s = {t_end}"));
            }
            if !finite_pos(r.steady_torque_tol) {
                bad("run.steady_torque_tol", r.steady_torque_tol.to_string(), "a positive relative tolerance".into());
            }
            if !finite_pos(r.steady_band_tol_d) {
                bad("run.steady_band_tol_d", r.steady_band_tol_d.to_string(), "a positive number of particle diameters".into());
            }
            (0.0, dur)
        } else {
            if let Some(v) = r.average_duration_s {
                bad("run.average_duration_s", v.to_string(), "only with run.steady_state = true (use run.average_from_s/average_to_s)".into());
            }
            let from = r.average_from_s.unwrap_or(d_avg_from());
            let to = r.average_to_s.unwrap_or(t_end);
            if !(from.is_finite() && from >= 0.0 && from < t_end) {
                bad("run.average_from_s", from.to_string(), format!("a time in [0, run.shear_time_s = {t_end}) s"));
            }
            if !(to.is_finite() && to > from && to <= t_end) {
                bad("run.average_to_s", to.to_string(), format!(
                    "a time in (run.average_from_s = {from}, run.shear_time_s = {t_end}] s"));
            }
            (from, to)
        };
        if !finite_pos(r.snapshot_interval_s) {
            bad("run.snapshot_interval_s", r.snapshot_interval_s.to_string(), "a positive time in s".into());
        } else if to.is_finite() && r.snapshot_interval_s > to - from {
            bad("run.snapshot_interval_s", r.snapshot_interval_s.to_string(), format!(
                "at most the averaging window length {} s (at least one snapshot in the window)", to - from));
        }
        if !finite_pos(r.checkpoint_interval_s) {
            bad("run.checkpoint_interval_s", r.checkpoint_interval_s.to_string(), "a positive time in s".into());
        }
        if !finite_pos(r.settle_kinetic_energy) {
            bad("run.settle_kinetic_energy", r.settle_kinetic_energy.to_string(), "a positive fraction of m g d".into());
        }
        // > 0: the packing starts at rest (zero kinetic energy) and must fall first.
        if !(r.settle_min_s.is_finite() && r.settle_min_s > 0.0) {
            bad("run.settle_min_s", r.settle_min_s.to_string(), "a positive time in s (particles start at rest and must fall first)".into());
        }
        if !(r.settle_max_s.is_finite() && r.settle_max_s >= r.settle_min_s && r.settle_max_s > 0.0) {
            bad("run.settle_max_s", r.settle_max_s.to_string(), format!("a positive time >= run.settle_min_s = {}", r.settle_min_s));
        }
        if !finite_pos(self.output.vtu_interval_s) {
            bad("output.vtu_interval_s", self.output.vtu_interval_s.to_string(), "a positive time in s".into());
        }

        // Contact time of two of the smallest particles (the stiffest, lightest pair).
        let radius = d * 0.5e-3;
        let r_min = radius * (1.0 - poly.clamp(0.0, 0.5));
        let m_min = sphere_mass(r_min, m.density_kg_m3);
        let t_c = if finite_pos(d) && finite_pos(m.density_kg_m3) && finite_pos(m.kn_n_per_m) && m.gamma_n_kg_s >= 0.0 {
            let tc = contact_time(m.kn_n_per_m, m.gamma_n_kg_s, 0.5 * m_min);
            if tc.is_none() {
                bad("material.gamma_n_kg_s", m.gamma_n_kg_s.to_string(), format!(
                    "below critical damping 2 sqrt(k_n m_r) = {:.4e} kg/s (no contact time otherwise)",
                    2.0 * (m.kn_n_per_m * 0.5 * m_min).sqrt()));
            }
            tc
        } else {
            None
        };
        let mut dt = f64::NAN;
        let mut fill_dt = f64::NAN;
        let dt_limit = t_c.map(|t| t * MAX_DT_FRACTION_OF_TC).unwrap_or(f64::NAN);
        for (k, n) in [("run.steps_per_contact_time", r.steps_per_contact_time), ("run.fill_steps_per_contact_time", r.fill_steps_per_contact_time)] {
            if let Some(n) = n {
                if !(n.is_finite() && n >= 1.0 / MAX_DT_FRACTION_OF_TC) {
                    bad(k, n.to_string(), format!("a number of steps per contact time >= {} (stability)", 1.0 / MAX_DT_FRACTION_OF_TC));
                }
            }
        }
        if let (Some(_), Some(n)) = (r.time_step_s, r.steps_per_contact_time) {
            bad("run.steps_per_contact_time", n.to_string(), "not together with run.time_step_s (give one of them)".into());
        }
        if let Some(tc) = t_c {
            dt = r.time_step_s.or(r.steps_per_contact_time.map(|n| tc / n)).unwrap_or(tc / 50.0);
            if !finite_pos(dt) || dt > dt_limit * (1.0 + 1e-12) {
                bad("run.time_step_s", dt.to_string(), format!(
                    "a positive time step at most the stability limit t_c/10 = {dt_limit:.4e} s (t_c = {tc:.4e} s; default t_c/50 = {:.4e} s)",
                    tc / 50.0));
            }
            fill_dt = r.fill_steps_per_contact_time.map_or(dt, |n| tc / n);
        }

        // Particle count / fill height.
        let sector = c.sector_deg.to_radians();
        let area = 0.5 * sector * ((c.r_outer_mm * 1e-3).powi(2) - (c.r_inner_mm * 1e-3).powi(2));
        // Mean volume for uniform radii in [R(1−w), R(1+w)]: E[R³] = R³(1 + w²).
        let v_mean = 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3) * (1.0 + poly * poly);
        let (particles, fill_height) = match (c.particles, c.fill_height_mm) {
            (Some(_), Some(_)) => {
                bad("cell.particles", "given together with cell.fill_height_mm".into(), "exactly one of the two".into());
                (0, 0.0)
            }
            (None, None) => {
                bad("cell.particles", "missing".into(), "exactly one of cell.particles or cell.fill_height_mm".into());
                (0, 0.0)
            }
            (Some(n), None) => {
                if n == 0 {
                    bad("cell.particles", "0".into(), "a positive count".into());
                }
                (n, n as f64 * v_mean / (FILL_SOLID_FRACTION * area))
            }
            (None, Some(h)) => {
                if !finite_pos(h) {
                    bad("cell.fill_height_mm", h.to_string(), "a positive height in mm".into());
                    (0, 0.0)
                } else {
                    let n = (FILL_SOLID_FRACTION * area * h * 1e-3 / v_mean).round() as u64;
                    if geom_ok && n == 0 {
                        bad("cell.fill_height_mm", h.to_string(), "a height that holds at least one particle".into());
                    }
                    (n, h * 1e-3)
                }
            }
        };
        if geom_ok && fill_height.is_finite() && fill_height > 0.0 && fill_height < 2.0 * d * 1e-3 && particles > 0 {
            bad(if c.particles.is_some() { "cell.particles" } else { "cell.fill_height_mm" },
                if let Some(n) = c.particles { n.to_string() } else { format!("{}", fill_height * 1e3) },
                format!("a fill of at least two particle diameters (this gives {:.2} mm)", fill_height * 1e3));
        }
        // The loose fill is inserted at a lower solid fraction, so it starts
        // taller than the settled bed: walls below its top let particles that
        // bounce off the heap escape over the rim and fall for ever.
        let insert_top = radius * (1.0 + poly.clamp(0.0, 0.5)) + fill_height * 0.6 / crate::geometry::INSERT_SOLID_FRACTION;
        let wall_height = match c.wall_height_mm {
            Some(h) => {
                if !(h.is_finite() && h * 1e-3 >= insert_top) {
                    bad("cell.wall_height_mm", h.to_string(), format!(
                        "a height >= the top of the loose fill {:.2} mm (the settled fill is {:.2} mm; particles inserted above the rim escape)",
                        insert_top * 1e3, fill_height * 1e3));
                }
                h * 1e-3
            }
            None => insert_top + 2.0 * d * 1e-3,
        };

        if !p.is_empty() {
            return Err(SceneError::Invalid { path: path.to_owned(), problems: p });
        }
        Ok(Derived {
            r_inner: c.r_inner_mm * 1e-3,
            r_split: c.r_split_mm * 1e-3,
            r_outer: c.r_outer_mm * 1e-3,
            sector,
            periodic: c.sector_deg < 360.0,
            radius,
            mass: sphere_mass(radius, m.density_kg_m3),
            contact_time: t_c.unwrap_or(f64::NAN),
            dt,
            dt_limit,
            omega: c.wall_speed_mm_s * 1e-3 / (c.r_outer_mm * 1e-3),
            particles,
            fill_height,
            wall_height,
            window: (from, to),
            steady: r.steady_state.then(|| SteadyTest {
                block: r.steady_block_s,
                torque_tol: r.steady_torque_tol,
                band_tol: r.steady_band_tol_d * d * 1e-3,
                duration: to,
            }),
            fill_dt,
            contact_angle: w.contact_angle_deg.to_radians(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene(extra: &str) -> Result<Derived, SceneError> {
        let text = format!("[cell]\nparticles = 5000\n{extra}");
        let s = Scene::from_toml_str(&text, Path::new("t.toml"))?;
        s.validate(Path::new("t.toml"))
    }

    #[test]
    fn walls_reach_above_the_loose_fill() {
        // 5000 particles in the default 30° sector: settled fill H at φ = 0.6,
        // inserted at φ = 0.3, i.e. up to R + 2H: the rim must be above that.
        let d = scene("").unwrap();
        let top = 1e-3 + 2.0 * d.fill_height;
        assert!(d.wall_height >= top, "wall {} below the loose fill's top {}", d.wall_height, top);
        let low = format!("wall_height_mm = {}", (d.fill_height + 0.004) * 1e3);
        let e = scene(&low).unwrap_err().to_string();
        assert!(e.contains("cell.wall_height_mm") && e.contains("loose fill"), "{e}");
    }

    #[test]
    fn paper_defaults_give_spec_figures() {
        let d = scene("").unwrap();
        // SPEC section 2: mass 8.378e-6 kg, t_c = 6.137e-4 s, dt = t_c/50 = 1.23e-5 s.
        assert!((d.mass - 8.378e-6).abs() < 1e-9, "{}", d.mass);
        assert!((d.contact_time - 6.137e-4).abs() < 1e-7, "{}", d.contact_time);
        assert!((d.dt - 1.2274e-5).abs() < 1e-8, "{}", d.dt);
        // Ω = 6.9 mm/s / 110 mm.
        assert!((d.omega - 0.062727).abs() < 1e-6);
    }

    #[test]
    fn fill_height_of_paper_cell_is_about_38_mm() {
        let s = Scene::from_toml_str("[cell]\nparticles = 210000\nsector_deg = 360\n", Path::new("p.toml")).unwrap();
        let d = s.validate(Path::new("p.toml")).unwrap();
        // SPEC: 210k particles at φ = 0.6 fill about 38 mm (exact: 39.0 mm).
        assert!((d.fill_height * 1e3 - 39.0).abs() < 1.0, "{}", d.fill_height);
    }

    fn problems(extra: &str) -> Vec<Invalid> {
        match scene(extra) {
            Err(SceneError::Invalid { problems, .. }) => problems,
            other => panic!("expected invalid, got {other:?}"),
        }
    }

    #[test]
    fn each_invalid_kind_names_its_key() {
        let cases = [
            ("r_inner_mm = -1", "cell.r_inner_mm"),
            ("r_inner_mm = 90", "cell.r_inner_mm"),
            ("r_split_mm = 120", "cell.r_split_mm"),
            ("sector_deg = 5", "cell.sector_deg"),
            ("sector_deg = 400", "cell.sector_deg"),
            ("[run]\naverage_from_s = 25", "run.average_from_s"),
            ("[run]\naverage_to_s = 30", "run.average_to_s"),
            ("[run]\ntime_step_s = 1e-4", "run.time_step_s"),
            ("[wetting]\nbridge_volumes_nl = [-1]", "wetting.bridge_volumes_nl[0]"),
            ("[material]\ngamma_n_kg_s = 1.0", "material.gamma_n_kg_s"),
        ];
        for (extra, key) in cases {
            let p = problems(extra);
            assert!(p.iter().any(|i| i.key == key), "{extra}: {p:?}");
        }
    }

    #[test]
    fn unknown_key_is_a_parse_error_naming_it() {
        let e = scene("bogus_key = 3").unwrap_err();
        assert!(e.to_string().contains("bogus_key"), "{e}");
    }

    #[test]
    fn dt_limit_is_tenth_of_contact_time() {
        // Just below and just above t_c/10 = 6.137e-5 s.
        assert!(scene("[run]\ntime_step_s = 6.1e-5").is_ok());
        assert!(scene("[run]\ntime_step_s = 6.2e-5").is_err());
    }
}
