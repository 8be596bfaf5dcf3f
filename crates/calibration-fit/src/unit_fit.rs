//! The whole calibration of one unit: for each sensitivity level in the data, stage 2 (the
//! detailed model with session offsets, [`crate::stage2`]), then stage 1 (pin-hole per
//! height, [`crate::stage1`]) on the offset-corrected data, collected into a
//! [`UnitTableFile`].

use nav_types::SensitivityLevel;
use northstar_model::UnitCalibration;

use crate::csv::MeanPoint;
use crate::points::{fit_points, Rejections, Selection};
use crate::stage1::{self, PinholeFit, PinholeSummary};
use crate::stage2::{self, Stage2Fit, Stage2Options};
use crate::table_file::{LevelFitRecord, UnitTableFile};

/// Settings of a unit fit.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct UnitFitOptions {
    /// Point selection.
    pub selection: Selection,
    /// Stage-2 settings.
    pub stage2: Stage2Options,
    /// Levels to fit (None: every level present in the data).
    pub levels: Option<Vec<SensitivityLevel>>,
    /// Skip the stage-1 pin-hole fits (the benchmark times stage 2 alone).
    pub skip_pinhole: bool,
}

/// Everything the fit of one level produced.
#[derive(Clone, Debug, PartialEq)]
pub struct LevelReport {
    /// The level.
    pub level: SensitivityLevel,
    /// Points not used.
    pub rejections: Rejections,
    /// Stage 2.
    pub stage2: Stage2Fit,
    /// Stage 1 per height (errors kept per height).
    pub pinhole: Vec<Result<PinholeFit, String>>,
    /// Table XVI summary.
    pub pinhole_summary: Option<PinholeSummary>,
}

/// A unit's fit.
#[derive(Clone, Debug, PartialEq)]
pub struct UnitFit {
    /// The fitted tables (unfitted levels keep the start table).
    pub calibration: UnitCalibration,
    /// Reports of the fitted levels, in level order.
    pub levels: Vec<LevelReport>,
}

impl UnitFit {
    /// The table file for this fit.
    pub fn table_file(&self, unit_id: u32) -> UnitTableFile {
        let mut fits = [LevelFitRecord::NOT_FITTED; 4];
        for r in &self.levels {
            let s = &r.stage2.residuals;
            fits[r.level.index()] = LevelFitRecord {
                fitted: true,
                points: s.points,
                x_rms_raw: s.x_rms_raw,
                y_rms_raw: s.y_rms_raw,
                angle_rms_deg: s.angle_rms_deg,
                reduced_chi2: s.reduced_chi2,
            };
        }
        UnitTableFile {
            unit_id,
            calibration: self.calibration,
            fits,
        }
    }
}

/// Fits every requested level. `start` gives each level's initial guess and known `d`.
pub fn fit_unit(
    points: &[MeanPoint],
    start: &UnitCalibration,
    opts: &UnitFitOptions,
) -> Result<UnitFit, String> {
    let levels: Vec<SensitivityLevel> = match &opts.levels {
        Some(l) => l.clone(),
        None => SensitivityLevel::ALL
            .into_iter()
            .filter(|l| points.iter().any(|p| p.key.level == *l))
            .collect(),
    };
    if levels.is_empty() {
        return Err("no data for any sensitivity level".into());
    }
    let mut calibration = *start;
    let mut reports = Vec::new();
    for level in levels {
        let start_table = start.table(level);
        let (pts, sessions, rejections) = fit_points(points, start_table, &opts.selection);
        let fit = stage2::fit_level(start_table, &pts, &sessions, &opts.stage2)
            .map_err(|e| format!("level {}: {e}", level.number()))?;
        fit.table
            .validate()
            .map_err(|e| format!("level {}: fitted table rejected: {e}", level.number()))?;
        calibration.tables[level.index()] = fit.table;
        let (pinhole, pinhole_summary) = if opts.skip_pinhole {
            (Vec::new(), None)
        } else {
            let corrected = stage2::remove_offsets(&pts, &fit.sessions);
            let head = start_table.head_position_in();
            let fits = stage1::fit_heights(level, [head.x, head.y], &corrected);
            let ok: Vec<PinholeFit> = fits.iter().filter_map(|f| f.clone().ok()).collect();
            let summary = stage1::summarise(&ok);
            (fits, summary)
        };
        reports.push(LevelReport {
            level,
            rejections,
            stage2: fit,
            pinhole,
            pinhole_summary,
        });
    }
    Ok(UnitFit {
        calibration,
        levels: reports,
    })
}
