//! Known-answer tests of the coarse-graining (SPEC §3, §6 "static column").
use flowrule_cg::{ix, Accumulator, CgConfig, ContactSample, Kernel, ParticleSample, Snapshot, PHI, R, Z};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

const D: f64 = 2e-3; // particle diameter (m), paper value
const RHO: f64 = 2000.0; // kg/m³
const G: f64 = 9.81;

fn mass(d: f64) -> f64 {
    RHO * PI / 6.0 * d * d * d
}

fn particle(p: [f64; 3], v: [f64; 3], d: f64, wall: bool) -> ParticleSample {
    ParticleSample { position: p, velocity: v, radius: 0.5 * d, mass: mass(d), wall }
}

/// Simple-cubic column of `layers` layers (spacing d) on a floor of wall
/// particles, every column inside [r_lo, r_hi]. Vertical contacts carry
/// exactly the weight above (static balance), lateral neighbours touch with
/// zero force. Returns the snapshot and the flowing particle count per column.
fn lattice_column(r_lo: f64, r_hi: f64, layers: usize) -> Snapshot {
    let mut s = Snapshot::default();
    let n = (r_hi / D).ceil() as i64 + 1;
    let mut cols = Vec::new();
    for ix_ in -n..=n {
        for iy in -n..=n {
            let (x, y) = (ix_ as f64 * D, iy as f64 * D);
            let r = x.hypot(y);
            if r >= r_lo && r < r_hi {
                cols.push((ix_, iy));
            }
        }
    }
    let w = mass(D) * G;
    let mut index = std::collections::HashMap::new();
    for &(a, b) in &cols {
        let (x, y) = (a as f64 * D, b as f64 * D);
        let floor = s.particles.len();
        s.particles.push(particle([x, y, -0.5 * D], [0.0; 3], D, true));
        for k in 0..layers {
            index.insert((a, b, k), s.particles.len());
            s.particles.push(particle([x, y, (k as f64 + 0.5) * D], [0.0; 3], D, false));
        }
        // floor contact carries the whole column
        let first = index[&(a, b, 0)];
        s.contacts.push(ContactSample {
            i: first,
            j: floor,
            force: [0.0, 0.0, layers as f64 * w],
            branch: [0.0, 0.0, D],
            contact_point: [x, y, 0.0],
            mechanical: true,
            wet: false,
        });
        for k in 1..layers {
            s.contacts.push(ContactSample {
                i: index[&(a, b, k)],
                j: index[&(a, b, k - 1)],
                force: [0.0, 0.0, (layers - k) as f64 * w],
                branch: [0.0, 0.0, D],
                contact_point: [x, y, k as f64 * D],
                mechanical: true,
                wet: false,
            });
        }
    }
    // lateral touching neighbours, zero force
    for &(a, b) in &cols {
        for (da, db) in [(1, 0), (0, 1)] {
            for k in 0..layers {
                if let (Some(&i), Some(&j)) = (index.get(&(a + da, b + db, k)), index.get(&(a, b, k))) {
                    let pi = s.particles[i].position;
                    let pj = s.particles[j].position;
                    s.contacts.push(ContactSample {
                        i,
                        j,
                        force: [0.0; 3],
                        branch: [pi[0] - pj[0], pi[1] - pj[1], 0.0],
                        contact_point: [0.5 * (pi[0] + pj[0]), 0.5 * (pi[1] + pj[1]), pi[2]],
                        mechanical: true,
                        wet: false,
                    });
                }
            }
        }
    }
    s
}

/// Volume fraction of a sphere (radius a, centre height h above a plane) above the plane.
fn cap_fraction(h: f64, a: f64) -> f64 {
    let t = (a + h).clamp(0.0, 2.0 * a);
    t * t * (3.0 * a - t) / (4.0 * a * a * a)
}

#[test]
fn static_column_sigma_zz_is_weight_above_bin_method() {
    let layers = 20;
    let (r_lo, r_hi) = (20.0 * D, 60.0 * D);
    let s = lattice_column(r_lo, r_hi, layers);
    // z bins of two layers whose centres sit on particle centres (n = 1, 3, ..)
    let mut cfg = CgConfig::new(r_lo, r_hi, 4, 0.5 * D, 18.5 * D, 9);
    cfg.kernel = Kernel::Bin;
    let mut acc = Accumulator::new(cfg.clone()).unwrap();
    acc.add(&s).unwrap();
    let f = acc.finish().unwrap();
    for iz in 0..cfg.n_z {
        for ir in 0..cfg.n_r {
            let b = f.index(ir, iz);
            let (r1, r2) = (cfg.r_min + ir as f64 * cfg.dr(), cfg.r_min + (ir + 1) as f64 * cfg.dr());
            let area = PI * (r2 * r2 - r1 * r1);
            // weight of the material above the plane z = z_c, per unit area, in this ring
            let w: f64 = s
                .particles
                .iter()
                .filter(|p| !p.wall)
                .filter(|p| {
                    let r = p.position[0].hypot(p.position[1]);
                    r >= r1 && r < r2
                })
                .map(|p| p.mass * G * cap_fraction(p.position[2] - f.z[b], p.radius))
                .sum::<f64>()
                / area;
            let szz = f.stress[b][ix(Z, Z)];
            assert!((szz - w).abs() <= 1e-10 * w, "bin ({ir},{iz}): sigma_zz {szz} vs weight above {w}");
            // no lateral or shear stress in this configuration
            for (a, c) in [(R, R), (PHI, PHI), (R, Z), (PHI, Z), (R, PHI)] {
                assert!(f.stress[b][ix(a, c)].abs() <= 1e-12 * w);
            }
            // simple cubic: 4 lateral + 2 vertical neighbours inside the lattice;
            // ring edges lose lateral partners, so n ≤ 6 and close to it
            assert!(f.coordination[b] <= 6.0 + 1e-9 && f.coordination[b] > 5.5, "n = {}", f.coordination[b]);
            assert_eq!(f.wet_coordination[b], 0.0);
        }
    }
    // hydrostatic magnitude: φ ρ_P g (H − z) with H the top of the packing
    let b = f.index(1, 2);
    let phi = f.solid_fraction[b];
    let expect = phi * RHO * G * (layers as f64 * D - f.z[b]);
    assert!((f.stress[b][ix(Z, Z)] - expect).abs() < 0.02 * expect);
}

#[test]
fn static_column_sigma_zz_gaussian_kernel_is_smoothed_weight_above() {
    let layers = 20;
    let (r_lo, r_hi) = (20.0 * D, 60.0 * D);
    let s = lattice_column(r_lo, r_hi, layers);
    let sigma = D;
    let mut cfg = CgConfig::new(30.0 * D, 50.0 * D, 5, 3.0 * D, 15.0 * D, 6);
    cfg.kernel = Kernel::Gaussian { width: sigma };
    cfg.branch_points = 8;
    let mut acc = Accumulator::new(cfg.clone()).unwrap();
    acc.add(&s).unwrap();
    let f = acc.finish().unwrap();
    // Momentum balance of the kernel fields: σ_zz(R,Z) = g Σ_i m_i C(z_i − Z) w(R − r_i)/(2π r_i),
    // C the kernel's cumulative distribution (the smoothed "weight above").
    let e3 = libm_erf(3.0 / 2f64.sqrt());
    let cdf = |x: f64| {
        if x <= -3.0 * sigma {
            0.0
        } else if x >= 3.0 * sigma {
            1.0
        } else {
            0.5 * (libm_erf(x / (sigma * 2f64.sqrt())) + e3) / e3
        }
    };
    let wgt = |x: f64| {
        if x.abs() >= 3.0 * sigma {
            0.0
        } else {
            (-0.5 * (x / sigma).powi(2)).exp() / (sigma * (2.0 * PI).sqrt() * e3)
        }
    };
    let mut worst: f64 = 0.0;
    for iz in 0..cfg.n_z {
        for ir in 0..cfg.n_r {
            let b = f.index(ir, iz);
            let expect: f64 = s
                .particles
                .iter()
                .filter(|p| !p.wall)
                .map(|p| {
                    let r = p.position[0].hypot(p.position[1]);
                    p.mass * G * cdf(p.position[2] - f.z[b]) * wgt(f.r[b] - r) / (2.0 * PI * r)
                })
                .sum();
            let got = f.stress[b][ix(Z, Z)];
            worst = worst.max((got - expect).abs() / expect);
        }
    }
    // 8-point Gauss–Legendre along each branch (length d = σ): the kernel is
    // cut at 3σ where it jumps by exp(−4.5) ≈ 1 % of its peak, which GL does not
    // resolve; measured 1.8e-4, so 5e-4 leaves room and still catches a
    // misplaced contact (that would be ~ d/H ≈ 5 %)
    assert!(worst < 5e-4, "worst relative deviation {worst}");
}

fn libm_erf(x: f64) -> f64 {
    // erf via its complementary continued fraction is overkill here; use a
    // high-order series (|x| ≤ 3 in these tests): erf x = 2/√π Σ (−1)^n x^(2n+1)/(n!(2n+1)).
    let mut sum = 0.0;
    let mut term = x; // x^(2n+1)/n!
    for n in 0..200 {
        sum += term / (2 * n + 1) as f64 * if n % 2 == 0 { 1.0 } else { -1.0 };
        term *= x * x / (n + 1) as f64;
        if term.abs() < 1e-30 {
            break;
        }
    }
    2.0 / PI.sqrt() * sum
}

#[test]
fn solid_fraction_of_simple_cubic_packing() {
    let s = lattice_column(10.0 * D, 70.0 * D, 12);
    // one wide ring in r: the lattice-point count of an annulus deviates from
    // area/d² by O(perimeter/d)-bounded, in practice ≲ 0.5 %
    let cfg = CgConfig::new(20.0 * D, 60.0 * D, 1, 2.0 * D, 10.0 * D, 4);
    let mut acc = Accumulator::new(cfg.clone()).unwrap();
    acc.add(&s).unwrap();
    let f = acc.finish().unwrap();
    for b in 0..cfg.n_bins() {
        let phi = f.solid_fraction[b];
        assert!((phi - PI / 6.0).abs() < 0.005 * PI / 6.0, "bin {b}: phi {phi}");
    }
    // smooth kernel: averages over many lattice sites, much closer
    let mut cfg = CgConfig::new(25.0 * D, 55.0 * D, 6, 3.0 * D, 9.0 * D, 3);
    cfg.kernel = Kernel::Gaussian { width: D };
    let mut acc = Accumulator::new(cfg.clone()).unwrap();
    acc.add(&s).unwrap();
    let f = acc.finish().unwrap();
    for b in 0..cfg.n_bins() {
        let phi = f.solid_fraction[b];
        assert!((phi - PI / 6.0).abs() < 0.005 * PI / 6.0, "gaussian bin {b}: phi {phi}");
    }
}

fn random_particles(n: usize, r: (f64, f64), z: (f64, f64), seed: u64) -> Vec<[f64; 3]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            // uniform in area
            let rr = rng.random_range(r.0 * r.0..r.1 * r.1).sqrt();
            let ph = rng.random_range(0.0..2.0 * PI);
            [rr * ph.cos(), rr * ph.sin(), rng.random_range(z.0..z.1)]
        })
        .collect()
}

#[test]
fn rigid_rotation_has_zero_shear_rate() {
    let omega = 0.0627; // rad/s (U_o / r_o of the paper)
    let pos = random_particles(20_000, (0.015, 0.11), (0.0, 0.04), 7);
    let snap = Snapshot {
        time: 0.0,
        particles: pos.iter().map(|p| particle(*p, [-omega * p[1], omega * p[0], 0.0], D, false)).collect(),
        contacts: vec![],
    };
    for kernel in [Kernel::Bin, Kernel::Gaussian { width: 2.0 * D }, Kernel::Lucy { cutoff: 5.0 * D }] {
        let mut cfg = CgConfig::new(0.02, 0.10, 16, 0.005, 0.035, 6);
        cfg.kernel = kernel.clone();
        let mut acc = Accumulator::new(cfg.clone()).unwrap();
        acc.add(&snap).unwrap();
        let f = acc.finish().unwrap();
        for b in 0..cfg.n_bins() {
            let u_ref = omega * f.r_material[b];
            assert!((f.u_phi[b] - u_ref).abs() < 1e-12 * u_ref, "{kernel:?}");
            assert!(f.u_r[b].abs() < 1e-12 * u_ref && f.u_z[b].abs() < 1e-15);
            // γ̇ relative to the rotation rate: rounding only
            assert!(f.shear_rate[b] < 1e-10 * omega, "{kernel:?} bin {b}: {}", f.shear_rate[b]);
            if kernel == Kernel::Bin {
                // v' = v − u(bin) is not zero inside a bin (v_φ = Ω r_i varies):
                // the single-pass identity must equal the direct two-pass sum
                let (ir, iz) = (b % cfg.n_r, b / cfg.n_r);
                let (r1, r2) = (cfg.r_min + ir as f64 * cfg.dr(), cfg.r_min + (ir + 1) as f64 * cfg.dr());
                let (z1, z2) = (cfg.z_min + iz as f64 * cfg.dz(), cfg.z_min + (iz + 1) as f64 * cfg.dz());
                let direct: f64 = pos
                    .iter()
                    .filter(|p| {
                        let r = p[0].hypot(p[1]);
                        r >= r1 && r < r2 && p[2] >= z1 && p[2] < z2
                    })
                    .map(|p| mass(D) * (omega * p[0].hypot(p[1]) - f.u_phi[b]).powi(2))
                    .sum::<f64>()
                    / cfg.bin_volume(ir);
                let got = f.kinetic_stress[b][ix(PHI, PHI)];
                assert!((got - direct).abs() < 1e-6 * direct, "{got} vs two-pass {direct}");
            }
        }
    }
}

#[test]
fn prescribed_shear_field_gives_exact_shear_rate_in_interior_bins() {
    // u_φ = r (A + a r² + B z): ∂u_φ/∂r − u_φ/r = 2 a r³... per r: r ∂ω/∂r = 2 a r²,
    // ∂u_φ/∂z = B r, so γ̇ = ½ r sqrt(4 a² r² + B²). Central differences of the
    // quadratic ω are exact; particles sit on the bin-centre circles.
    let (a_, aa, bb) = (0.3, 40.0, 5.0);
    let cfg = CgConfig::new(0.02, 0.10, 8, 0.0, 0.04, 5);
    let mut snap = Snapshot::default();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for iz in 0..cfg.n_z {
        for ir in 0..cfg.n_r {
            let (r, z) = (cfg.r_centre(ir), cfg.z_centre(iz));
            for k in 0..40 {
                let ph: f64 = rng.random_range(0.0..2.0 * PI);
                // symmetric pairs about the bin centre in z keep the mean exact
                let dz = if k % 2 == 0 { 0.3 * cfg.dz() } else { -0.3 * cfg.dz() };
                let zz = z + dz;
                let uphi = r * (a_ + aa * r * r + bb * zz);
                let p = [r * ph.cos(), r * ph.sin(), zz];
                let v = [-uphi * ph.sin(), uphi * ph.cos(), 0.0];
                snap.particles.push(particle(p, v, D, false));
            }
        }
    }
    let mut acc = Accumulator::new(cfg.clone()).unwrap();
    acc.add(&snap).unwrap();
    let f = acc.finish().unwrap();
    let mut checked = 0;
    for iz in 1..cfg.n_z - 1 {
        for ir in 1..cfg.n_r - 1 {
            let b = f.index(ir, iz);
            let r = f.r[b];
            let exact = 0.5 * r * (4.0 * aa * aa * r * r + bb * bb).sqrt();
            assert!((f.shear_rate[b] - exact).abs() < 1e-9 * exact, "{} vs {exact}", f.shear_rate[b]);
            checked += 1;
        }
    }
    assert_eq!(checked, 18);
}

#[test]
fn kinetic_stress_of_known_velocity_spread_about_the_time_mean() {
    // Two snapshots with fluctuations ±(a, 0, c) about u = U e_φ: the mean of
    // each snapshot is not u, only the time mean is, so this checks that v' is
    // taken about the time-averaged field (single-pass identity).
    let (uu, a, c) = (0.01, 0.003, -0.002);
    let pos = random_particles(3000, (0.03, 0.05), (0.0, 0.02), 11);
    let cfg = CgConfig::new(0.03, 0.05, 2, 0.0, 0.02, 2);
    let mut acc = Accumulator::new(cfg.clone()).unwrap();
    for sign in [1.0, -1.0] {
        let snap = Snapshot {
            time: if sign > 0.0 { 1.0 } else { 1.05 },
            particles: pos
                .iter()
                .map(|p| {
                    let ph = p[1].atan2(p[0]);
                    let (vr, vp, vz) = (sign * a, uu, sign * c);
                    let v = [vr * ph.cos() - vp * ph.sin(), vr * ph.sin() + vp * ph.cos(), vz];
                    particle(*p, v, D, false)
                })
                .collect(),
            contacts: vec![],
        };
        acc.add(&snap).unwrap();
    }
    let f = acc.finish().unwrap();
    for ir in 0..2 {
        for iz in 0..2 {
            let b = f.index(ir, iz);
            let (r1, r2) = (cfg.r_min + ir as f64 * cfg.dr(), cfg.r_min + (ir + 1) as f64 * cfg.dr());
            let (z1, z2) = (iz as f64 * cfg.dz(), (iz + 1) as f64 * cfg.dz());
            let nb = pos
                .iter()
                .filter(|p| {
                    let r = p[0].hypot(p[1]);
                    r >= r1 && r < r2 && p[2] >= z1 && p[2] < z2
                })
                .count() as f64;
            let dv = cfg.bin_volume(ir);
            let m = mass(D);
            let k = &f.kinetic_stress[b];
            let scale = nb * m * a * a / dv;
            let tol = 1e-10 * scale;
            assert!((k[ix(R, R)] - nb * m * a * a / dv).abs() < tol);
            assert!((k[ix(Z, Z)] - nb * m * c * c / dv).abs() < tol);
            assert!((k[ix(R, Z)] - nb * m * a * c / dv).abs() < tol);
            assert!((k[ix(Z, R)] - nb * m * a * c / dv).abs() < tol);
            assert!(k[ix(PHI, PHI)].abs() < tol && k[ix(R, PHI)].abs() < tol);
            assert!((f.u_phi[b] - uu).abs() < 1e-14 && f.u_r[b].abs() < 1e-14);
            assert!((f.pressure[b] - nb * m * (a * a + c * c) / (3.0 * dv)).abs() < tol);
            assert!((f.particles_mean[b] - nb).abs() < 1e-9 * nb);
        }
    }
    assert_eq!(f.snapshots, 2);
    assert_eq!(f.window, (1.0, 1.05));
}

/// Cylindrical components of a Cartesian vector at the azimuth of point p.
fn cyl(v: [f64; 3], p: [f64; 3]) -> [f64; 3] {
    let ph = p[1].atan2(p[0]);
    [v[0] * ph.cos() + v[1] * ph.sin(), -v[0] * ph.sin() + v[1] * ph.cos(), v[2]]
}

#[test]
#[allow(clippy::needless_range_loop)]
fn contact_pair_straddling_two_bins() {
    // Big particle i (d = 3 mm) above small j (d = 1 mm) at azimuth 40°, the
    // branch oblique; the contact point lies in the upper z bin, j's centre in
    // the lower one.
    let ph = 40f64.to_radians();
    let (r0, dz) = (0.05, 0.004);
    let (ri, rj) = (1.5e-3, 0.5e-3);
    let dist = ri + rj - 1e-5; // slight overlap
    let dir = [0.3f64, 0.2, 1.0];
    let nd = (dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]).sqrt();
    let n = [dir[0] / nd, dir[1] / nd, dir[2] / nd];
    let pj = [r0 * ph.cos(), r0 * ph.sin(), dz - 0.3e-3];
    let pi = [pj[0] + dist * n[0], pj[1] + dist * n[1], pj[2] + dist * n[2]];
    // contact point: on the line, mid-overlap
    let cp_from_j = rj - 0.5 * (ri + rj - dist);
    let cp = [pj[0] + cp_from_j * n[0], pj[1] + cp_from_j * n[1], pj[2] + cp_from_j * n[2]];
    assert!(cp[2] > dz && pj[2] < dz && pi[2] > dz);
    let force = [0.02 * n[0] + 0.003, 0.02 * n[1] - 0.001, 0.02 * n[2]];
    let l = [pi[0] - pj[0], pi[1] - pj[1], pi[2] - pj[2]];
    let snap = Snapshot {
        time: 0.0,
        particles: vec![particle(pi, [0.0; 3], 2.0 * ri, false), particle(pj, [0.0; 3], 2.0 * rj, false)],
        contacts: vec![ContactSample { i: 0, j: 1, force, branch: l, contact_point: cp, mechanical: true, wet: true }],
    };
    let cfg = CgConfig::new(0.04, 0.06, 1, 0.0, 2.0 * dz, 2);
    let mut acc = Accumulator::new(cfg.clone()).unwrap();
    acc.add(&snap).unwrap();
    let f = acc.finish().unwrap();
    let (fc, lc) = (cyl(force, cp), cyl(l, cp));
    let dv = cfg.bin_volume(0);
    let upper = f.index(0, 1);
    let lower = f.index(0, 0);
    for a in 0..3 {
        for b in 0..3 {
            let want = fc[a] * lc[b] / dv;
            assert!((f.contact_stress[upper][ix(a, b)] - want).abs() < 1e-12 * (force[2] * l[2] / dv));
            assert_eq!(f.contact_stress[lower][ix(a, b)], 0.0);
        }
    }
    // wet and touching: mechanical coordination only, one contact per particle
    assert_eq!((f.coordination[upper], f.coordination[lower]), (1.0, 1.0));
    assert_eq!((f.wet_coordination[upper], f.wet_coordination[lower]), (0.0, 0.0));

    // Smooth kernel on a fine grid: the stress is spread along the branch, so its
    // volume integral is f⊗l and its centroid in z is the branch midpoint.
    let mut cfg = CgConfig::new(0.03, 0.07, 160, -0.01, 0.018, 112);
    cfg.kernel = Kernel::Lucy { cutoff: 2e-3 };
    cfg.branch_points = 8;
    let mut acc = Accumulator::new(cfg.clone()).unwrap();
    acc.add(&snap).unwrap();
    let f = acc.finish().unwrap();
    let mut integral = 0.0;
    let mut zmom = 0.0;
    for iz in 0..cfg.n_z {
        for ir in 0..cfg.n_r {
            let b = f.index(ir, iz);
            integral += f.contact_stress[b][ix(Z, Z)] * cfg.bin_volume(ir);
            zmom += f.contact_stress[b][ix(Z, Z)] * cfg.bin_volume(ir) * f.z[b];
        }
    }
    let want = force[2] * l[2];
    // midpoint-rule integration of the Lucy kernel on a grid of 0.125 × cutoff
    assert!((integral - want).abs() < 2e-3 * want, "{integral} vs {want}");
    let zc = zmom / integral;
    let mid = 0.5 * (pi[2] + pj[2]);
    assert!((zc - mid).abs() < 1e-5, "stress centroid {zc} vs branch midpoint {mid}");
}

#[test]
fn pure_wet_bridges_and_wall_contacts_are_counted_per_spec() {
    // Three flowing particles in a row plus one wall particle: 0–1 touching,
    // 1–2 a stretched bridge (not mechanical), 2–wall touching, wall–wall ignored.
    let z = 0.01;
    let p = |x: f64| [0.05 + x, 0.0, z];
    let mut s = Snapshot::default();
    s.particles.push(particle(p(0.0), [0.0; 3], D, false));
    s.particles.push(particle(p(D), [0.0; 3], D, false));
    s.particles.push(particle(p(2.0 * D + 1e-4), [0.0; 3], D, false));
    s.particles.push(particle(p(3.0 * D + 1e-4), [0.0; 3], D, true));
    s.particles.push(particle(p(4.0 * D + 1e-4), [0.0; 3], D, true));
    let c = |i: usize, j: usize, mech: bool, wet: bool| ContactSample {
        i,
        j,
        force: [0.0; 3],
        branch: [-D, 0.0, 0.0],
        contact_point: p(0.0),
        mechanical: mech,
        wet,
    };
    s.contacts = vec![c(0, 1, true, true), c(1, 2, false, true), c(2, 3, true, false), c(3, 4, true, false)];
    let cfg = CgConfig::new(0.04, 0.07, 1, 0.0, 0.02, 1);
    let mut acc = Accumulator::new(cfg).unwrap();
    acc.add(&s).unwrap();
    let f = acc.finish().unwrap();
    // mechanical: 1 + 1 + 1 (0–1 twice, 2–wall once) over 3 flowing particles
    assert!((f.coordination[0] - 1.0).abs() < 1e-15);
    assert!((f.wet_coordination[0] - 2.0 / 3.0).abs() < 1e-15);
    assert!((f.particles_mean[0] - 3.0).abs() < 1e-12);
}

#[test]
fn bad_snapshots_are_rejected_without_changing_the_accumulator() {
    let cfg = CgConfig::new(0.01, 0.1, 4, 0.0, 0.04, 4);
    let mut acc = Accumulator::new(cfg).unwrap();
    let before = acc.clone();
    let mut s = Snapshot { time: 0.0, particles: vec![particle([0.05, 0.0, 0.01], [0.0; 3], D, false)], contacts: vec![] };
    s.contacts.push(ContactSample {
        i: 0,
        j: 5,
        force: [0.0; 3],
        branch: [0.0; 3],
        contact_point: [0.0; 3],
        mechanical: true,
        wet: false,
    });
    let e = acc.add(&s).unwrap_err().to_string();
    assert!(e.contains("out of range"), "{e}");
    s.contacts.clear();
    s.particles[0].velocity[1] = f64::NAN;
    assert!(acc.add(&s).unwrap_err().to_string().contains("non-finite"));
    assert_eq!(acc, before);
    assert!(acc.finish().is_err());
}

#[test]
fn accumulator_checkpoint_round_trip_and_merge_match_one_pass() {
    let pos = random_particles(2000, (0.02, 0.1), (0.0, 0.04), 5);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let snaps: Vec<Snapshot> = (0..4)
        .map(|t| Snapshot {
            time: t as f64 * 0.05,
            particles: pos
                .iter()
                .map(|p| {
                    let v = [rng.random_range(-1e-3..1e-3), rng.random_range(-1e-3..1e-3), 0.0];
                    particle(*p, v, D, false)
                })
                .collect(),
            contacts: vec![],
        })
        .collect();
    let mut cfg = CgConfig::new(0.02, 0.1, 8, 0.0, 0.04, 4);
    cfg.kernel = Kernel::Gaussian { width: 3e-3 };
    let mut one = Accumulator::new(cfg.clone()).unwrap();
    for s in &snaps {
        one.add(s).unwrap();
    }
    // checkpoint after two snapshots, resume from JSON
    let mut a = Accumulator::new(cfg.clone()).unwrap();
    // an empty accumulator checkpoints too
    let empty: Accumulator = serde_json::from_str(&serde_json::to_string(&a).unwrap()).unwrap();
    assert_eq!(empty, a);
    a.add(&snaps[0]).unwrap();
    a.add(&snaps[1]).unwrap();
    let json = serde_json::to_string(&a).unwrap();
    let mut resumed: Accumulator = serde_json::from_str(&json).unwrap();
    assert_eq!(resumed, a);
    let mut b = Accumulator::new(cfg.clone()).unwrap();
    b.add(&snaps[2]).unwrap();
    b.add(&snaps[3]).unwrap();
    resumed.merge(&b).unwrap();
    let (f1, f2) = (one.finish().unwrap(), resumed.finish().unwrap());
    for k in 0..cfg.n_bins() {
        let s1 = f1.stress[k][ix(R, R)];
        assert!((s1 - f2.stress[k][ix(R, R)]).abs() <= 1e-12 * s1.abs().max(1e-30));
        assert!((f1.solid_fraction[k] - f2.solid_fraction[k]).abs() <= 1e-14);
    }
    // layouts must agree to merge
    let other = Accumulator::new(CgConfig::new(0.02, 0.1, 9, 0.0, 0.04, 4)).unwrap();
    assert!(resumed.merge(&other).is_err());
}

#[test]
fn sector_bin_volume_scales_with_angle() {
    // The same particles binned as a 30° sector give 12× the full-cell φ.
    let pos: Vec<[f64; 3]> = random_particles(4000, (0.02, 0.1), (0.0, 0.04), 13)
        .into_iter()
        .map(|p| {
            let r = p[0].hypot(p[1]);
            let ph = p[1].atan2(p[0]).rem_euclid(PI / 6.0);
            [r * ph.cos(), r * ph.sin(), p[2]]
        })
        .collect();
    let snap = Snapshot { time: 0.0, particles: pos.iter().map(|p| particle(*p, [0.0; 3], D, false)).collect(), contacts: vec![] };
    let full = CgConfig::new(0.02, 0.1, 4, 0.0, 0.04, 2);
    let mut sector = full.clone();
    sector.sector_angle_deg = 30.0;
    let mut a = Accumulator::new(full).unwrap();
    let mut b = Accumulator::new(sector).unwrap();
    a.add(&snap).unwrap();
    b.add(&snap).unwrap();
    let (fa, fb) = (a.finish().unwrap(), b.finish().unwrap());
    for k in 0..8 {
        assert!((fb.solid_fraction[k] - 12.0 * fa.solid_fraction[k]).abs() < 1e-12 * fb.solid_fraction[k]);
    }
}

#[test]
fn coarsened_bin_sums_equal_binning_on_the_coarse_layout() {
    // Particles with a sheared velocity field and random contacts: coarsening
    // 8 x 4 bins by 2 x 2 must give what binning into 4 x 2 bins gives.
    let pos = random_particles(3000, (0.02, 0.1), (0.0, 0.04), 11);
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let snaps: Vec<Snapshot> = (0..3)
        .map(|t| {
            let particles: Vec<ParticleSample> = pos
                .iter()
                .map(|p| {
                    let w = 0.05 * p[2] / 0.04 + rng.random_range(-1e-3..1e-3);
                    particle(*p, [-w * p[1], w * p[0], rng.random_range(-1e-4..1e-4)], D, false)
                })
                .collect();
            let contacts = (0..500)
                .map(|k| {
                    let (i, j) = (k, k + 1000);
                    let (a, b) = (pos[i], pos[j]);
                    ContactSample {
                        i,
                        j,
                        force: [rng.random_range(-1e-3..1e-3), rng.random_range(-1e-3..1e-3), rng.random_range(0.0..1e-3)],
                        branch: [a[0] - b[0], a[1] - b[1], a[2] - b[2]],
                        contact_point: [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2])],
                        mechanical: k % 3 != 0,
                        wet: k % 3 == 0,
                    }
                })
                .collect();
            Snapshot { time: t as f64 * 0.05, particles, contacts }
        })
        .collect();
    let mut fine = Accumulator::new(CgConfig::new(0.02, 0.1, 8, 0.0, 0.04, 4)).unwrap();
    let mut coarse = Accumulator::new(CgConfig::new(0.02, 0.1, 4, 0.0, 0.04, 2)).unwrap();
    for s in &snaps {
        fine.add(s).unwrap();
        coarse.add(s).unwrap();
    }
    let (a, b) = (fine.coarsen(2, 2).unwrap().finish().unwrap(), coarse.finish().unwrap());
    let close = |x: f64, y: f64| (x - y).abs() <= 1e-12 * x.abs().max(y.abs()).max(1e-30);
    for k in 0..8 {
        assert!(close(a.solid_fraction[k], b.solid_fraction[k]), "phi bin {k}");
        assert!(close(a.u_phi[k], b.u_phi[k]), "u_phi bin {k}");
        assert!(close(a.coordination[k], b.coordination[k]) && close(a.wet_coordination[k], b.wet_coordination[k]));
        for c in 0..9 {
            assert!(close(a.stress[k][c], b.stress[k][c]), "stress bin {k} component {c}: {} vs {}", a.stress[k][c], b.stress[k][c]);
        }
    }
    // Smooth kernels and non-dividing factors are refused.
    assert!(fine.coarsen(3, 1).is_err());
    let mut cfg = CgConfig::new(0.02, 0.1, 8, 0.0, 0.04, 4);
    cfg.kernel = Kernel::Lucy { cutoff: 6e-3 };
    assert!(Accumulator::new(cfg).unwrap().coarsen(2, 2).is_err());
}
