//! PNG figure of a report: per group, η against I on log axes with points
//! coloured by branch and the fitted lines with their 95 % confidence bands,
//! then the residuals (in the fitted space) against I and against p.
//!
//! Text uses DejaVu Sans registered at run time; without the font the plot
//! is still drawn, without any text.

use crate::flow::Branch;
use crate::report::FitReport;
use crate::stats::t_quantile;
use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

const FONT_PATH: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";
const COLORS: [RGBColor; 3] = [RGBColor(200, 40, 40), RGBColor(30, 90, 200), RGBColor(20, 140, 60)];

/// Register DejaVu Sans as "sans-serif" once; false if unavailable (the
/// other figures of the pipeline use it too).
pub fn font_available() -> bool {
    static OK: OnceLock<bool> = OnceLock::new();
    *OK.get_or_init(|| match std::fs::read(FONT_PATH) {
        Ok(bytes) => {
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok()
        }
        Err(_) => false,
    })
}

/// ln η of the branch's fit at I and the half-width of its 95 % band (in ln η).
fn line(b: &Branch, i: f64) -> (f64, f64) {
    let li = i.ln();
    let lna = b.prefactor.ln();
    let s_lna = b.prefactor_se / b.prefactor;
    let s_a = b.exponent_se;
    let var = s_lna * s_lna + li * li * s_a * s_a - 2.0 * li * b.correlation * s_lna * s_a;
    let t = t_quantile(0.975, b.residuals.dof as f64);
    (lna - b.exponent * li, t * var.max(0.0).sqrt())
}

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

fn pad_log(lo: f64, hi: f64) -> (f64, f64) {
    if lo == hi {
        (lo * 0.5, hi * 2.0)
    } else {
        (lo / (hi / lo).powf(0.05), hi * (hi / lo).powf(0.05))
    }
}

/// Draw the figure for all groups of `report` into `path` (PNG, written to a
/// temporary file and renamed).
pub fn plot_report(report: &FitReport, path: &Path) -> Result<(), String> {
    let text = font_available();
    let ng = report.groups.len().max(1);
    let additive = report.settings.error_model == "additive";
    // The bitmap encoder picks the format from the extension: keep `.png`.
    let stem = path.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_default();
    let tmp = path.with_file_name(format!(".{stem}.{}.tmp.png", std::process::id()));
    {
        let root = BitMapBackend::new(&tmp, (1500, 450 * ng as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let rows = root.split_evenly((ng, 3));
        for (gi, g) in report.groups.iter().enumerate() {
            let pts = &g.points;
            if pts.is_empty() {
                continue;
            }
            let (imin, imax) = pts.iter().fold((f64::INFINITY, 0.0f64), |a, p| (a.0.min(p.0), a.1.max(p.0)));
            let (pmin, pmax) = pts.iter().fold((f64::INFINITY, 0.0f64), |a, p| (a.0.min(p.1), a.1.max(p.1)));
            let (emin, emax) = pts.iter().fold((f64::INFINITY, 0.0f64), |a, p| (a.0.min(p.2), a.1.max(p.2)));
            let (x0, x1) = pad_log(imin, imax);
            let (y0, y1) = pad_log(emin, emax);
            let title = format!("{}", crate::flow::group_label(g.bridge_volume_nl));
            // Panel 1: η(I).
            {
                let mut cb = ChartBuilder::on(&rows[3 * gi]);
                cb.margin(12);
                if text {
                    cb.caption(format!("{title}: viscosity"), ("sans-serif", 18)).x_label_area_size(40).y_label_area_size(60);
                }
                let mut ch = cb.build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale()).map_err(err)?;
                let mut mesh = ch.configure_mesh();
                if text {
                    mesh.x_desc("inertial number I").y_desc("viscosity η (Pa s)");
                } else {
                    mesh.x_labels(0).y_labels(0);
                }
                mesh.draw().map_err(err)?;
                for (bi, b) in g.branches.iter().enumerate() {
                    let col = COLORS[bi % 3];
                    let (lo, hi) = (b.inertial_number_range[0], b.inertial_number_range[1]);
                    let xs: Vec<f64> = (0..=60).map(|k| lo * (hi / lo).powf(k as f64 / 60.0)).collect();
                    let mut band: Vec<(f64, f64)> = xs.iter().map(|&i| { let (m, h) = line(b, i); (i, (m + h).exp()) }).collect();
                    band.extend(xs.iter().rev().map(|&i| { let (m, h) = line(b, i); (i, (m - h).exp()) }));
                    ch.draw_series(std::iter::once(Polygon::new(band, col.mix(0.25).filled()))).map_err(err)?;
                    ch.draw_series(pts.iter().filter(|p| p.3 == bi).map(|p| Circle::new((p.0, p.2), 2, col.mix(0.6).filled()))).map_err(err)?;
                    let s = ch
                        .draw_series(LineSeries::new(xs.iter().map(|&i| (i, line(b, i).0.exp())), col.stroke_width(2)))
                        .map_err(err)?;
                    if text {
                        s.label(format!("{}: A={:.3e}, α={:.3}", b.side, b.prefactor, b.exponent))
                            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], col.stroke_width(2)));
                    }
                }
                if text {
                    ch.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(err)?;
                }
            }
            // Residuals in the fitted space.
            let res: Vec<(f64, f64, f64, usize)> = pts
                .iter()
                .map(|p| {
                    let b = &g.branches[p.3];
                    let (m, _) = line(b, p.0);
                    let r = if additive { p.2 - m.exp() } else { p.2.ln() - m };
                    (p.0, p.1, r, p.3)
                })
                .collect();
            let rmax = res.iter().fold(0.0f64, |a, r| a.max(r.2.abs())).max(1e-300) * 1.1;
            let ylab = if additive { "residual η − η̂ (Pa s)" } else { "residual ln η − ln η̂" };
            for (panel, (xlo, xhi, xdesc, key)) in [(1usize, (x0, x1, "inertial number I", 0usize)), (2, (pad_log(pmin, pmax).0, pad_log(pmin, pmax).1, "pressure p (Pa)", 1))] {
                let mut cb = ChartBuilder::on(&rows[3 * gi + panel]);
                cb.margin(12);
                if text {
                    cb.caption(format!("{title}: residuals"), ("sans-serif", 18)).x_label_area_size(40).y_label_area_size(60);
                }
                let mut ch = cb.build_cartesian_2d((xlo..xhi).log_scale(), -rmax..rmax).map_err(err)?;
                let mut mesh = ch.configure_mesh();
                if text {
                    mesh.x_desc(xdesc).y_desc(ylab);
                } else {
                    mesh.x_labels(0).y_labels(0);
                }
                mesh.draw().map_err(err)?;
                ch.draw_series(LineSeries::new([(xlo, 0.0), (xhi, 0.0)], BLACK)).map_err(err)?;
                ch.draw_series(res.iter().map(|r| {
                    let x = if key == 0 { r.0 } else { r.1 };
                    Circle::new((x, r.2), 2, COLORS[r.3 % 3].mix(0.6).filled())
                }))
                .map_err(err)?;
                if key == 1 {
                    if let Some(pc) = g.cutoff_pressure.value {
                        ch.draw_series(LineSeries::new([(pc, -rmax), (pc, rmax)], BLACK.stroke_width(1))).map_err(err)?;
                    }
                }
            }
        }
        root.present().map_err(err)?;
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        err(e)
    })
}
