//! `ground model northstar ...`: evaluate the Northstar sensor model from the command line
//! (issue 2's CLI contract).
//!
//! - `--beacon X,Y,Z`: the detailed forward model (eqs 5.10-5.18, B.2-B.4) for a beacon at
//!   X, Y, Z inches in the sensor's N frame (section IV.D.3, cell positions of Table XXIII),
//!   `P0 = 1`, the LED pointing along -Z (eq 3.38), cells facing away contributing nothing
//!   (eq 3.9). Prints one line `X_raw Y_raw I_raw` (before quantisation and saturation).
//! - `--inverse X_RAW,Y_RAW`: the inverse (eqs 5.35-5.40) with the Appendix B table of the
//!   level; prints the unit line-of-sight vector from the head `d_N`, N frame, `ux uy uz`.
//!   The weighting uses eq 5.8 at `--intensity` (default 5000); it does not move the
//!   solution, which fits X and Y exactly.

use ground::args::{finite_list, print};
use northstar_model::nalgebra::Vector3;
use northstar_model::{
    forward_in, inverse, noise, CalibrationTable, InverseOptions, LedEmitter, RawXyi,
    SensitivityLevel,
};

/// `ground model ...`: which model to evaluate.
#[derive(Debug, clap::Subcommand)]
pub enum ModelCmd {
    /// Northstar II model with the Appendix B calibration of a sensitivity level.
    Northstar(NorthstarArgs),
}

/// `ground model northstar`.
#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("evaluate").required(true).args(["beacon", "inverse"])))]
pub struct NorthstarArgs {
    /// Sensitivity level (1-4) whose Appendix B table is used.
    #[arg(long, value_name = "S", value_parser = level)]
    sensitivity: SensitivityLevel,
    /// Beacon at X,Y,Z inches in the sensor N frame, P0 = 1, LED along -Z; prints
    /// `X_raw Y_raw I_raw` (detailed model, eqs 5.10-5.18, B.2-B.4).
    #[arg(long, value_name = "X,Y,Z", value_parser = finite_list::<3>, allow_hyphen_values = true)]
    beacon: Option<[f64; 3]>,
    /// Raw X,Y; prints the unit line of sight `ux uy uz` from the sensor head d_N
    /// (inverse, eqs 5.35-5.40).
    #[arg(long, value_name = "X_RAW,Y_RAW", value_parser = finite_list::<2>, allow_hyphen_values = true)]
    inverse: Option<[f64; 2]>,
    /// Intensity for the eq 5.8 weighting of --inverse (does not move the solution).
    #[arg(long, value_name = "I", default_value_t = 5000.0, value_parser = positive, requires = "inverse")]
    intensity: f64,
}

fn level(s: &str) -> Result<SensitivityLevel, String> {
    s.parse::<u8>()
        .ok()
        .and_then(SensitivityLevel::from_number)
        .ok_or_else(|| format!("'{s}' is not a sensitivity level: allowed 1-4"))
}

fn positive(s: &str) -> Result<f64, String> {
    let [v] = finite_list::<1>(s)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(format!("{s} is out of range: allowed more than 0"))
    }
}

/// What the command line asks for.
#[derive(Debug, PartialEq)]
enum Request {
    Forward(SensitivityLevel, [f64; 3]),
    Inverse(SensitivityLevel, [f64; 2], f64),
}

impl NorthstarArgs {
    fn request(&self) -> Request {
        match (self.beacon, self.inverse) {
            (Some(b), _) => Request::Forward(self.sensitivity, b),
            (None, xy) => {
                // The argument group makes one of the two present.
                Request::Inverse(self.sensitivity, xy.unwrap_or_default(), self.intensity)
            }
        }
    }
}

/// The output line for a request (separate from printing so it can be tested).
fn evaluate(request: &Request) -> Result<String, String> {
    match *request {
        Request::Forward(level, [x, y, z]) => {
            let table = CalibrationTable::appendix_b(level);
            let raw = forward_in(
                &table,
                &Vector3::new(x, y, z),
                &LedEmitter::facing_sensor(1.0),
            )
            .map_err(|e| format!("forward model: {e}"))?;
            Ok(format!("{:.4} {:.4} {:.4}", raw.x, raw.y, raw.i))
        }
        Request::Inverse(level, xy, intensity) => {
            let table = CalibrationTable::appendix_b(level);
            let raw = RawXyi {
                x: xy[0],
                y: xy[1],
                i: intensity,
            };
            let r = noise::xy_covariance_raw(level, &raw);
            let los = inverse(&table, xy, &r, &InverseOptions::default())
                .map_err(|e| format!("inverse: {e}"))?;
            let u = los.unit_n;
            Ok(format!("{:.9} {:.9} {:.9}", u.x, u.y, u.z))
        }
    }
}

/// Entry point.
pub fn run(cmd: &ModelCmd) -> Result<(), String> {
    let ModelCmd::Northstar(a) = cmd;
    let line = evaluate(&a.request())?;
    print(&format!("{line}\n"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, clap::Parser)]
    struct Top {
        #[command(subcommand)]
        model: ModelCmd,
    }

    fn parse(s: &str) -> Result<Request, clap::Error> {
        let words = std::iter::once("model").chain(s.split_whitespace());
        let top = <Top as clap::Parser>::try_parse_from(words)?;
        let ModelCmd::Northstar(a) = top.model;
        Ok(a.request())
    }

    #[test]
    fn parses_both_forms_and_rejects_bad_input() {
        assert_eq!(
            parse("northstar --sensitivity 2 --beacon 1,2,10").unwrap(),
            Request::Forward(SensitivityLevel::L2, [1.0, 2.0, 10.0])
        );
        assert_eq!(
            parse("northstar --inverse 100,-50 --sensitivity 1").unwrap(),
            Request::Inverse(SensitivityLevel::L1, [100.0, -50.0], 5000.0)
        );
        assert_eq!(
            parse("northstar --sensitivity 1 --beacon -1,0,9").unwrap(),
            Request::Forward(SensitivityLevel::L1, [-1.0, 0.0, 9.0])
        );
        for bad in [
            "",
            "sun --sensitivity 1 --beacon 0,0,1",
            "northstar --sensitivity 5 --beacon 0,0,1",
            "northstar --sensitivity 1 --beacon 0,0",
            "northstar --sensitivity 1 --beacon 0,nan,1",
            "northstar --sensitivity 1",
            "northstar --sensitivity 1 --beacon 0,0,1 --inverse 0,0",
            "northstar --sensitivity 1 --inverse 0,0 --intensity -3",
            "northstar --sensitivity",
        ] {
            assert!(parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn errors_from_the_model_are_reported() {
        let behind = Request::Forward(SensitivityLevel::L1, [0.6, 0.0, -10.0]);
        assert!(evaluate(&behind).is_err());
        let far_out = Request::Inverse(SensitivityLevel::L1, [32000.0, 32000.0], 5000.0);
        assert!(evaluate(&far_out).is_err());
    }
}
