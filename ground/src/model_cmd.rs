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

use northstar_model::nalgebra::Vector3;
use northstar_model::{
    forward_in, inverse, noise, CalibrationTable, InverseOptions, LedEmitter, RawXyi,
    SensitivityLevel,
};

/// Usage text shown by `ground --help`.
pub const USAGE: &str = "\
ground model northstar --sensitivity S (--beacon X,Y,Z | --inverse X_RAW,Y_RAW [--intensity I])
  Northstar II model with the Appendix B calibration of sensitivity level S (1-4).
  --beacon X,Y,Z         beacon at X,Y,Z inches in the sensor N frame, P0 = 1, LED along -Z;
                         prints `X_raw Y_raw I_raw` (detailed model, eqs 5.10-5.18, B.2-B.4)
  --inverse X_RAW,Y_RAW  prints the unit line of sight `ux uy uz` from the sensor head d_N
                         (inverse, eqs 5.35-5.40); --intensity I (default 5000) sets the
                         eq 5.8 weighting";

/// What the command line asks for.
#[derive(Debug, PartialEq)]
enum Request {
    Forward(SensitivityLevel, [f64; 3]),
    Inverse(SensitivityLevel, [f64; 2], f64),
}

fn parse_list<const N: usize>(flag: &str, text: &str) -> Result<[f64; N], String> {
    let parts: Vec<&str> = text.split(',').collect();
    if parts.len() != N {
        return Err(format!(
            "{flag} needs {N} comma-separated numbers, got '{text}'"
        ));
    }
    let mut out = [0.0; N];
    for (slot, part) in out.iter_mut().zip(parts) {
        let v: f64 = part
            .trim()
            .parse()
            .map_err(|_| format!("{flag}: '{part}' is not a number"))?;
        if !v.is_finite() {
            return Err(format!("{flag}: '{part}' is not finite"));
        }
        *slot = v;
    }
    Ok(out)
}

fn parse(args: &[String]) -> Result<Request, String> {
    let mut it = args.iter();
    match it.next().map(String::as_str) {
        Some("northstar") => {}
        Some(other) => return Err(format!("unknown model '{other}' (only 'northstar')")),
        None => return Err(format!("missing model name\n{USAGE}")),
    }
    let (mut level, mut beacon, mut inv, mut intensity) = (None, None, None, 5000.0);
    while let Some(flag) = it.next() {
        let value = it.next().ok_or_else(|| format!("{flag} needs a value"))?;
        match flag.as_str() {
            "--sensitivity" => {
                let n: u8 = value
                    .parse()
                    .map_err(|_| format!("--sensitivity: '{value}' is not 1-4"))?;
                level = Some(
                    SensitivityLevel::from_number(n)
                        .ok_or_else(|| format!("--sensitivity: '{value}' is not 1-4"))?,
                );
            }
            "--beacon" => beacon = Some(parse_list::<3>("--beacon", value)?),
            "--inverse" => inv = Some(parse_list::<2>("--inverse", value)?),
            "--intensity" => {
                let [i] = parse_list::<1>("--intensity", value)?;
                if i <= 0.0 {
                    return Err("--intensity must be positive".into());
                }
                intensity = i;
            }
            other => return Err(format!("unknown option '{other}'\n{USAGE}")),
        }
    }
    let level = level.ok_or("--sensitivity S is required")?;
    match (beacon, inv) {
        (Some(b), None) => Ok(Request::Forward(level, b)),
        (None, Some(xy)) => Ok(Request::Inverse(level, xy, intensity)),
        _ => Err(format!(
            "give exactly one of --beacon or --inverse\n{USAGE}"
        )),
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
pub fn run(args: &[String]) -> Result<(), String> {
    let line = evaluate(&parse(args)?)?;
    println!("{line}");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(s: &str) -> Vec<String> {
        s.split_whitespace().map(String::from).collect()
    }

    #[test]
    fn parses_both_forms_and_rejects_bad_input() {
        assert_eq!(
            parse(&args("northstar --sensitivity 2 --beacon 1,2,10")),
            Ok(Request::Forward(SensitivityLevel::L2, [1.0, 2.0, 10.0]))
        );
        assert_eq!(
            parse(&args("northstar --inverse 100,-50 --sensitivity 1")),
            Ok(Request::Inverse(
                SensitivityLevel::L1,
                [100.0, -50.0],
                5000.0
            ))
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
            assert!(parse(&args(bad)).is_err(), "{bad}");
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
