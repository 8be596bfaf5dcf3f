//! Text reports in the dissertation's layouts, side by side with its values: Table XVI
//! (pin-hole fit), Fig 48 (H against height, as a table), Table XVII (model residuals),
//! Tables XIX-XXIV (fitted coefficients against a reference unit) and the table file.

use std::fmt::Write as _;

use northstar_model::UnitCalibration;

use crate::stage1::{D3_FIXED_IN, TABLE_XVI};
use crate::stage2::{table_parameters, PARAMETER_NAMES};
use crate::table_file::UnitTableFile;
use crate::unit_fit::UnitFit;

/// Table XVII as printed: X, Y residual 1-sigma (raw) and angular residual (deg), levels 1-4.
pub const TABLE_XVII: [[f64; 4]; 3] = [
    [144.0, 160.0, 173.0, 183.0],
    [131.0, 118.0, 124.0, 131.0],
    [0.33, 0.23, 0.24, 0.26],
];

/// Table XVI's "H value at 30 in".
const TABLE_XVI_H: [f64; 4] = northstar_model::pinhole::H_TABLE_XVI;

/// Table XVI layout: per level, this fit (mean +- std over heights) and the dissertation.
pub fn table_xvi(fit: &UnitFit) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Table XVI. Pin-hole model parameters fit to data (this fit: mean +- std over heights | dissertation)"
    );
    let _ = write!(s, "{:<14}", "Parameter");
    for r in &fit.levels {
        let _ = write!(s, " | {:^29}", format!("Sensitivity {}", r.level.number()));
    }
    s.push('\n');
    let names = [
        "d1 [in]",
        "d2 [in]",
        "d3 [in]",
        "Yaw [deg]",
        "Pitch [deg]",
        "Roll [deg]",
    ];
    for (row, name) in names.iter().enumerate() {
        let _ = write!(s, "{name:<14}");
        for r in &fit.levels {
            let diss = TABLE_XVI[r.level.index()];
            let cell = if row == 2 {
                format!("{D3_FIXED_IN:.2} (fixed) | {D3_FIXED_IN:.2}")
            } else {
                let q = if row < 2 { row } else { row - 1 };
                match &r.pinhole_summary {
                    Some(p) => format!(
                        "{:6.2} +- {:4.2} | {:5.2} +- {:4.2}",
                        p.stats[q][0], p.stats[q][1], diss[q][0], diss[q][1]
                    ),
                    None => format!("{:>14} | {:5.2} +- {:4.2}", "-", diss[q][0], diss[q][1]),
                }
            };
            let _ = write!(s, " | {cell:>29}");
        }
        s.push('\n');
    }
    let _ = write!(s, "{:<14}", "H at top");
    for r in &fit.levels {
        let cell = match &r.pinhole_summary {
            Some(p) => format!(
                "{:7.0} ({:4.1} in) | {:5.0}",
                p.h_top,
                p.top_height_in,
                TABLE_XVI_H[r.level.index()]
            ),
            None => format!("- | {:5.0}", TABLE_XVI_H[r.level.index()]),
        };
        let _ = write!(s, " | {cell:>29}");
    }
    s.push('\n');
    s
}

/// Stage 1 per height: every pin-hole parameter with its 1-sigma (the rows behind Table
/// XVI's summary).
pub fn pinhole_per_height(fit: &UnitFit) -> String {
    let mut s = String::from(
        "Pin-hole fit per height: level, height_in, points, H, d1_in, d2_in, yaw_deg, pitch_deg, roll_deg (value +- 1-sigma), X/Y rms raw\n",
    );
    for r in &fit.levels {
        for f in &r.pinhole {
            match f {
                Ok(f) => {
                    let p = &f.params;
                    let sg = &f.sigmas;
                    let _ = writeln!(
                        s,
                        "{} {:5.1} {:4} {:8.1}+-{:5.1} {:6.3}+-{:5.3} {:6.3}+-{:5.3} {:6.3}+-{:5.3} {:6.3}+-{:5.3} {:6.3}+-{:5.3} {:7.1} {:7.1}",
                        r.level.number(),
                        f.height_in,
                        f.points,
                        p.h,
                        sg[0],
                        p.d_in[0],
                        sg[1],
                        p.d_in[1],
                        sg[2],
                        p.ypr_rad[0].to_degrees(),
                        sg[3].to_degrees(),
                        p.ypr_rad[1].to_degrees(),
                        sg[4].to_degrees(),
                        p.ypr_rad[2].to_degrees(),
                        sg[5].to_degrees(),
                        f.rms_raw[0],
                        f.rms_raw[1]
                    );
                }
                Err(e) => {
                    let _ = writeln!(s, "{} {e}", r.level.number());
                }
            }
        }
    }
    s
}

/// Fig 48 as a table: H (and its 1-sigma) against plate height, per level.
pub fn h_vs_height(fit: &UnitFit) -> String {
    let mut s = String::from("Fig 48. Pin-hole H against CTA height\nheight_in");
    for r in &fit.levels {
        let _ = write!(s, ",H_level{0},H_sigma_level{0}", r.level.number());
    }
    s.push('\n');
    let mut heights: Vec<f64> = fit
        .levels
        .iter()
        .flat_map(|r| {
            r.pinhole
                .iter()
                .filter_map(|f| f.as_ref().ok().map(|f| f.height_in))
        })
        .collect();
    heights.sort_by(f64::total_cmp);
    heights.dedup();
    for h in heights {
        let _ = write!(s, "{h:.1}");
        for r in &fit.levels {
            match r
                .pinhole
                .iter()
                .filter_map(|f| f.as_ref().ok())
                .find(|f| f.height_in == h)
            {
                Some(f) => {
                    let _ = write!(s, ",{:.1},{:.1}", f.params.h, f.sigmas[0]);
                }
                None => s.push_str(",,"),
            }
        }
        s.push('\n');
    }
    s
}

/// Table XVII layout: residual 1-sigma of the detailed model, this fit | dissertation,
/// plus the noise floor and the reduced chi-square of this fit.
pub fn table_xvii(fit: &UnitFit) -> String {
    let mut s = String::from("Table XVII. Northstar model residuals (this fit | dissertation)\n");
    let _ = write!(s, "{:<24}", "Parameter");
    for r in &fit.levels {
        let _ = write!(s, " | {:^19}", format!("Sensitivity {}", r.level.number()));
    }
    s.push('\n');
    let rows: [(&str, usize); 3] = [
        ("X residual 1-sigma", 0),
        ("Y residual 1-sigma", 1),
        ("Angular residual 1-sigma", 2),
    ];
    for (name, k) in rows {
        let _ = write!(s, "{name:<24}");
        for r in &fit.levels {
            let res = &r.stage2.residuals;
            let diss = TABLE_XVII[k][r.level.index()];
            let cell = match k {
                0 => format!("{:8.2} | {diss:4.0}", res.x_rms_raw),
                1 => format!("{:8.2} | {diss:4.0}", res.y_rms_raw),
                _ => format!("{:7.4}d | {diss:4.2}d", res.angle_rms_deg),
            };
            let _ = write!(s, " | {cell:>19}");
        }
        s.push('\n');
    }
    let _ = write!(s, "{:<24}", "noise floor X / Y");
    for r in &fit.levels {
        let res = &r.stage2.residuals;
        let cell = format!(
            "{:.2} / {:.2}",
            res.x_noise_floor_raw, res.y_noise_floor_raw
        );
        let _ = write!(s, " | {cell:>19}");
    }
    s.push('\n');
    let _ = write!(s, "{:<24}", "chi2/dof, points");
    for r in &fit.levels {
        let res = &r.stage2.residuals;
        let cell = format!("{:.3}, {}", res.reduced_chi2, res.points);
        let _ = write!(s, " | {cell:>19}");
    }
    s.push('\n');
    s
}

/// Fitted coefficients (Tables XIX-XXII, XXIV) with 1-sigma against a reference unit
/// (Appendix B, or the truth of a simulation), and the normalised difference.
pub fn parameters(fit: &UnitFit, reference: &UnitCalibration, reference_name: &str) -> String {
    let mut s = String::new();
    for r in &fit.levels {
        let f = &r.stage2;
        let refp = table_parameters(reference.table(r.level));
        let _ = writeln!(
            s,
            "Level {}: {} LM iterations, converged {}, points {} (rejected: {} saturated, {} clipped, {} near a cell horizon, {} not selected)",
            r.level.number(),
            f.iterations,
            f.converged,
            f.residuals.points,
            r.rejections.saturated,
            r.rejections.clipped,
            r.rejections.near_horizon,
            r.rejections.not_selected
        );
        let _ = writeln!(
            s,
            "{:<8} {:>14} {:>11} {:>14} {:>8}",
            "param", "fit", "1-sigma", reference_name, "z"
        );
        for j in 0..PARAMETER_NAMES.len() {
            let z = if f.sigmas[j] > 0.0 {
                (f.parameters[j] - refp[j]) / f.sigmas[j]
            } else {
                0.0
            };
            let _ = writeln!(
                s,
                "{:<8} {:>14.6e} {:>11.3e} {:>14.6e} {:>8.2}",
                PARAMETER_NAMES[j], f.parameters[j], f.sigmas[j], refp[j], z
            );
        }
        let rt = reference.table(r.level);
        let _ = writeln!(
            s,
            "{:<8} {:>14.6} {:>11.3e} {:>14.6}",
            "I_scale", f.table.i_scale, f.i_scale_sigma, rt.i_scale
        );
        if !f.sessions.is_empty() {
            let _ = writeln!(
                s,
                "session offsets (raw): session, dX +- s, dY +- s, I factor"
            );
            for o in &f.sessions {
                let _ = writeln!(
                    s,
                    "  {:>4} {:8.2} +- {:5.2} {:8.2} +- {:5.2} {:7.4}",
                    o.session,
                    o.offset_raw[0],
                    o.sigma_raw[0],
                    o.offset_raw[1],
                    o.sigma_raw[1],
                    o.i_factor
                );
            }
        }
        s.push('\n');
    }
    s
}

/// `ground calibrate show`: the file's header data, fit summaries and tables.
pub fn show_file(file: &UnitTableFile, bytes: usize) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "calibration table file v{}, {bytes} bytes, CRC ok, unit id {}",
        crate::table_file::FORMAT_VERSION,
        file.unit_id
    );
    let _ = writeln!(s, "level fitted points  X_rms   Y_rms   angle_deg chi2/dof");
    for (i, f) in file.fits.iter().enumerate() {
        let _ = writeln!(
            s,
            "{:>5} {:>6} {:>6} {:7.2} {:7.2} {:9.4} {:8.3}",
            i + 1,
            f.fitted,
            f.points,
            f.x_rms_raw,
            f.y_rms_raw,
            f.angle_rms_deg,
            f.reduced_chi2
        );
    }
    let b = UnitCalibration::appendix_b();
    let _ = writeln!(s, "\nparam      level1         level2         level3         level4   (Appendix B in brackets)");
    for (j, name) in PARAMETER_NAMES.iter().enumerate() {
        let _ = write!(s, "{name:<8}");
        for (t, bt) in file.calibration.tables.iter().zip(&b.tables) {
            let _ = write!(
                s,
                " {:>12.5e} [{:>10.3e}]",
                table_parameters(t)[j],
                table_parameters(bt)[j]
            );
        }
        s.push('\n');
    }
    let _ = write!(s, "{:<8}", "I_scale");
    for (t, bt) in file.calibration.tables.iter().zip(&b.tables) {
        let _ = write!(s, " {:>12.5} [{:>10.3}]", t.i_scale, bt.i_scale);
    }
    s.push('\n');
    for (c, d) in file.calibration.tables[0]
        .cell_position_in
        .iter()
        .enumerate()
    {
        let _ = writeln!(
            s,
            "d_{} [in] {:7.3} {:7.3} {:7.3} (Table XXIII)",
            c + 1,
            d[0],
            d[1],
            d[2]
        );
    }
    s
}
