//! The capacity limits. Every fixed-size array in the flight crates, every telemetry field
//! that carries one entry per sensor or beacon, and every validator that refuses a
//! configuration too large for the app is sized from these, so a 5-sensor scenario is refused
//! where it is read, not at boot.

/// Most sensors one chaser carries (the case study uses two, section VI.B).
pub const MAX_SENSORS: usize = 4;

/// Most beacons per target: a Northstar reports at most five (section IV.C, Table XII).
pub const MAX_BEACONS: usize = 5;

/// Most line-of-sight observations in one navigation cycle (every sensor sees every beacon).
pub const MAX_OBSERVATIONS: usize = MAX_SENSORS * MAX_BEACONS;

// Sensor and beacon indices travel as `u8` in telemetry and events.
const _: () = assert!(MAX_SENSORS <= u8::MAX as usize);
const _: () = assert!(MAX_BEACONS <= u8::MAX as usize);
// GLSDC needs three beacons for a 6-DOF pose (section VI.A); the sensor reports 2-5.
const _: () = assert!(MAX_BEACONS >= 3);
