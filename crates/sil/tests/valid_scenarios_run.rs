//! Every scenario the validator accepts boots the real flight software and runs (issue
//! 14, item 5): proptest draws scenarios across the schema (rates, 1-4 sensors, 3-5
//! beacons, bauds, sample counts, sensitivities, noise, geometry, attitude motion); each
//! one the validator accepts must run without a setup error, emit telemetry, and decode
//! to finite navigation samples. Those it refuses must say where and why.

use proptest::prelude::*;
use sil::backend::FswBackend;
use sil::observe::Observation;
use sil::scenario::*;
use sil::{run_scenario_with, Framing};

/// Whole divisors of 10^6 Hz from 1 to 250 Hz (those outside the SIL's 6.67-120 Hz are
/// refused).
const BASES: [f64; 10] = [1.0, 5.0, 8.0, 10.0, 20.0, 25.0, 40.0, 50.0, 100.0, 125.0];

fn beacon(k: usize, scale_m: f64, light: (f64, bool)) -> BeaconConfig {
    // A cross like the case study's (Fig. 65): one beacon forward, the others around it.
    let at = [
        [0.0, 0.0, -2.0],
        [-1.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
    ][k];
    BeaconConfig {
        frequency_id: (k * 7) as u8,
        position_in: None,
        position_m: Some(at.map(|v| v * scale_m)),
        led_axis: [0.0, 0.0, -1.0],
        // Model units: about 0.65 gives raw intensity 5000 at 10 in on level 1.
        led_power: (!light.1).then_some(light.0 * 1e-4),
        led_hold_intensity_raw: light.1.then_some(light.0),
    }
}

prop_compose! {
    fn sensor(id: u8, beacons: usize)(
        pos in prop::array::uniform3(-0.2f64..0.2),
        mrp in prop::array::uniform3(-0.05f64..0.05),
        level in 0i64..=4,
        tracked in 2usize..=5,
        baud in prop::sample::select(ALLOWED_BAUD.to_vec()),
        samples_n in SAMPLES_N_RANGE.0..=SAMPLES_N_RANGE.1,
        frequency in any::<bool>(),
    ) -> SensorConfig {
        SensorConfig {
            id,
            position_in: None,
            position_m: Some(pos),
            attitude_mrp: mrp,
            sensitivity: if level == 0 {
                SensitivityInput::Word("auto".into())
            } else {
                SensitivityInput::Level(level)
            },
            frequency_ids: (0..tracked.min(beacons)).map(|k| (k * 7) as u8).collect(),
            division: if frequency { Division::Frequency } else { Division::Time },
            fov_half_angle_deg: 60.0,
            baud,
            samples_n,
        }
    }
}

prop_compose! {
    fn scenario()(
        base in prop::sample::select(BASES.to_vec()),
        nav_div in 1u32..=10,
        hk_div in 1u32..=5,
        n_beacons in 3usize..=5,
        scale_m in 0.02f64..0.1,
        light in (500.0f64..20000.0, any::<bool>()),
        n_sensors in 1u8..=4,
        start in (-0.1f64..0.1, -0.1f64..0.1, 0.3f64..3.0),
        recede in 0.0f64..1.0,
        rate in prop::array::uniform3(-1.0f64..1.0),
        duration_s in 10.5f64..14.0,
        table_xiv in any::<bool>(),
        seed in any::<u64>(),
    )(
        sensors in (0..n_sensors).map(|id| sensor(id, n_beacons)).collect::<Vec<_>>(),
        base in Just(base), nav_div in Just(nav_div), hk_div in Just(hk_div),
        n_beacons in Just(n_beacons), scale_m in Just(scale_m), light in Just(light),
        start in Just(start), recede in Just(recede), rate in Just(rate),
        duration_s in Just(duration_s), table_xiv in Just(table_xiv), seed in Just(seed),
    ) -> Scenario {
        let nav = base / f64::from(nav_div);
        Scenario {
            name: "generated".into(),
            description: String::new(),
            duration_s,
            seed,
            app: AppRates {
                base_rate_hz: base,
                nav_rate_hz: nav,
                housekeeping_rate_hz: nav / f64::from(hk_div),
            },
            noise: NoiseConfig {
                model: if table_xiv { NoiseModelName::TableXiv } else { NoiseModelName::CaseStudy0p3Deg },
                frequency_division_inflation: 2.0,
            },
            beacons: (0..n_beacons).map(|k| beacon(k, scale_m, light)).collect(),
            sensors,
            trajectory: TrajectoryConfig::CaseStudy {
                start_in: None,
                start_m: Some([start.0, start.1, start.2]),
                hold_s: 5.0,
                recede_rate_in_per_s: recede,
                recede_s: 100.0,
            },
            target_attitude: AttitudeMotionConfig::ConstantRate { initial_mrp: [0.0; 3], rate_deg_s: rate },
            faults: Vec::new(),
            dispersion: Dispersion::default(),
            report: ReportConfig { settle_s: 2.0, ..ReportConfig::default() },
            filter: None,
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn every_accepted_scenario_boots_and_runs(s in scenario()) {
        match s.validate() {
            Err(e) => {
                prop_assert!(!e.path.is_empty() && !e.reason.is_empty());
                prop_assert!(!e.reason.contains("Error {"), "a Debug dump: {}", e);
            }
            Ok(()) => {
                let out = run_scenario_with(&FswBackend::default(), &s, s.seed, Framing::Ccsds);
                let out = out.map_err(|e| TestCaseError::fail(format!("accepted, then: {e}")))?;
                prop_assert!(!out.telemetry.is_empty());
                // The app configured its sensors and tried a pose (converged or not: a
                // single sensor seeing three dim beacons may well fail every fix).
                let poses = out.observations.iter().filter(|o| matches!(o, Observation::Pose(_))).count();
                prop_assert!(poses > 0, "no GLSDC attempt in {} s", s.duration_s);
                for o in &out.observations {
                    if let Observation::Nav(n) = o {
                        prop_assert!(n.position_m.iter().chain(&n.velocity_m_s).all(|v| v.is_finite()));
                    }
                }
                prop_assert_eq!(out.report.scenario.as_str(), "generated");
            }
        }
    }
}
