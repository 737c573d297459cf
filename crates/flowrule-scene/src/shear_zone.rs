//! The shear-zone check of SPEC section 6: the surface velocity profile of the
//! split-bottom cell follows u_φ/(Ω r) = ½ + ½ erf((r − R_c)/W) (Fenistein, van
//! de Meent, van Hecke 2004). [`SurfaceProfile`] accumulates the surface layer's
//! u_φ/(Ω r) in r-bins over the averaging window; [`fit_erf`] fits R_c and W by
//! Levenberg–Marquardt (two parameters, analytic Jacobian).

use serde::{Deserialize, Serialize};

/// Time-averaged u_φ/(Ω r) of the surface layer in radial bins.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SurfaceProfile {
    /// Inner and outer radius of the binned range, m.
    pub r0: f64,
    pub r1: f64,
    /// Depth of the surface layer below the local surface, m (particles whose top is within it count).
    pub depth: f64,
    /// Sum of u_φ/(Ω r) per bin.
    pub sum: Vec<f64>,
    /// Particle samples per bin.
    pub count: Vec<u64>,
    /// Snapshots added.
    pub snapshots: u64,
}

impl SurfaceProfile {
    /// `bins` radial bins over [r0, r1] (m); the layer is `depth` (m) thick.
    pub fn new(r0: f64, r1: f64, bins: usize, depth: f64) -> Self {
        SurfaceProfile { r0, r1, depth, sum: vec![0.0; bins], count: vec![0; bins], snapshots: 0 }
    }

    fn bin(&self, r: f64) -> Option<usize> {
        let n = self.sum.len();
        let k = ((r - self.r0) / (self.r1 - self.r0) * n as f64).floor();
        (k >= 0.0 && (k as usize) < n).then_some(k as usize)
    }

    /// Adds one snapshot: positions (m) and velocities (m/s) of the flowing particles,
    /// Ω (rad/s). The local surface height of each bin is the highest particle top in
    /// it; particles whose top lies within `depth` of it are averaged.
    pub fn add(&mut self, pos: &[[f64; 3]], vel: &[[f64; 3]], radius: &[f64], omega: f64) {
        let n = self.sum.len();
        let mut top = vec![f64::NEG_INFINITY; n];
        for (p, r) in pos.iter().zip(radius) {
            if let Some(k) = self.bin(p[0].hypot(p[1])) {
                top[k] = top[k].max(p[2] + r);
            }
        }
        for ((p, v), r) in pos.iter().zip(vel).zip(radius) {
            let rr = p[0].hypot(p[1]);
            if let Some(k) = self.bin(rr) {
                if p[2] + r >= top[k] - self.depth {
                    // u_φ = (x v_y − y v_x)/r.
                    let u_phi = (p[0] * v[1] - p[1] * v[0]) / rr;
                    self.sum[k] += u_phi / (omega * rr);
                    self.count[k] += 1;
                }
            }
        }
        self.snapshots += 1;
    }

    /// Bin centres (m), mean u_φ/(Ω r) and sample counts of the non-empty bins.
    pub fn points(&self) -> Vec<(f64, f64, u64)> {
        let n = self.sum.len();
        let w = (self.r1 - self.r0) / n as f64;
        (0..n).filter(|&k| self.count[k] > 0)
            .map(|k| (self.r0 + (k as f64 + 0.5) * w, self.sum[k] / self.count[k] as f64, self.count[k]))
            .collect()
    }
}

/// Result of the erf fit.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct ErfFit {
    /// Shear-zone centre R_c, m.
    pub r_c: f64,
    /// Shear-zone width W, m.
    pub w: f64,
    /// Root-mean-square residual of u_φ/(Ω r), dimensionless.
    pub rms: f64,
    /// Levenberg–Marquardt iterations used.
    pub iterations: usize,
}

fn model(r: f64, rc: f64, w: f64) -> f64 {
    0.5 + 0.5 * libm::erf((r - rc) / w)
}

/// Least-squares fit of y = ½ + ½ erf((r − R_c)/W) to points (r, y, weight),
/// weights ≥ 0 (e.g. sample counts). Starting values: R_c where y crosses ½, W a
/// tenth of the range. `None` with fewer than 3 points or a degenerate profile.
pub fn fit_erf(points: &[(f64, f64, f64)]) -> Option<ErfFit> {
    if points.len() < 3 {
        return None;
    }
    let rmin = points.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
    let rmax = points.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
    let span = rmax - rmin;
    if span <= 0.0 {
        return None;
    }
    // Start: the first bin at or above ½ (profile rises with r).
    let mut rc = points.iter().find(|p| p.1 >= 0.5).map(|p| p.0).unwrap_or(0.5 * (rmin + rmax));
    let mut w = 0.1 * span;
    let cost = |rc: f64, w: f64| points.iter().map(|&(r, y, wt)| wt * (y - model(r, rc, w)).powi(2)).sum::<f64>();
    let mut c = cost(rc, w);
    let mut lambda = 1e-3;
    let mut it = 0;
    while it < 200 {
        it += 1;
        // Normal equations J^T W J and J^T W r for parameters (rc, w).
        let (mut a11, mut a12, mut a22, mut g1, mut g2) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for &(r, y, wt) in points {
            let x = (r - rc) / w;
            let e = (-x * x).exp() / std::f64::consts::PI.sqrt(); // d/dx of ½ erf(x)
            let j1 = -e / w;
            let j2 = -e * x / w;
            let res = y - model(r, rc, w);
            a11 += wt * j1 * j1;
            a12 += wt * j1 * j2;
            a22 += wt * j2 * j2;
            g1 += wt * j1 * res;
            g2 += wt * j2 * res;
        }
        let mut improved = false;
        for _ in 0..30 {
            let b11 = a11 * (1.0 + lambda);
            let b22 = a22 * (1.0 + lambda);
            let det = b11 * b22 - a12 * a12;
            if det.abs() < 1e-300 {
                lambda *= 10.0;
                continue;
            }
            let d1 = (g1 * b22 - a12 * g2) / det;
            let d2 = (b11 * g2 - a12 * g1) / det;
            let (nrc, nw) = (rc + d1, (w + d2).max(1e-6 * span));
            let nc = cost(nrc, nw);
            if nc < c {
                let rel = (c - nc) / c.max(1e-300);
                rc = nrc;
                w = nw;
                c = nc;
                lambda = (lambda * 0.3).max(1e-12);
                improved = true;
                if rel < 1e-14 {
                    it = 1000;
                }
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    let wsum: f64 = points.iter().map(|p| p.2).sum();
    Some(ErfFit { r_c: rc, w, rms: (c / wsum.max(1e-300)).sqrt(), iterations: it.min(200) })
}

/// Fenistein–van Hecke prediction of the surface shear-zone centre,
/// R_c = r_s (1 − (H/r_s)^(5/2)), m, for split radius `r_s` and fill height `h` (m).
pub fn fenistein_rc(r_s: f64, h: f64) -> f64 {
    r_s * (1.0 - (h / r_s).powf(2.5))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_parameters_of_an_exact_profile() {
        let (rc, w) = (0.072, 0.006);
        let pts: Vec<_> = (0..40).map(|k| {
            let r = 0.02 + k as f64 * 0.0022;
            (r, model(r, rc, w), 1.0)
        }).collect();
        let f = fit_erf(&pts).unwrap();
        assert!((f.r_c - rc).abs() < 1e-9 && (f.w - w).abs() < 1e-9, "{f:?}");
        assert!(f.rms < 1e-10);
    }

    #[test]
    fn noisy_profile_within_noise_bounds() {
        // Deterministic ±0.05 "noise": fitted R_c within a fraction of W.
        let (rc, w) = (0.05, 0.008);
        let pts: Vec<_> = (0..60).map(|k| {
            let r = 0.015 + k as f64 * 0.0015;
            let noise = 0.05 * if k % 2 == 0 { 1.0 } else { -1.0 } * ((k * 7 % 5) as f64 / 4.0);
            (r, model(r, rc, w) + noise, 1.0)
        }).collect();
        let f = fit_erf(&pts).unwrap();
        assert!((f.r_c - rc).abs() < 0.1 * w && (f.w - w).abs() < 0.2 * w, "{f:?}");
    }

    #[test]
    fn surface_profile_of_rigid_rotation_is_one() {
        let omega = 0.0627;
        let mut prof = SurfaceProfile::new(0.01, 0.05, 8, 0.003);
        let mut pos = Vec::new();
        let mut vel = Vec::new();
        for k in 0..200 {
            let r = 0.012 + 0.0375 * (k as f64 / 200.0);
            let phi = 0.3 * (k as f64 * 0.37).fract();
            let z = 0.001 + 0.02 * (k as f64 * 0.61).fract();
            let (s, c) = phi.sin_cos();
            pos.push([r * c, r * s, z]);
            vel.push([-omega * r * s, omega * r * c, 0.0]);
        }
        prof.add(&pos, &vel, &vec![0.001; 200], omega);
        for (_, y, n) in prof.points() {
            assert!((y - 1.0).abs() < 1e-12 && n > 0);
        }
        // Only the top layer is counted.
        let total: u64 = prof.count.iter().sum();
        assert!(total < 200 && total > 0);
    }

    #[test]
    fn fenistein_prediction_for_the_paper_cell() {
        // H = 39 mm, r_s = 85 mm: (r_s − R_c)/r_s = (39/85)^2.5 = 0.1426.
        let rc = fenistein_rc(0.085, 0.039);
        assert!(((0.085 - rc) / 0.085 - 0.1426).abs() < 1e-3);
    }
}

/// The shear band in one row of bins (fixed height) of the coarse-grained fields.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct BandRow {
    /// Bin-centre height, m.
    pub z: f64,
    /// Radius where the angular velocity u_φ/r crosses Ω/2 (linear between
    /// bin centres), m; None when it does not cross in this row.
    pub r_c: Option<f64>,
    /// Mean mechanical coordination n over the row's bins with φ > 0.45.
    pub n: f64,
    /// Mean pure-wet coordination n_w inside the band (0.1 < u_φ/(Ω r) < 0.9)
    /// and outside it (bins with φ > 0.45), NaN where there is no such bin.
    pub n_w_band: f64,
    pub n_w_outside: f64,
}

/// The band centre, n and n_w per height (the paper's figures 4–6 in numbers).
pub fn band_by_height(f: &flowrule_cg::Fields, omega: f64) -> Vec<BandRow> {
    let (nr, nz) = (f.config.n_r, f.config.n_z);
    let mean = |v: &[f64]| if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 };
    (0..nz)
        .map(|iz| {
            let idx = |ir: usize| iz * nr + ir;
            let w = |ir: usize| f.u_phi[idx(ir)] / (omega * f.r[idx(ir)]);
            let mut r_c = None;
            for ir in 1..nr {
                let (a, b) = (w(ir - 1), w(ir));
                if a.is_finite() && b.is_finite() && (a - 0.5) * (b - 0.5) <= 0.0 && a != b {
                    let (ra, rb) = (f.r[idx(ir - 1)], f.r[idx(ir)]);
                    r_c = Some(ra + (0.5 - a) / (b - a) * (rb - ra));
                    break;
                }
            }
            let dense: Vec<usize> = (0..nr).filter(|&ir| f.solid_fraction[idx(ir)] > 0.45).collect();
            let n = mean(&dense.iter().map(|&ir| f.coordination[idx(ir)]).filter(|x| x.is_finite()).collect::<Vec<_>>());
            let (mut band, mut out) = (Vec::new(), Vec::new());
            for &ir in &dense {
                let x = f.wet_coordination[idx(ir)];
                if !x.is_finite() {
                    continue;
                }
                if (0.1..0.9).contains(&w(ir)) { band.push(x) } else { out.push(x) }
            }
            BandRow { z: f.z[idx(0)], r_c, n, n_w_band: mean(&band), n_w_outside: mean(&out) }
        })
        .collect()
}
