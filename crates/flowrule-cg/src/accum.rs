//! Snapshot-by-snapshot accumulation of ring-bin sums (SPEC §3).
//!
//! Every per-bin quantity is a time sum of Σ_i q_i ψ_i(bin), ψ in 1/m³: for the
//! bin kernel ψ = 1/ΔV in the bin holding the point, for smooth kernels
//! ψ = w(R − r_i) w(Z − z_i) / (Δφ r_i) evaluated at the bin centre (R, Z), which
//! integrates to 1 over the ring volume (Δφ r dr dz) for a symmetric w.
//! The kinetic stress about the *time-averaged* velocity u(r, z) follows in
//! one pass from Σ m v, Σ m v⊗v and Σ m by
//! Σ m (v−u)⊗(v−u) = Σ m v⊗v − u⊗Σ m v − Σ m v⊗u + (Σ m) u⊗u.
use serde::{Deserialize, Serialize};

use crate::config::{gauss_legendre01, CgConfig, Kernel, Shape1};
use crate::fields::Fields;
use crate::geom::{frame, rotate_to_cyl, to_cylindrical};
use crate::{CgError, Snapshot};

/// Time sums for one bin (each already weighted by ψ, 1/m³).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(crate) struct BinSums {
    /// Σ ψ (number density sum).
    pub num: f64,
    /// Σ V ψ (solid fraction sum).
    pub vol: f64,
    /// Σ m ψ.
    pub mass: f64,
    /// Σ V r ψ (for the material's mean radius in the bin).
    pub vol_r: f64,
    /// Σ V v ψ, cylindrical (r, φ, z).
    pub mom_v: [f64; 3],
    /// Σ m v ψ.
    pub mom_m: [f64; 3],
    /// Σ m v_a v_b ψ, row-major 3×3 in (r, φ, z).
    pub kin: [f64; 9],
    /// Σ f_a l_b ψ, row-major 3×3 in (r, φ, z).
    pub contact: [f64; 9],
    /// Σ n_mech,i ψ (mechanical contacts of each flowing particle).
    pub coord_mech: f64,
    /// Σ n_wet,i ψ (pure wet bridges of each flowing particle).
    pub coord_wet: f64,
}

/// Accumulates snapshots into ring-bin sums; serde-serialisable so a run can
/// checkpoint mid-window and resume.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Accumulator {
    config: CgConfig,
    bins: Vec<BinSums>,
    snapshots: u64,
    /// First and last snapshot time (s); None before the first snapshot
    /// (an Option, not ±inf, so an empty accumulator serialises to JSON).
    window: Option<[f64; 2]>,
    /// Flowing-particle samples over all snapshots (for the mean d and ρ_P).
    particle_samples: f64,
    sum_diameter: f64,
    sum_density: f64,
}

impl Accumulator {
    /// Empty accumulator for a validated layout.
    pub fn new(config: CgConfig) -> Result<Self, CgError> {
        config.validate()?;
        let n = config.n_bins();
        Ok(Accumulator {
            config,
            bins: vec![BinSums::default(); n],
            snapshots: 0,
            window: None,
            particle_samples: 0.0,
            sum_diameter: 0.0,
            sum_density: 0.0,
        })
    }

    /// The layout this accumulator bins into.
    pub fn config(&self) -> &CgConfig {
        &self.config
    }

    /// Number of snapshots added so far.
    pub fn snapshots(&self) -> u64 {
        self.snapshots
    }

    /// Adds one snapshot. Checks the snapshot first, so a bad snapshot leaves
    /// the accumulator unchanged.
    pub fn add(&mut self, snap: &Snapshot) -> Result<(), CgError> {
        check_snapshot(snap)?;
        let n = snap.particles.len();
        let mut n_mech = vec![0u32; n];
        let mut n_wet = vec![0u32; n];
        for c in &snap.contacts {
            let (wi, wj) = (snap.particles[c.i].wall, snap.particles[c.j].wall);
            if wi && wj {
                continue;
            }
            if c.mechanical {
                n_mech[c.i] += 1;
                n_mech[c.j] += 1;
            } else if c.wet {
                n_wet[c.i] += 1;
                n_wet[c.j] += 1;
            }
        }
        let shape = Shape1::from_kernel(&self.config.kernel);
        let cfg = self.config.clone();
        for (k, p) in snap.particles.iter().enumerate() {
            if p.wall {
                continue;
            }
            let (r, _, z) = to_cylindrical(p.position);
            let (c, s) = frame(p.position);
            let v = rotate_to_cyl(p.velocity, c, s);
            let vol = p.volume();
            let m = p.mass;
            let (nm, nw) = (n_mech[k] as f64, n_wet[k] as f64);
            self.particle_samples += 1.0;
            self.sum_diameter += 2.0 * p.radius;
            self.sum_density += m / vol;
            let bins = &mut self.bins;
            deposit(&cfg, shape.as_ref(), r, z, |b, w| {
                let s = &mut bins[b];
                s.num += w;
                s.vol += vol * w;
                s.mass += m * w;
                s.vol_r += vol * r * w;
                for a in 0..3 {
                    s.mom_v[a] += vol * v[a] * w;
                    s.mom_m[a] += m * v[a] * w;
                    for bb in 0..3 {
                        s.kin[3 * a + bb] += m * v[a] * v[bb] * w;
                    }
                }
                s.coord_mech += nm * w;
                s.coord_wet += nw * w;
            });
        }
        let gl = gauss_legendre01(cfg.branch_points);
        for c in &snap.contacts {
            let (wi, wj) = (snap.particles[c.i].wall, snap.particles[c.j].wall);
            if wi && wj {
                continue;
            }
            match shape {
                None => {
                    let (r, _, z) = to_cylindrical(c.contact_point);
                    let (cs, sn) = frame(c.contact_point);
                    self.deposit_contact(&cfg, None, r, z, c.force, c.branch, cs, sn, 1.0);
                }
                Some(sh) => {
                    // Spread along the branch from r_j (image) to r_i.
                    let ri = snap.particles[c.i].position;
                    for (&t, &wt) in gl.0.iter().zip(&gl.1) {
                        let p = [
                            ri[0] - (1.0 - t) * c.branch[0],
                            ri[1] - (1.0 - t) * c.branch[1],
                            ri[2] - (1.0 - t) * c.branch[2],
                        ];
                        let (r, _, z) = to_cylindrical(p);
                        let (cs, sn) = frame(p);
                        self.deposit_contact(&cfg, Some(&sh), r, z, c.force, c.branch, cs, sn, wt);
                    }
                }
            }
        }
        self.snapshots += 1;
        self.window = Some(widen(self.window, [snap.time, snap.time]));
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    fn deposit_contact(
        &mut self,
        cfg: &CgConfig,
        shape: Option<&Shape1>,
        r: f64,
        z: f64,
        f: [f64; 3],
        l: [f64; 3],
        c: f64,
        s: f64,
        scale: f64,
    ) {
        let fc = rotate_to_cyl(f, c, s);
        let lc = rotate_to_cyl(l, c, s);
        let mut fl = [0.0; 9];
        for a in 0..3 {
            for b in 0..3 {
                fl[3 * a + b] = fc[a] * lc[b] * scale;
            }
        }
        let bins = &mut self.bins;
        deposit(cfg, shape, r, z, |b, w| {
            for (acc, v) in bins[b].contact.iter_mut().zip(&fl) {
                *acc += v * w;
            }
        });
    }

    /// Adds another accumulator with the same layout (e.g. from a parallel
    /// worker or another part of the window).
    pub fn merge(&mut self, other: &Accumulator) -> Result<(), CgError> {
        if self.config != other.config {
            return Err(CgError::Merge("the bin layouts or kernels differ".into()));
        }
        for (a, b) in self.bins.iter_mut().zip(&other.bins) {
            a.num += b.num;
            a.vol += b.vol;
            a.mass += b.mass;
            a.vol_r += b.vol_r;
            for k in 0..3 {
                a.mom_v[k] += b.mom_v[k];
                a.mom_m[k] += b.mom_m[k];
            }
            for k in 0..9 {
                a.kin[k] += b.kin[k];
                a.contact[k] += b.contact[k];
            }
            a.coord_mech += b.coord_mech;
            a.coord_wet += b.coord_wet;
        }
        self.snapshots += other.snapshots;
        if let Some(w) = other.window {
            self.window = Some(widen(self.window, w));
        }
        self.particle_samples += other.particle_samples;
        self.sum_diameter += other.sum_diameter;
        self.sum_density += other.sum_density;
        Ok(())
    }

    /// The same sums on bins `fr` × `fz` times larger (bin kernel only, with
    /// `fr` dividing n_r and `fz` dividing n_z): each coarse bin holds exactly
    /// what centre-in-bin averaging on the coarse layout would have summed,
    /// so one run gives every coarser bin size for free.
    pub fn coarsen(&self, fr: usize, fz: usize) -> Result<Accumulator, CgError> {
        let c = &self.config;
        if c.kernel != Kernel::Bin {
            return Err(CgError::Config("only bin-kernel sums can be coarsened (smooth kernels are not additive over bins)".into()));
        }
        if fr == 0 || fz == 0 || c.n_r % fr != 0 || c.n_z % fz != 0 {
            return Err(CgError::Config(format!("coarsening {fr} x {fz} must divide the {} x {} bins", c.n_r, c.n_z)));
        }
        let mut coarse = c.clone();
        coarse.n_r /= fr;
        coarse.n_z /= fz;
        let mut out = Accumulator::new(coarse.clone())?;
        for iz in 0..c.n_z {
            for ir in 0..c.n_r {
                let (jr, jz) = (ir / fr, iz / fz);
                // Sums are ψ-weighted with ψ = 1/ΔV: rescale to the coarse bin's volume.
                let w = c.bin_volume(ir) / coarse.bin_volume(jr);
                let a = &self.bins[iz * c.n_r + ir];
                let b = &mut out.bins[jz * coarse.n_r + jr];
                b.num += w * a.num;
                b.vol += w * a.vol;
                b.mass += w * a.mass;
                b.vol_r += w * a.vol_r;
                for k in 0..3 {
                    b.mom_v[k] += w * a.mom_v[k];
                    b.mom_m[k] += w * a.mom_m[k];
                }
                for k in 0..9 {
                    b.kin[k] += w * a.kin[k];
                    b.contact[k] += w * a.contact[k];
                }
                b.coord_mech += w * a.coord_mech;
                b.coord_wet += w * a.coord_wet;
            }
        }
        out.snapshots = self.snapshots;
        out.window = self.window;
        out.particle_samples = self.particle_samples;
        out.sum_diameter = self.sum_diameter;
        out.sum_density = self.sum_density;
        Ok(out)
    }

    /// Time averages and derived fields. d and ρ_P for the inertial number are
    /// the means over the flowing particles seen (use [`Self::finish_with`] to
    /// impose them).
    pub fn finish(&self) -> Result<Fields, CgError> {
        if self.snapshots == 0 || self.particle_samples == 0.0 {
            return Err(CgError::Empty);
        }
        let d = self.sum_diameter / self.particle_samples;
        let rho = self.sum_density / self.particle_samples;
        self.finish_with(d, rho)
    }

    /// As [`Self::finish`] with particle diameter `d` (m) and density `rho_p`
    /// (kg/m³) given.
    pub fn finish_with(&self, d: f64, rho_p: f64) -> Result<Fields, CgError> {
        if self.snapshots == 0 {
            return Err(CgError::Empty);
        }
        if !(d > 0.0 && d.is_finite() && rho_p > 0.0 && rho_p.is_finite()) {
            return Err(CgError::Config(format!(
                "particle diameter and density must be positive, got d = {d} m, rho_p = {rho_p} kg/m³"
            )));
        }
        Ok(Fields::from_sums(
            &self.config,
            &self.bins,
            self.snapshots,
            self.window.map_or((0.0, 0.0), |w| (w[0], w[1])),
            d,
            rho_p,
        ))
    }
}

fn widen(w: Option<[f64; 2]>, t: [f64; 2]) -> [f64; 2] {
    match w {
        None => t,
        Some(w) => [w[0].min(t[0]), w[1].max(t[1])],
    }
}

/// Calls `f(bin, ψ)` for every bin that the point (r, z) contributes to.
fn deposit(cfg: &CgConfig, shape: Option<&Shape1>, r: f64, z: f64, mut f: impl FnMut(usize, f64)) {
    let (dr, dz) = (cfg.dr(), cfg.dz());
    match shape {
        None => {
            // Half-open bins [lo, hi); the upper edge of the range is inside.
            let fr = (r - cfg.r_min) / dr;
            let fz = (z - cfg.z_min) / dz;
            if !(fr >= 0.0 && fz >= 0.0 && r <= cfg.r_max && z <= cfg.z_max) {
                return;
            }
            let ir = (fr as usize).min(cfg.n_r - 1);
            let iz = (fz as usize).min(cfg.n_z - 1);
            f(iz * cfg.n_r + ir, 1.0 / cfg.bin_volume(ir));
        }
        Some(sh) => {
            if r <= 1e-12 {
                // The ring kernel is singular on the axis; cells have an
                // inner cylinder, so nothing is lost in practice.
                return;
            }
            let h = sh.support();
            let lo_r = (((r - h - cfg.r_min) / dr - 0.5).ceil().max(0.0)) as usize;
            let hi_r = ((r + h - cfg.r_min) / dr - 0.5).floor();
            let lo_z = (((z - h - cfg.z_min) / dz - 0.5).ceil().max(0.0)) as usize;
            let hi_z = ((z + h - cfg.z_min) / dz - 0.5).floor();
            if hi_r < 0.0 || hi_z < 0.0 {
                return;
            }
            let hi_r = (hi_r as usize).min(cfg.n_r - 1);
            let hi_z = (hi_z as usize).min(cfg.n_z - 1);
            let inv = 1.0 / (cfg.sector_angle() * r);
            let mut wr = [0.0f64; 64];
            let nr = hi_r + 1 - lo_r.min(hi_r + 1);
            let wide = nr > wr.len();
            if !wide {
                for (k, ir) in (lo_r..=hi_r).enumerate() {
                    wr[k] = sh.w(cfg.r_centre(ir) - r);
                }
            }
            for iz in lo_z..=hi_z {
                let wz = sh.w(cfg.z_centre(iz) - z);
                if wz == 0.0 {
                    continue;
                }
                for (k, ir) in (lo_r..=hi_r).enumerate() {
                    let w_r = if wide { sh.w(cfg.r_centre(ir) - r) } else { wr[k] };
                    let w = w_r * wz * inv;
                    if w != 0.0 {
                        f(iz * cfg.n_r + ir, w);
                    }
                }
            }
        }
    }
}

fn check_snapshot(s: &Snapshot) -> Result<(), CgError> {
    let err = |what: String| Err(CgError::Snapshot { time: s.time, what });
    if !s.time.is_finite() {
        return err("time is not finite".into());
    }
    for (k, p) in s.particles.iter().enumerate() {
        let fin = p.position.iter().chain(&p.velocity).all(|v| v.is_finite());
        if !fin {
            return err(format!("particle {k}: non-finite position or velocity"));
        }
        if !(p.radius > 0.0 && p.radius.is_finite()) {
            return err(format!("particle {k}: radius must be positive, got {}", p.radius));
        }
        if !(p.mass > 0.0 && p.mass.is_finite()) {
            return err(format!("particle {k}: mass must be positive, got {}", p.mass));
        }
    }
    let n = s.particles.len();
    for (k, c) in s.contacts.iter().enumerate() {
        if c.i >= n || c.j >= n {
            return err(format!("contact {k}: particle index ({}, {}) out of range (n = {n})", c.i, c.j));
        }
        if c.i == c.j {
            return err(format!("contact {k}: particle {} in contact with itself", c.i));
        }
        let fin = c.force.iter().chain(&c.branch).chain(&c.contact_point).all(|v| v.is_finite());
        if !fin {
            return err(format!("contact {k}: non-finite force, branch or contact point"));
        }
    }
    Ok(())
}

impl Kernel {
    /// Short name for provenance ("bin", "gaussian", "lucy").
    pub fn name(&self) -> &'static str {
        match self {
            Kernel::Bin => "bin",
            Kernel::Gaussian { .. } => "gaussian",
            Kernel::Lucy { .. } => "lucy",
        }
    }
}
