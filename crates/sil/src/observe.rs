//! What the SIL reads back out of the app's telemetry: the decoded samples the report is
//! computed from. A [`crate::run::TelemetryDecoder`] turns the framed telemetry bytes
//! (CCSDS or MAVLink, crates/telemetry) into these.
//!
//! Attitude errors are small-angle vectors `δθ` with `C_est = exp(−[δθ×]) C_true`
//! (target-frame components, rad); attitude covariances are of that vector.

use serde::{Deserialize, Serialize};

/// A 3x3 covariance, row major.
pub type Cov3 = [[f64; 3]; 3];

/// The filter's relative state at one time.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct NavSample {
    /// App time, µs.
    pub t_us: u64,
    /// `X_r`, chaser frame, m.
    pub position_m: [f64; 3],
    /// Relative velocity, chaser frame, m/s.
    pub velocity_m_s: [f64; 3],
    /// Target attitude MRP (chaser to target).
    pub attitude_mrp: [f64; 3],
    /// Target rate relative to the chaser, target frame, rad/s.
    pub rate_rad_s: [f64; 3],
    /// Position covariance, m².
    pub position_cov_m2: Option<Cov3>,
    /// Velocity covariance, (m/s)².
    pub velocity_cov_m2_s2: Option<Cov3>,
    /// Attitude error covariance, rad².
    pub attitude_cov_rad2: Option<Cov3>,
    /// Rate covariance, (rad/s)².
    pub rate_cov_rad2_s2: Option<Cov3>,
}

/// Outcome of one GLSDC solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PoseStatus {
    /// Converged.
    Converged,
    /// Did not converge / diverged / too few beacons.
    Failed,
}

/// One GLSDC pose fix (eqs 6.1-6.9).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseSample {
    /// App time, µs.
    pub t_us: u64,
    /// Outcome.
    pub status: PoseStatus,
    /// `X_r`, m.
    pub position_m: [f64; 3],
    /// MRP.
    pub attitude_mrp: [f64; 3],
    /// Position block of the GLSDC covariance `(Hᵀ R⁻¹ H)⁻¹`, m².
    pub position_cov_m2: Option<Cov3>,
    /// Attitude block, rad².
    pub attitude_cov_rad2: Option<Cov3>,
    /// Beacons used.
    pub beacons_used: u8,
    /// What each sensor reported in the cycle of this fix (from its `RawMeasurements`
    /// packets): the beacons the fix could use, for the posterior Cramér-Rao bound
    /// (`crate::pcrb`). Slot `k` is sensor `k`.
    #[serde(default)]
    pub views: [Option<SensorView>; MAX_VIEWS],
}

/// Most sensors a fix's [`PoseSample::views`] holds (`fsw_core::MAX_SENSORS`).
pub const MAX_VIEWS: usize = 4;

/// The beacons one sensor reported in one navigation cycle, as the app takes them for
/// GLSDC: a non-zero intensity below the level's saturation (section V.A.3).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SensorView {
    /// Sensitivity level in force, 1-4 (Table XI).
    pub level: u8,
    /// Bit `f` set: frequency id `f` (Table XXV, 0-39) was usable.
    pub frequencies: u64,
}

/// One filter measurement update's normalized innovation squared.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct InnovationSample {
    /// App time, µs.
    pub t_us: u64,
    /// `νᵀ S⁻¹ ν`.
    pub nis: f64,
    /// Dimension of ν.
    pub dof: u8,
}

/// Event kinds the report matches against injected faults. Serialised as
/// `{"kind": NAME, ...fields}`; `other` events also carry `name`, the telemetry name of
/// their code (`health.BeaconPowerRequested`), when the code is a known one.
#[derive(Clone, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind")]
pub enum EventKind {
    /// A whole-field shift after a power cycle was detected (section V.A.2).
    PowerCycleDetected,
    /// A sensor stopped sending.
    SensorSilent,
    /// A sensor repeats identical reports.
    SensorStuck,
    /// A sensor came back.
    SensorRecovered,
    /// Saturation seen (section V.A.3).
    Saturation,
    /// Fewer beacons than needed for a pose.
    BeaconsLost,
    /// Serial packets rejected (CRC, framing).
    PacketsRejected,
    /// Navigation mode changed.
    ModeChange {
        /// New mode name.
        mode: String,
    },
    /// A cycle overran its budget.
    CycleSlip,
    /// Anything else, by its telemetry code.
    Other {
        /// Event code.
        code: u16,
    },
}

impl EventKind {
    /// The `kind` key of the report.
    pub fn name(&self) -> &'static str {
        match self {
            EventKind::PowerCycleDetected => "power-cycle-detected",
            EventKind::SensorSilent => "sensor-silent",
            EventKind::SensorStuck => "sensor-stuck",
            EventKind::SensorRecovered => "sensor-recovered",
            EventKind::Saturation => "saturation",
            EventKind::BeaconsLost => "beacons-lost",
            EventKind::PacketsRejected => "packets-rejected",
            EventKind::ModeChange { .. } => "mode-change",
            EventKind::CycleSlip => "cycle-slip",
            EventKind::Other { .. } => "other",
        }
    }
}

impl Serialize for EventKind {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(None)?;
        m.serialize_entry("kind", self.name())?;
        match self {
            EventKind::ModeChange { mode } => m.serialize_entry("mode", mode)?,
            EventKind::Other { code } => {
                m.serialize_entry("code", code)?;
                if let Some(e) = interface::EventCode::from_code(*code) {
                    m.serialize_entry("name", &e.qualified().to_string())?;
                }
            }
            _ => {}
        }
        m.end()
    }
}

/// One event from telemetry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EventSample {
    /// App time, µs.
    pub t_us: u64,
    /// Sensor concerned.
    pub sensor: Option<u8>,
    /// Kind.
    #[serde(flatten)]
    pub kind: EventKind,
}

/// Any decoded telemetry item.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Observation {
    /// Filter state.
    Nav(NavSample),
    /// GLSDC fix.
    Pose(PoseSample),
    /// NIS.
    Innovation(InnovationSample),
    /// Event.
    Event(EventSample),
}

#[cfg(test)]
mod tests {
    use super::*;

    fn json(kind: EventKind) -> String {
        serde_json::to_string(&EventSample {
            t_us: 5,
            sensor: Some(1),
            kind,
        })
        .unwrap()
    }

    #[test]
    fn events_keep_their_keys_and_other_ones_gain_a_name() {
        assert_eq!(
            json(EventKind::SensorSilent),
            r#"{"t_us":5,"sensor":1,"kind":"sensor-silent"}"#
        );
        assert_eq!(
            json(EventKind::ModeChange {
                mode: "Track".into()
            }),
            r#"{"t_us":5,"sensor":1,"kind":"mode-change","mode":"Track"}"#
        );
        let named = json(EventKind::Other { code: 0x10B });
        assert_eq!(
            named,
            r#"{"t_us":5,"sensor":1,"kind":"other","code":267,"name":"health.BeaconPowerRequested"}"#
        );
        assert_eq!(
            json(EventKind::Other { code: 0x0999 }),
            r#"{"t_us":5,"sensor":1,"kind":"other","code":2457}"#
        );
        // Reports written with names still read back.
        let back: EventSample = serde_json::from_str(&named).unwrap();
        assert_eq!(back.kind, EventKind::Other { code: 0x10B });
    }
}
