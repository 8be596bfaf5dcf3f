//! Scenario validation: every field checked, and every combination the SIL or the app
//! under test cannot run refused with the field's path, the value found and what is
//! allowed (docs/sil.md, "Validation").

use super::*;

impl Scenario {
    /// Checks every field; the first problem found is returned.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        if let Some(f) = &self.filter {
            for (name, v) in [
                ("filter.accel_psd_m2_s3", f.accel_psd_m2_s3),
                (
                    "filter.angular_accel_psd_rad2_s3",
                    f.angular_accel_psd_rad2_s3,
                ),
            ] {
                let Some(v) = v else { continue };
                if !(v.is_finite() && v >= 0.0) {
                    return Err(ScenarioError {
                        path: name.into(),
                        reason: format!("{v} is not a finite, non-negative density"),
                    });
                }
            }
            let max = nav_filter::config::MAX_INIT_WINDOW_FIXES;
            if let Some(n) = f.init_window_fixes.filter(|n| !(1..=max).contains(n)) {
                return Err(ScenarioError {
                    path: "filter.init_window_fixes".into(),
                    reason: format!("{n} is outside 1 to {max}"),
                });
            }
        }
        self.validate_name()?;
        self.validate_rates()?;
        self.validate_duration()?;
        positive_finite_at_least(
            "noise.frequency_division_inflation",
            self.noise.frequency_division_inflation,
            1.0,
        )?;
        self.validate_beacons()?;
        self.validate_sensors()?;
        self.validate_trajectory()?;
        validate_attitude(&self.target_attitude)?;
        self.validate_faults()?;
        validate_dispersion(&self.dispersion)?;
        validate_report(&self.report)?;
        self.validate_initial_view()
    }

    fn validate_name(&self) -> Result<(), ScenarioError> {
        if self.name.trim().is_empty() {
            return Err(ScenarioError::new("name", "must not be empty"));
        }
        if self.name.len() > MAX_NAME_LEN {
            return Err(ScenarioError::new(
                "name",
                format!(
                    "{} characters; at most {MAX_NAME_LEN} (it names the output directory)",
                    self.name.len()
                ),
            ));
        }
        if !self
            .name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            return Err(ScenarioError::new(
                "name",
                format!(
                    "\"{}\": only ASCII letters, digits, '-' and '_' (it names the output directory)",
                    self.name.escape_default()
                ),
            ));
        }
        Ok(())
    }

    /// Long enough for the app to configure its sensors and the report to judge a sample;
    /// short enough that the decoded samples the report is built from fit in memory.
    fn validate_duration(&self) -> Result<(), ScenarioError> {
        positive("duration_s", self.duration_s)?;
        let min = MIN_DURATION_S.max(self.report.settle_s);
        if self.duration_s <= min {
            return Err(ScenarioError::new(
                "duration_s",
                format!(
                    "{} s is too short: allowed above {min} s (the app configures its sensors \
                     before its first fix, so a run needs at least {MIN_DURATION_S} s, and more \
                     than report.settle_s = {} s to judge any sample)",
                    self.duration_s, self.report.settle_s
                ),
            ));
        }
        let max = MAX_NAV_SAMPLES / self.app.nav_rate_hz;
        if self.duration_s > max {
            return Err(ScenarioError::new(
                "duration_s",
                format!(
                    "{} s at app.nav_rate_hz = {} Hz is more than {MAX_NAV_SAMPLES:e} navigation \
                     samples; allowed up to {max} s (the report holds every sample in memory)",
                    self.duration_s, self.app.nav_rate_hz
                ),
            ));
        }
        Ok(())
    }

    /// At t = 0, without dispersion or faults, the sensors together must see enough
    /// beacons, bright enough to read, for a pose: a target behind the sensors, outside
    /// their fields of view, with its LEDs facing away or too dim would run to a report of
    /// nothing but GLSDC failures.
    fn validate_initial_view(&self) -> Result<(), ScenarioError> {
        let clear = Scenario {
            faults: Vec::new(),
            ..self.clone()
        };
        let truth = crate::truth::Truth::new(&clear, &crate::truth::InitialOffsets::default())?;
        let state = truth.state(0.0);
        let mut view = Vec::new();
        let (mut seen, mut dim): (Vec<FrequencyId>, Vec<FrequencyId>) = (Vec::new(), Vec::new());
        for i in 0..self.sensors.len() {
            let levels = match self.sensitivity(i) {
                Some(SensitivitySetting::Fixed(l)) => vec![l],
                _ => SensitivityLevel::ALL.to_vec(),
            };
            truth.beacons_in_view(i, &state, &mut view);
            for b in &view {
                let r = b.position_n_m.norm();
                let brightest = levels
                    .iter()
                    .map(|l| crate::truth::intensity_for_power(b.led.power, r, *l))
                    .fold(0.0, f64::max);
                let list = if brightest >= MIN_INTENSITY_RAW {
                    &mut seen
                } else {
                    &mut dim
                };
                if !list.contains(&b.frequency) {
                    list.push(b.frequency);
                }
            }
        }
        if seen.len() < MIN_BEACONS_IN_VIEW {
            let dim = dim.iter().filter(|f| !seen.contains(f)).count();
            return Err(ScenarioError::new(
                "trajectory",
                format!(
                    "at t = 0 the sensors see {} distinct beacon(s) bright enough to read, and {dim} \
                     more below {MIN_INTENSITY_RAW} raw intensity (target at {:.3?} m, chaser \
                     frame); a pose needs at least {MIN_BEACONS_IN_VIEW}: the target is behind \
                     the sensors, outside their fields of view, its LEDs face away or are too \
                     dim (beacons[].led_power)",
                    seen.len(),
                    [state.position_m.x, state.position_m.y, state.position_m.z]
                ),
            ));
        }
        Ok(())
    }

    fn validate_rates(&self) -> Result<(), ScenarioError> {
        let a = &self.app;
        let base = a.base_rate_hz;
        positive("app.base_rate_hz", base)?;
        let (lo, hi) = BASE_RATE_HZ;
        if !(lo..=hi).contains(&base) || base.fract() != 0.0 || 1.0e6 % base != 0.0 {
            return Err(ScenarioError::new(
                "app.base_rate_hz",
                format!(
                    "{base} Hz: the app's executive runs at a whole number of Hz in {lo}-{hi} \
                     that divides 1000000 (a whole number of microseconds per tick)"
                ),
            ));
        }
        if base < SIL_MIN_BASE_RATE_HZ {
            return Err(ScenarioError::new(
                "app.base_rate_hz",
                format!(
                    "{base} Hz: the SIL runs at least {SIL_MIN_BASE_RATE_HZ:.2} Hz (a command and \
                     its ack take two ticks, which must fit in the driver's {} ms ack timeout)",
                    DRIVER_ACK_TIMEOUT_US / 1000.0
                ),
            ));
        }
        if base > SIL_MAX_BASE_RATE_HZ {
            return Err(ScenarioError::new(
                "app.base_rate_hz",
                format!(
                    "{base} Hz: the SIL runs at most {SIL_MAX_BASE_RATE_HZ} Hz (its serial links \
                     deliver whole bytes per tick, and at the sensors' 1200-baud power-on rate a \
                     faster tick gets none)"
                ),
            ));
        }
        for (name, r) in [
            ("app.nav_rate_hz", a.nav_rate_hz),
            ("app.housekeeping_rate_hz", a.housekeeping_rate_hz),
        ] {
            positive(name, r)?;
            if r > base {
                return Err(ScenarioError::new(
                    name,
                    format!("{r} Hz is faster than app.base_rate_hz ({base} Hz)"),
                ));
            }
            let ratio = base / r;
            if (ratio - ratio.round()).abs() > 1e-9 * ratio || ratio.round() > MAX_DIVISOR {
                return Err(ScenarioError::new(
                    name,
                    format!(
                        "{r} Hz: must divide app.base_rate_hz by a whole number 1-{MAX_DIVISOR} \
                         ({base} / {r} = {ratio})"
                    ),
                ));
            }
        }
        if a.nav_rate_hz < MIN_NAV_RATE_HZ {
            return Err(ScenarioError::new(
                "app.nav_rate_hz",
                format!(
                    "{} Hz: allowed from {MIN_NAV_RATE_HZ} Hz (the filter propagates at most 1 s \
                     per step)",
                    a.nav_rate_hz
                ),
            ));
        }
        if a.housekeeping_rate_hz > a.nav_rate_hz {
            return Err(ScenarioError::new(
                "app.housekeeping_rate_hz",
                format!(
                    "{} Hz is faster than app.nav_rate_hz ({} Hz); the app runs housekeeping \
                     at most as often as navigation",
                    a.housekeeping_rate_hz, a.nav_rate_hz
                ),
            ));
        }
        Ok(())
    }

    fn validate_beacons(&self) -> Result<(), ScenarioError> {
        let (lo, hi) = BEACON_COUNT;
        if !(lo..=hi).contains(&self.beacons.len()) {
            return Err(ScenarioError::new(
                "beacons",
                format!(
                    "{} given; allowed {lo}-{hi} (a pose needs {lo}, the app holds {hi})",
                    self.beacons.len()
                ),
            ));
        }
        for (i, b) in self.beacons.iter().enumerate() {
            let p = format!("beacons[{i}]");
            if FrequencyId::new(b.frequency_id).is_none() {
                return Err(ScenarioError::new(
                    format!("{p}.frequency_id"),
                    format!(
                        "{} is not one of the 40 ids 0-39 (Table XXV)",
                        b.frequency_id
                    ),
                ));
            }
            if let Some(j) = self.beacons[..i]
                .iter()
                .position(|o| o.frequency_id == b.frequency_id)
            {
                return Err(ScenarioError::new(
                    format!("{p}.frequency_id"),
                    format!("{} already used by beacons[{j}]", b.frequency_id),
                ));
            }
            one_position(&p, b.position_in, b.position_m, "position")?;
            nonzero_vector(&format!("{p}.led_axis"), b.led_axis)?;
            match (b.led_power, b.led_hold_intensity_raw) {
                (Some(_), Some(_)) => {
                    return Err(ScenarioError::new(
                        format!("{p}.led_power"),
                        "give led_power or led_hold_intensity_raw, not both",
                    ))
                }
                (None, None) => {
                    return Err(ScenarioError::new(
                        format!("{p}.led_power"),
                        "missing: give led_power or led_hold_intensity_raw",
                    ))
                }
                (Some(w), None) => positive(&format!("{p}.led_power"), w)?,
                (None, Some(i)) => {
                    positive(&format!("{p}.led_hold_intensity_raw"), i)?;
                    if i > 65_535.0 {
                        return Err(ScenarioError::new(
                            format!("{p}.led_hold_intensity_raw"),
                            "above the u16 intensity range",
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    fn validate_sensors(&self) -> Result<(), ScenarioError> {
        if self.sensors.is_empty() || self.sensors.len() > MAX_SENSORS {
            return Err(ScenarioError::new(
                "sensors",
                format!(
                    "{} given; allowed 1-{MAX_SENSORS} (what the app's sensor table holds)",
                    self.sensors.len()
                ),
            ));
        }
        for (i, s) in self.sensors.iter().enumerate() {
            let p = format!("sensors[{i}]");
            if let Some(j) = self.sensors[..i].iter().position(|o| o.id == s.id) {
                return Err(ScenarioError::new(
                    format!("{p}.id"),
                    format!("{} already used by sensors[{j}]", s.id),
                ));
            }
            one_position(&p, s.position_in, s.position_m, "position")?;
            finite_vector(&format!("{p}.attitude_mrp"), s.attitude_mrp)?;
            sensitivity_setting(&s.sensitivity)
                .map_err(|r| ScenarioError::new(format!("{p}.sensitivity"), r))?;
            let n = s.frequency_ids.len();
            if n < BEACONS_PER_SENSOR.0 || n > BEACONS_PER_SENSOR.1 {
                return Err(ScenarioError::new(
                    format!("{p}.frequency_ids"),
                    format!(
                        "{n} given; a Northstar tracks {}-{} beacons (Table XII)",
                        BEACONS_PER_SENSOR.0, BEACONS_PER_SENSOR.1
                    ),
                ));
            }
            for (k, f) in s.frequency_ids.iter().enumerate() {
                let fp = format!("{p}.frequency_ids[{k}]");
                if !self.beacons.iter().any(|b| b.frequency_id == *f) {
                    return Err(ScenarioError::new(
                        fp,
                        format!("no beacon has frequency id {f}"),
                    ));
                }
                if s.frequency_ids[..k].contains(f) {
                    return Err(ScenarioError::new(fp, format!("{f} listed twice")));
                }
            }
            positive(&format!("{p}.fov_half_angle_deg"), s.fov_half_angle_deg)?;
            if s.fov_half_angle_deg > 90.0 {
                return Err(ScenarioError::new(
                    format!("{p}.fov_half_angle_deg"),
                    "above 90 deg (the sensor sees nothing behind its board)",
                ));
            }
            if !ALLOWED_BAUD.contains(&s.baud) {
                return Err(ScenarioError::new(
                    format!("{p}.baud"),
                    format!("{} is not one of {ALLOWED_BAUD:?}", s.baud),
                ));
            }
            if s.samples_n < SAMPLES_N_RANGE.0 || s.samples_n > SAMPLES_N_RANGE.1 {
                return Err(ScenarioError::new(
                    format!("{p}.samples_n"),
                    format!(
                        "{} outside {}-{} (section IV.C)",
                        s.samples_n, SAMPLES_N_RANGE.0, SAMPLES_N_RANGE.1
                    ),
                ));
            }
        }
        Ok(())
    }

    fn validate_trajectory(&self) -> Result<(), ScenarioError> {
        match &self.trajectory {
            TrajectoryConfig::CaseStudy {
                start_in,
                start_m,
                hold_s,
                recede_rate_in_per_s,
                recede_s,
            } => {
                let start = one_position("trajectory", *start_in, *start_m, "start")?;
                if start.iter().all(|v| *v == 0.0) {
                    return Err(ScenarioError::new(
                        "trajectory.start_in",
                        "must not be the chaser origin (it sets the recession direction)",
                    ));
                }
                non_negative("trajectory.hold_s", *hold_s)?;
                finite("trajectory.recede_rate_in_per_s", *recede_rate_in_per_s)?;
                non_negative("trajectory.recede_s", *recede_s)?;
            }
            TrajectoryConfig::ClohessyWiltshire {
                mean_motion_rad_s,
                initial_position_m,
                initial_velocity_m_s,
                arrive_position_m,
                arrive_s,
                hill_to_chaser_mrp,
            } => {
                positive("trajectory.mean_motion_rad_s", *mean_motion_rad_s)?;
                if *mean_motion_rad_s > 0.01 {
                    return Err(ScenarioError::new(
                        "trajectory.mean_motion_rad_s",
                        "above 0.01 rad/s (an orbit under 10.5 minutes)",
                    ));
                }
                finite_vector("trajectory.initial_position_m", *initial_position_m)?;
                finite_vector("trajectory.hill_to_chaser_mrp", *hill_to_chaser_mrp)?;
                if crate::run::lvlh_axes_of(*hill_to_chaser_mrp).is_none() {
                    return Err(ScenarioError::new(
                        "trajectory.hill_to_chaser_mrp",
                        crate::run::NOT_AXIS_ALIGNED,
                    ));
                }
                match (initial_velocity_m_s, arrive_position_m, arrive_s) {
                    (Some(v), None, None) => finite_vector("trajectory.initial_velocity_m_s", *v)?,
                    (None, Some(r), Some(t)) => {
                        finite_vector("trajectory.arrive_position_m", *r)?;
                        positive("trajectory.arrive_s", *t)?;
                        if crate::truth::cw_targeting_singular(*mean_motion_rad_s, *t) {
                            return Err(ScenarioError::new(
                                "trajectory.arrive_s",
                                "n * arrive_s is too close to a singular CW transfer (a multiple of 2 pi)",
                            ));
                        }
                    }
                    _ => {
                        return Err(ScenarioError::new(
                            "trajectory.initial_velocity_m_s",
                            "give either initial_velocity_m_s, or arrive_position_m with arrive_s",
                        ))
                    }
                }
            }
            TrajectoryConfig::Waypoints { points } => {
                if points.is_empty() {
                    return Err(ScenarioError::new(
                        "trajectory.points",
                        "at least one point",
                    ));
                }
                for (i, w) in points.iter().enumerate() {
                    let p = format!("trajectory.points[{i}]");
                    non_negative(&format!("{p}.t_s"), w.t_s)?;
                    if i > 0 && w.t_s <= points[i - 1].t_s {
                        return Err(ScenarioError::new(
                            format!("{p}.t_s"),
                            "times must increase strictly",
                        ));
                    }
                    one_position(&p, w.position_in, w.position_m, "position")?;
                }
            }
        }
        Ok(())
    }

    fn validate_faults(&self) -> Result<(), ScenarioError> {
        for (i, f) in self.faults.iter().enumerate() {
            let p = format!("faults[{i}]");
            if let Some(s) = f.sensor_field() {
                if !self.sensors.iter().any(|c| c.id == s) {
                    return Err(ScenarioError::new(
                        format!("{p}.sensor"),
                        format!("no sensor has id {s}"),
                    ));
                }
            }
            let start = f.start_s();
            let start_name = if matches!(f, FaultConfig::PowerCycle { .. }) {
                "at_s"
            } else {
                "start_s"
            };
            non_negative(&format!("{p}.{start_name}"), start)?;
            if start > self.duration_s {
                return Err(ScenarioError::new(
                    format!("{p}.{start_name}"),
                    format!(
                        "{start} is after the end of the run ({} s)",
                        self.duration_s
                    ),
                ));
            }
            match f {
                FaultConfig::PowerCycle { off_s, .. } => positive(&format!("{p}.off_s"), *off_s)?,
                FaultConfig::BeaconDropout {
                    frequency_id,
                    duration_s,
                    ..
                } => {
                    if let Some(fid) = frequency_id {
                        if !self.beacons.iter().any(|b| b.frequency_id == *fid) {
                            return Err(ScenarioError::new(
                                format!("{p}.frequency_id"),
                                format!("no beacon has frequency id {fid}"),
                            ));
                        }
                    }
                    opt_duration(&p, *duration_s)?;
                }
                FaultConfig::PacketLoss {
                    rate, duration_s, ..
                }
                | FaultConfig::PacketCorruption {
                    rate, duration_s, ..
                } => {
                    probability(&format!("{p}.rate"), *rate)?;
                    opt_duration(&p, *duration_s)?;
                }
                FaultConfig::Silent { duration_s, .. } | FaultConfig::Stuck { duration_s, .. } => {
                    opt_duration(&p, *duration_s)?
                }
                FaultConfig::Saturation {
                    duration_s,
                    power_scale,
                    ..
                } => {
                    opt_duration(&p, *duration_s)?;
                    positive(&format!("{p}.power_scale"), *power_scale)?;
                }
            }
        }
        Ok(())
    }
}

fn one_position(
    prefix: &str,
    inches: Option<[f64; 3]>,
    metres: Option<[f64; 3]>,
    stem: &str,
) -> Result<[f64; 3], ScenarioError> {
    match (inches, metres) {
        (Some(_), Some(_)) => Err(ScenarioError::new(
            format!("{prefix}.{stem}_m"),
            format!("give {stem}_in or {stem}_m, not both"),
        )),
        (None, None) => Err(ScenarioError::new(
            format!("{prefix}.{stem}_m"),
            format!("missing: give {stem}_in or {stem}_m"),
        )),
        (Some(v), None) => {
            finite_vector(&format!("{prefix}.{stem}_in"), v)?;
            Ok(v.map(inches_to_metres))
        }
        (None, Some(v)) => {
            finite_vector(&format!("{prefix}.{stem}_m"), v)?;
            Ok(v)
        }
    }
}

fn validate_attitude(a: &AttitudeMotionConfig) -> Result<(), ScenarioError> {
    match a {
        AttitudeMotionConfig::Fixed { mrp } => finite_vector("target_attitude.mrp", *mrp),
        AttitudeMotionConfig::ConstantRate {
            initial_mrp,
            rate_deg_s,
        } => {
            finite_vector("target_attitude.initial_mrp", *initial_mrp)?;
            finite_vector("target_attitude.rate_deg_s", *rate_deg_s)
        }
        AttitudeMotionConfig::Tumbling {
            initial_mrp,
            initial_rate_deg_s,
            inertia_kg_m2,
        } => {
            finite_vector("target_attitude.initial_mrp", *initial_mrp)?;
            finite_vector("target_attitude.initial_rate_deg_s", *initial_rate_deg_s)?;
            for (k, j) in inertia_kg_m2.iter().enumerate() {
                positive(&format!("target_attitude.inertia_kg_m2[{k}]"), *j)?;
            }
            let [a, b, c] = *inertia_kg_m2;
            if a + b < c || b + c < a || a + c < b {
                return Err(ScenarioError::new(
                    "target_attitude.inertia_kg_m2",
                    "violates the triangle inequality (no rigid body has these moments)",
                ));
            }
            Ok(())
        }
    }
}

fn validate_dispersion(d: &Dispersion) -> Result<(), ScenarioError> {
    non_negative(
        "dispersion.initial_position_sigma_m",
        d.initial_position_sigma_m,
    )?;
    non_negative(
        "dispersion.initial_velocity_sigma_m_s",
        d.initial_velocity_sigma_m_s,
    )?;
    non_negative("dispersion.attitude_sigma_deg", d.attitude_sigma_deg)?;
    non_negative("dispersion.rate_sigma_deg_s", d.rate_sigma_deg_s)
}

fn validate_report(r: &ReportConfig) -> Result<(), ScenarioError> {
    if r.range_bands_m.len() < 2 {
        return Err(ScenarioError::new(
            "report.range_bands_m",
            "at least two edges",
        ));
    }
    for (i, e) in r.range_bands_m.iter().enumerate() {
        non_negative(&format!("report.range_bands_m[{i}]"), *e)?;
        if i > 0 && *e <= r.range_bands_m[i - 1] {
            return Err(ScenarioError::new(
                format!("report.range_bands_m[{i}]"),
                "edges must increase strictly",
            ));
        }
    }
    if let Some(m) = r.requirement_max_range_m {
        positive("report.requirement_max_range_m", m)?;
    }
    non_negative("report.settle_s", r.settle_s)?;
    positive("report.initial_transient_s", r.initial_transient_s)?;
    positive("report.position_requirement_m", r.position_requirement_m)?;
    positive(
        "report.velocity_requirement_m_s",
        r.velocity_requirement_m_s,
    )?;
    positive(
        "report.attitude_requirement_deg",
        r.attitude_requirement_deg,
    )
}

fn opt_duration(prefix: &str, d: Option<f64>) -> Result<(), ScenarioError> {
    match d {
        Some(d) => positive(&format!("{prefix}.duration_s"), d),
        None => Ok(()),
    }
}

fn finite(path: &str, v: f64) -> Result<(), ScenarioError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ScenarioError::new(
            path,
            format!("{v} is not a finite number"),
        ))
    }
}

fn positive(path: &str, v: f64) -> Result<(), ScenarioError> {
    finite(path, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(ScenarioError::new(path, format!("{v} must be > 0")))
    }
}

fn positive_finite_at_least(path: &str, v: f64, min: f64) -> Result<(), ScenarioError> {
    finite(path, v)?;
    if v >= min {
        Ok(())
    } else {
        Err(ScenarioError::new(path, format!("{v} must be >= {min}")))
    }
}

fn non_negative(path: &str, v: f64) -> Result<(), ScenarioError> {
    finite(path, v)?;
    if v >= 0.0 {
        Ok(())
    } else {
        Err(ScenarioError::new(path, format!("{v} must be >= 0")))
    }
}

fn probability(path: &str, v: f64) -> Result<(), ScenarioError> {
    finite(path, v)?;
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(ScenarioError::new(
            path,
            format!("{v} is not a probability in [0, 1]"),
        ))
    }
}

fn finite_vector(path: &str, v: [f64; 3]) -> Result<(), ScenarioError> {
    for (k, x) in v.iter().enumerate() {
        finite(&format!("{path}[{k}]"), *x)?;
    }
    Ok(())
}

fn nonzero_vector(path: &str, v: [f64; 3]) -> Result<(), ScenarioError> {
    finite_vector(path, v)?;
    if v.iter().map(|x| x * x).sum::<f64>() > 1e-24 {
        Ok(())
    } else {
        Err(ScenarioError::new(path, "must not be the zero vector"))
    }
}
