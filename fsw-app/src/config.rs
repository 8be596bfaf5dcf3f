//! The configuration of `fsw-app run`: the default for a number of sensors (the case
//! study of section VI.B) and a `--config` TOML file laid over it.
//!
//! A file is checked field by field as it is read (an error names the path of the bad
//! field, and unknown keys are refused), then by [`fsw_core::AppConfig::validate`], then
//! against the number of `--sensor` devices. It is pure (text in, configuration or a
//! worded [`ConfigError`] out), so the `app_config` fuzz target (docs/fuzzing.md) calls
//! exactly what the bench run calls.

use fsw_core::{AppConfig, SensorSetup, TmFraming};
use nav_types::units::inches_to_metres;

/// The case study's sensor baseline (X_d = [+-5 0 0] in), inches.
pub const CASE_STUDY_BASELINE_IN: f64 = 10.0;

/// Why a configuration was refused; every message is one line and names the file (its
/// `origin`) and the field.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// A sensor count the app cannot hold.
    #[error("the app takes 1 to {max} sensors, not {found}", max = fsw_core::MAX_SENSORS)]
    SensorCount {
        /// Sensors asked for.
        found: usize,
    },
    /// The text is not TOML.
    #[error("{origin}{at}: {message}", at = .line.map_or(String::new(), |l| format!(":{l}")))]
    Syntax {
        /// The file.
        origin: String,
        /// Line of the error (1-based), when the parser gave a position.
        line: Option<usize>,
        /// What the TOML parser reported.
        message: String,
    },
    /// A field of the wrong type or value.
    #[error("{origin}: {path}: {message}")]
    Field {
        /// The file.
        origin: String,
        /// Path of the field, e.g. `sensors[0].driver.baud`.
        path: String,
        /// What was wrong.
        message: String,
    },
    /// Keys the configuration does not have (typos).
    #[error("{origin}: unknown key(s) {}", .keys.join(", "))]
    UnknownKeys {
        /// The file.
        origin: String,
        /// Their paths.
        keys: Vec<String>,
    },
    /// Every field reads, but the whole is refused by [`AppConfig::validate`].
    #[error("{origin}: {error}")]
    Invalid {
        /// The file.
        origin: String,
        /// What the validator refused.
        #[source]
        error: fsw_core::AppConfigError,
    },
    /// The file configures another number of sensors than there are devices.
    #[error(
        "{origin}: configures {configured} sensor(s) but {devices} --sensor device(s) were given"
    )]
    DeviceCount {
        /// The file.
        origin: String,
        /// Sensors in the file.
        configured: usize,
        /// Devices on the command line.
        devices: usize,
    },
    /// A configuration that cannot be written as TOML (not expected: every field has a
    /// TOML form).
    #[error("{origin}: cannot write the configuration as TOML: {message}")]
    Write {
        /// The file (or `--print-config`).
        origin: String,
        /// What the TOML writer reported.
        message: String,
    },
}

/// The default configuration for `sensors` sensors: [`AppConfig::case_study`] (section
/// VI.B, SPEC.md 4.1, in metres: beacons R1..R5 of eqs 6.10-6.14 on the Table XII ids,
/// Table XI/XII driver settings at 115200 baud, 50 Hz base tick, 5 Hz navigation, 1 Hz
/// housekeeping, Table XIV noise), with the sensors on the chaser's X axis 10 in apart,
/// centred on the origin, `A_d` = identity, unit ids 0, 1, ... (two sensors: exactly the
/// case study's X_d = [+5 0 0] and [-5 0 0] in; one: at the origin), and the framing asked.
pub fn default_config(sensors: usize, framing: TmFraming) -> Result<AppConfig, ConfigError> {
    let mut cfg = AppConfig::case_study();
    let template = match cfg.sensors.first() {
        Some(t) if (1..=fsw_core::MAX_SENSORS).contains(&sensors) => t.clone(),
        _ => return Err(ConfigError::SensorCount { found: sensors }),
    };
    cfg.sensors.clear();
    let centre = (sensors as f64 - 1.0) / 2.0;
    for k in 0..sensors {
        let x_in = (centre - k as f64) * CASE_STUDY_BASELINE_IN;
        let _ = cfg.sensors.push(SensorSetup {
            unit_id: k as u32,
            position_m: [inches_to_metres(x_in), 0.0, 0.0],
            ..template.clone()
        });
    }
    cfg.health.sensor_count = sensors as u8;
    cfg.telemetry.framing = framing;
    cfg.validate().map_err(|error| ConfigError::Invalid {
        origin: "the default configuration".into(),
        error,
    })?;
    Ok(cfg)
}

/// Keys present in `input` that deserialising into the configuration ignored (typos),
/// found by comparing the input's tables with the parsed configuration written back out.
fn unknown_keys(input: &toml::Value, parsed: &toml::Value, path: &str, out: &mut Vec<String>) {
    match (input, parsed) {
        (toml::Value::Table(a), toml::Value::Table(b)) => {
            for (k, v) in a {
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                match b.get(k) {
                    Some(w) => unknown_keys(v, w, &p, out),
                    None => out.push(p),
                }
            }
        }
        (toml::Value::Array(a), toml::Value::Array(b)) => {
            for (i, (v, w)) in a.iter().zip(b).enumerate() {
                unknown_keys(v, w, &format!("{path}[{i}]"), out);
            }
        }
        _ => {}
    }
}

/// Lays `over` onto `base`: tables key by key, arrays of tables element by element (an
/// element beyond the base's takes the base's last one as its defaults; the array takes
/// the length of `over`), anything else replaced.
fn merge_onto(base: &mut toml::Value, over: toml::Value) {
    use toml::Value;
    match (base, over) {
        (Value::Table(b), Value::Table(o)) => {
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(bv) => merge_onto(bv, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (Value::Array(b), Value::Array(o))
            if !b.is_empty() && b.iter().chain(o.iter()).all(Value::is_table) =>
        {
            let template = b.last().cloned().unwrap_or(Value::Boolean(false));
            let merged = o
                .into_iter()
                .enumerate()
                .map(|(i, v)| {
                    let mut e = b.get(i).cloned().unwrap_or_else(|| template.clone());
                    merge_onto(&mut e, v);
                    e
                })
                .collect();
            *b = merged;
        }
        (b, o) => *b = o,
    }
}

/// One line of a parser's message (they may span lines: a line and a caret).
fn one_line(message: &str) -> String {
    message.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// Parses a TOML [`AppConfig`] laid over `base` (keys the file leaves out keep the base's
/// values, so a bench file holds only what differs, typically the mounts and the target)
/// and validates it. `origin` names the file in errors, which are one line and name the
/// path of the bad field.
pub fn parse_config(text: &str, origin: &str, base: &AppConfig) -> Result<AppConfig, ConfigError> {
    let write = |e: toml::ser::Error| ConfigError::Write {
        origin: origin.into(),
        message: one_line(&e.to_string()),
    };
    let input: toml::Value = toml::from_str(text).map_err(|e| {
        // Counted in bytes: a span need not fall on a character boundary of `text`.
        let line = e.span().map(|s| {
            let head = text.as_bytes().get(..s.start).unwrap_or(text.as_bytes());
            head.iter().filter(|&&b| b == b'\n').count() + 1
        });
        ConfigError::Syntax {
            origin: origin.into(),
            line,
            message: one_line(e.message()),
        }
    })?;
    let mut merged = toml::Value::try_from(base).map_err(write)?;
    merge_onto(&mut merged, input.clone());
    let cfg: AppConfig =
        serde_path_to_error::deserialize(merged).map_err(|e| ConfigError::Field {
            origin: origin.into(),
            path: e.path().to_string(),
            message: one_line(e.into_inner().message()),
        })?;
    let back = toml::Value::try_from(&cfg).map_err(write)?;
    let mut keys = Vec::new();
    unknown_keys(&input, &back, "", &mut keys);
    if !keys.is_empty() {
        return Err(ConfigError::UnknownKeys {
            origin: origin.into(),
            keys,
        });
    }
    // Frequency ids are checked against Table XXV as they are deserialised (nav-types).
    cfg.validate().map_err(|error| ConfigError::Invalid {
        origin: origin.into(),
        error,
    })?;
    Ok(cfg)
}

/// What `fsw-app run --config` does with a file's text for `devices` `--sensor` devices:
/// lays it over [`default_config`] for that many sensors (CCSDS framing; `--framing`
/// overrides later), validates it, and checks it configures one sensor per device.
pub fn load(text: &str, origin: &str, devices: usize) -> Result<AppConfig, ConfigError> {
    let base = default_config(devices, TmFraming::Ccsds)?;
    let cfg = parse_config(text, origin, &base)?;
    if cfg.sensors.len() != devices {
        return Err(ConfigError::DeviceCount {
            origin: origin.into(),
            configured: cfg.sensors.len(),
            devices,
        });
    }
    Ok(cfg)
}

/// The configuration as TOML (what `--print-config` writes).
pub fn config_to_toml(cfg: &AppConfig) -> Result<String, ConfigError> {
    toml::to_string(cfg).map_err(|e| ConfigError::Write {
        origin: "--print-config".into(),
        message: one_line(&e.to_string()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_config_is_the_case_study_in_metres() {
        let c = default_config(2, TmFraming::Ccsds).unwrap();
        assert_eq!(c, AppConfig::case_study());
        assert_eq!(c.sensors[0].position_m, [0.127, 0.0, 0.0]);
        assert_eq!(c.sensors[1].position_m, [-0.127, 0.0, 0.0]);
        assert_eq!(c.beacons[0].position_m, [0.0, 0.0, -0.127]);
        assert_eq!(c.beacons[1].position_m, [-0.0635, 0.0, 0.0]);
        assert_eq!(c.beacons.len(), 5);
        assert_eq!(c.rates.nav_period_us(), 200_000);
        assert_eq!(c.sensors[0].driver.baud, 115_200);
        let one = default_config(1, TmFraming::Mavlink).unwrap();
        assert_eq!(one.sensors[0].position_m, [0.0; 3]);
        assert_eq!(one.health.sensor_count, 1);
        let three = default_config(3, TmFraming::Ccsds).unwrap();
        assert_eq!(three.sensors[2].position_m, [-0.254, 0.0, 0.0]);
        assert_eq!(three.sensors[2].unit_id, 2);
        assert_eq!(one.telemetry.framing, TmFraming::Mavlink);
        for bad in [0, fsw_core::MAX_SENSORS + 1] {
            let e = default_config(bad, TmFraming::Ccsds).unwrap_err();
            assert_eq!(e, ConfigError::SensorCount { found: bad });
            assert!(e.to_string().contains(&format!("not {bad}")), "{e}");
        }
    }

    #[test]
    fn config_round_trips_through_toml() {
        let c = default_config(2, TmFraming::Ccsds).unwrap();
        let text = config_to_toml(&c).unwrap();
        assert_eq!(parse_config(&text, "x.toml", &c).unwrap(), c);
    }

    #[test]
    fn example_config_file_is_the_default_for_two_sensors() {
        let text = include_str!("../config/bench-2-sensors.toml");
        let d = default_config(2, TmFraming::Ccsds).unwrap();
        assert_eq!(load(text, "bench-2-sensors.toml", 2).unwrap(), d);
        // Laid over the one-sensor default it must still give the two-sensor case study:
        // the file carries the whole geometry.
        let one = default_config(1, TmFraming::Ccsds).unwrap();
        let mut c = parse_config(text, "bench-2-sensors.toml", &one).unwrap();
        c.health.sensor_count = 2;
        assert_eq!(c, d);
        // One --sensor device for a file of two sensors is refused, in words.
        let e = load(text, "b.toml", 1).unwrap_err().to_string();
        assert_eq!(
            e,
            "b.toml: configures 2 sensor(s) but 1 --sensor device(s) were given"
        );
    }

    #[test]
    fn a_partial_file_keeps_the_defaults_it_leaves_out() {
        let base = default_config(2, TmFraming::Ccsds).unwrap();
        let text = "[[sensors]]\nposition_m = [0.2, 0.0, 0.0]\n[[sensors]]\nunit_id = 7\n\
                    [sensors.driver]\nbaud = 57600\n[telemetry]\nframing = \"Mavlink\"\n";
        let c = parse_config(text, "p.toml", &base).unwrap();
        assert_eq!(c.sensors[0].position_m, [0.2, 0.0, 0.0]);
        assert_eq!(c.sensors[0].unit_id, 0);
        assert_eq!(c.sensors[1].unit_id, 7);
        assert_eq!(c.sensors[1].driver.baud, 57_600);
        assert_eq!(c.sensors[1].driver.beacons, base.sensors[1].driver.beacons);
        assert_eq!(c.sensors[1].position_m, base.sensors[1].position_m);
        assert_eq!(c.telemetry.framing, TmFraming::Mavlink);
        assert_eq!(c.filter, base.filter);
        // One sensor in the file: one sensor configured (and health must say so).
        let e = parse_config("[[sensors]]\nunit_id = 3\n", "p.toml", &base)
            .unwrap_err()
            .to_string();
        assert!(e.contains("health.sensor_count"), "{e}");
        let typo = parse_config(
            "[[sensors]]\nposition = [0.0, 0.0, 0.0]\n[[sensors]]\n",
            "p.toml",
            &base,
        );
        assert!(typo
            .unwrap_err()
            .to_string()
            .contains("unknown key(s) sensors[0].position"));
        // Three sensors in a file, health agreeing, for two devices: the device count.
        let three =
            "[[sensors]]\n[[sensors]]\n[[sensors]]\nunit_id = 2\n[health]\nsensor_count = 3\n";
        assert_eq!(
            load(three, "t.toml", 2),
            Err(ConfigError::DeviceCount {
                origin: "t.toml".into(),
                configured: 3,
                devices: 2
            })
        );
    }

    #[test]
    fn config_errors_name_the_bad_field() {
        let c = default_config(2, TmFraming::Ccsds).unwrap();
        let text = config_to_toml(&c).unwrap();
        let err = |t: &str| parse_config(t, "x.toml", &c).unwrap_err().to_string();
        let bad_type = text.replacen("base_rate_hz = 50", "base_rate_hz = \"fast\"", 1);
        let e = err(&bad_type);
        assert!(e.contains("x.toml: rates.base_rate_hz"), "{e}");
        assert!(!e.contains('\n'), "{e}");
        let e = err(&text.replacen("nav_divisor", "nav_divisr", 1));
        assert!(e.contains("nav_divis"), "{e}");
        let e = err(&text.replacen("baud = 115200", "baud = 300", 1));
        assert!(
            e.contains("sensors[0].driver: baud rate 300 is not one of Table XI"),
            "{e}"
        );
        let e = err(&format!("{text}\n[surprise]\nx = 1\n"));
        assert!(e.contains("unknown key(s) surprise"), "{e}");
        let bad_id = text
            .replace("beacons = [0, 1, 2, 3, 4]", "beacons = [0, 1, 2, 3]")
            .replacen("frequency = 4", "frequency = 200", 1);
        let e = err(&bad_id);
        assert!(e.contains("beacons[4].frequency: frequency id 200"), "{e}");
        let e = err("rates = [");
        assert!(e.starts_with("x.toml:1:"), "{e}");
        assert!(!e.contains('\n'), "{e}");
        // An error after a multi-byte character: the line is counted, nothing panics.
        let e = err("# é\n# ü\nrates = [");
        assert!(e.starts_with("x.toml:3:"), "{e}");
    }

    #[test]
    fn the_fusion_mode_is_pose_unless_the_file_says_line_of_sight() {
        let base = default_config(2, TmFraming::Ccsds).unwrap();
        assert_eq!(base.nav.fusion, fsw_core::Fusion::Pose);
        assert!(config_to_toml(&base).unwrap().contains("fusion = \"pose\""));
        let c = parse_config("[nav]\nfusion = \"line-of-sight\"\n", "f.toml", &base).unwrap();
        assert_eq!(c.nav.fusion, fsw_core::Fusion::LineOfSight);
        let e = parse_config("[nav]\nfusion = \"los\"\n", "f.toml", &base)
            .unwrap_err()
            .to_string();
        assert!(e.contains("f.toml: nav.fusion"), "{e}");
        assert!(e.contains("`pose`") && e.contains("`line-of-sight`"), "{e}");
        // Warm feedback passes would fuse lines of sight corrected at GLSDC's own pose.
        let e = parse_config(
            "[nav]\nfusion = \"line-of-sight\"\nwarm_feedback_passes = 1\n",
            "f.toml",
            &base,
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("nav.warm_feedback_passes must be 0 (found 1)"),
            "{e}"
        );
    }
}
