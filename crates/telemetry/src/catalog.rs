//! The telemetry message catalog: every downlinked message, defined once.
//!
//! The [`catalog!`] macro turns each definition into a plain struct (serde derive, every field
//! fixed-width through [`crate::wire::fixed`]), its [`MessageDef`] (APID, MAVLink id and
//! name, field descriptors in wire order, payload length, CRC_EXTRA) and a variant of
//! [`TmMessage`]. Compile-time assertions enforce the layout rules: fields declared largest
//! element type first (so the declared order is also the MAVLink wire order) and payloads of
//! at most 255 bytes (one MAVLink frame). Every message starts with `time_us`, the app clock.

use crate::wire::{self, Field, FixedWire};
use serde::{Deserialize, Serialize};

/// Number of sensors the per-sensor arrays hold (the case study of section VI.B flies two).
pub const MAX_SENSORS: usize = interface::MAX_SENSORS;
/// Beacons one sensor reports per frame (section IV.B: the Northstar tracks 2 to 5).
pub const MAX_BEACONS: usize = interface::MAX_BEACONS;
/// Calibration bytes carried by one upload or dump chunk.
pub const CAL_CHUNK_LEN: usize = 200;

/// Everything the catalog knows about one message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MessageDef {
    /// Rust type name (`NavSolution`).
    pub name: &'static str,
    /// MAVLink message name (`RELNAV_NAV_SOLUTION`), also the XTCE container name.
    pub mavlink_name: &'static str,
    /// CCSDS APID (11 bits).
    pub apid: u16,
    /// MAVLink v2 message id (24 bits).
    pub msg_id: u32,
    /// One-line description.
    pub description: &'static str,
    /// Fields in wire order.
    pub fields: &'static [Field],
    /// Payload length in bytes (before MAVLink truncation).
    pub wire_len: usize,
    /// MAVLink CRC_EXTRA.
    pub crc_extra: u8,
}

/// Errors encoding or decoding a payload.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum PayloadError {
    /// The output buffer is too small.
    #[error("a {available}-byte buffer cannot hold the {needed}-byte payload")]
    BufferTooSmall {
        /// The message's fixed payload length, bytes.
        needed: usize,
        /// Bytes in the buffer.
        available: usize,
    },
    /// The payload length is not the message's fixed length.
    #[error("payload of {found} bytes where the message's fixed layout has {expected}")]
    BadLength {
        /// The message's fixed payload length, bytes.
        expected: usize,
        /// The length found, bytes.
        found: usize,
    },
    /// The payload has the right length but its bytes are not a value of the layout (a
    /// boolean byte other than 0 or 1, for example).
    #[error("the {len} payload bytes do not decode as the message's fixed layout")]
    Malformed {
        /// The payload length, bytes.
        len: usize,
    },
    /// No message has this APID or MAVLink id.
    #[error("no catalog message has APID {apid}")]
    UnknownMessage {
        /// The APID asked for.
        apid: u16,
    },
}

/// Common interface of every catalog message.
pub trait Message: Sized + Copy {
    /// The message's catalog entry.
    const DEF: MessageDef;
    /// Wraps the message in [`TmMessage`].
    fn into_tm(self) -> TmMessage;
}

fn encode<T: Serialize>(msg: &T, len: usize, buf: &mut [u8]) -> Result<usize, PayloadError> {
    let too_small = PayloadError::BufferTooSmall {
        needed: len,
        available: buf.len(),
    };
    let out = buf.get_mut(..len).ok_or(too_small)?;
    // The fixed layouts encode to exactly `len` bytes, so postcard can only fail for room.
    let n = postcard::to_slice(msg, out).map_err(|_| too_small)?.len();
    if n == len {
        Ok(n)
    } else {
        Err(PayloadError::BadLength {
            expected: len,
            found: n,
        })
    }
}

fn decode<'a, T: Deserialize<'a>>(bytes: &'a [u8], len: usize) -> Result<T, PayloadError> {
    if bytes.len() != len {
        return Err(PayloadError::BadLength {
            expected: len,
            found: bytes.len(),
        });
    }
    match postcard::take_from_bytes::<T>(bytes) {
        Ok((v, [])) => Ok(v),
        _ => Err(PayloadError::Malformed { len }),
    }
}

macro_rules! catalog {
    ($(
        $(#[doc = $doc:literal])*
        $name:ident [apid $apid:literal, msg $mid:literal, $mav:literal] {
            $( $fname:ident : $fty:ty, $unit:literal, $fdoc:literal; )*
        }
    )*) => {
        $(
            $(#[doc = $doc])*
            #[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
            pub struct $name {
                $(
                    #[doc = $fdoc]
                    #[doc = ""]
                    #[doc = concat!("Unit: `", $unit, "`.")]
                    #[serde(with = "crate::wire::fixed")]
                    pub $fname: $fty,
                )*
            }

            impl Default for $name {
                fn default() -> Self {
                    Self { $($fname: <$fty as FixedWire>::ZERO),* }
                }
            }

            impl $name {
                /// Field descriptors in wire order.
                pub const FIELDS: &'static [Field] = &[$(
                    Field {
                        name: stringify!($fname),
                        ty: <$fty as FixedWire>::TYPE,
                        count: <$fty as FixedWire>::COUNT,
                        is_array: <$fty as FixedWire>::IS_ARRAY,
                        unit: $unit,
                        description: $fdoc,
                    }
                ),*];
                /// Fixed payload length.
                pub const WIRE_LEN: usize = wire::wire_len(Self::FIELDS);

                /// Encodes the payload into `buf`, returning its length.
                pub fn encode_payload(&self, buf: &mut [u8]) -> Result<usize, PayloadError> {
                    encode(self, Self::WIRE_LEN, buf)
                }

                /// Decodes a payload of exactly [`Self::WIRE_LEN`] bytes.
                pub fn decode_payload(bytes: &[u8]) -> Result<Self, PayloadError> {
                    decode(bytes, Self::WIRE_LEN)
                }
            }

            const _: () = {
                assert!(wire::largest_first($name::FIELDS), "declare fields largest type first");
                assert!($name::WIRE_LEN <= 255, "payload must fit one MAVLink frame");
                assert!($apid <= 0x7FF, "APIDs have 11 bits");
            };

            impl Message for $name {
                const DEF: MessageDef = MessageDef {
                    name: stringify!($name),
                    mavlink_name: $mav,
                    apid: $apid,
                    msg_id: $mid,
                    description: concat!($($doc),*),
                    fields: $name::FIELDS,
                    wire_len: $name::WIRE_LEN,
                    crc_extra: wire::crc_extra($mav, $name::FIELDS),
                };
                fn into_tm(self) -> TmMessage {
                    TmMessage::$name(self)
                }
            }

            impl From<$name> for TmMessage {
                fn from(m: $name) -> TmMessage {
                    TmMessage::$name(m)
                }
            }
        )*

        /// Any telemetry message of the catalog.
        #[derive(Clone, Copy, Debug, PartialEq)]
        #[allow(clippy::large_enum_variant)] // fixed-size, stack-only by design
        pub enum TmMessage {
            $(
                #[doc = concat!("[`", stringify!($name), "`]")]
                $name($name),
            )*
        }

        /// The whole catalog, in APID order.
        pub const CATALOG: &[MessageDef] = &[$(<$name as Message>::DEF),*];

        impl TmMessage {
            /// The catalog entry of this message.
            pub fn def(&self) -> &'static MessageDef {
                match self {
                    // The same entry as CATALOG's (CATALOG is built from these constants).
                    $(TmMessage::$name(_) => &<$name as Message>::DEF,)*
                }
            }

            /// Encodes the payload into `buf`, returning its length.
            pub fn encode_payload(&self, buf: &mut [u8]) -> Result<usize, PayloadError> {
                match self {
                    $(TmMessage::$name(m) => m.encode_payload(buf),)*
                }
            }

            /// Decodes the payload of the message with this APID.
            pub fn decode_payload(apid: u16, bytes: &[u8]) -> Result<TmMessage, PayloadError> {
                match apid {
                    $($apid => $name::decode_payload(bytes).map(TmMessage::$name),)*
                    _ => Err(PayloadError::UnknownMessage { apid }),
                }
            }

            /// The app time the message carries (its `time_us` field).
            pub fn time_us(&self) -> u64 {
                match self {
                    $(TmMessage::$name(m) => m.time_us,)*
                }
            }
        }
    };
}

catalog! {
    /// Navigation solution of the relative-state filter: target relative to chaser.
    NavSolution [apid 0x101, msg 42001, "RELNAV_NAV_SOLUTION"] {
        time_us: u64, "us", "App time of the solution";
        position_m: [f32; 3], "m", "Target position relative to the chaser, chaser frame";
        velocity_mps: [f32; 3], "m/s", "Target velocity relative to the chaser, chaser frame";
        attitude_q: [f32; 4], "", "Target attitude quaternion, scalar first";
        rate_radps: [f32; 3], "rad/s", "Target angular rate relative to the chaser";
        cov_diag: [f32; 12], "", "Covariance diagonal: position m^2, velocity (m/s)^2, attitude rad^2, rate (rad/s)^2";
        time_since_fix_s: f32, "s", "Time since the last accepted GLSDC fix";
        mode: u8, "", "Navigation mode code (crate::codes::Mode)";
        quality: u8, "", "Solution quality code (crate::codes::Quality)";
        fixes_used: u8, "", "Pose fixes fused since the last filter reset, saturating at 255";
    }

    /// Raw X, Y, I of the beacons one sensor saw in one frame (section IV.B).
    RawMeasurements [apid 0x102, msg 42002, "RELNAV_RAW_MEASUREMENTS"] {
        time_us: u64, "us", "Arrival time of the frame";
        x_raw: [i16; MAX_BEACONS], "raw", "Raw X per beacon slot (eq B.2)";
        y_raw: [i16; MAX_BEACONS], "raw", "Raw Y per beacon slot (eq B.3)";
        intensity_raw: [u16; MAX_BEACONS], "raw", "Raw intensity per beacon slot (eq B.4)";
        sensor: u8, "", "Sensor index";
        count: u8, "", "Beacon slots in use (0-5)";
        sensitivity: u8, "", "Sensitivity level in force, 1-4 (Table XI)";
        frequency_id: [u8; MAX_BEACONS], "", "Frequency id per slot (Table XXV), 255 when unused";
    }

    /// Health of one sensor: sensitivity, bias (power-cycle shift) estimate, fault counters.
    SensorHealth [apid 0x103, msg 42003, "RELNAV_SENSOR_HEALTH"] {
        time_us: u64, "us", "App time";
        bias_x_raw: f32, "raw", "Estimated X bias from the power-cycle shift (section V.A.2)";
        bias_y_raw: f32, "raw", "Estimated Y bias from the power-cycle shift (section V.A.2)";
        bias_sigma_raw: f32, "raw", "One-sigma uncertainty of the bias estimate";
        frames_ok: u32, "", "Frames parsed";
        crc_errors: u32, "", "Frames with a bad checksum";
        timeouts: u32, "", "Expected frames that did not arrive";
        saturations: u32, "", "Samples flagged as saturated (section V.A.3)";
        restart_count: u16, "", "Detected power cycles / restarts";
        sensor: u8, "", "Sensor index";
        sensitivity: u8, "", "Sensitivity level in force, 1-4";
        auto_sensitivity: u8, "", "1 when the sensitivity is automatic";
        state: u8, "", "Sensor state code (crate::codes::SensorState)";
        visible_beacons: u8, "", "Beacons seen in the last frame";
    }

    /// Status of the last multi-sensor GLSDC pose solution (eqs 6.1-6.9).
    GlsdcStatus [apid 0x104, msg 42004, "RELNAV_GLSDC_STATUS"] {
        time_us: u64, "us", "App time of the solution";
        cost: f32, "", "Final weighted least-squares cost";
        residual_rms: [f32; MAX_SENSORS], "rad", "RMS line-of-sight residual per sensor";
        max_residual: f32, "rad", "Largest line-of-sight residual";
        position_m: [f32; 3], "m", "Pose position solution";
        mrp: [f32; 3], "", "Pose attitude as MRP (eq 6.2)";
        iterations: u8, "", "Gauss-Newton iterations used";
        converged: u8, "", "1 if converged";
        measurements: u8, "", "Beacon measurements used";
        near_field_passes: u8, "", "Near-field feedback passes (section V.D)";
    }

    /// Application housekeeping: cycle timing, load, counters, version.
    Housekeeping [apid 0x105, msg 42005, "RELNAV_HOUSEKEEPING"] {
        time_us: u64, "us", "App time";
        uptime_s: u32, "s", "Seconds since boot";
        cycle_count: u32, "", "Cycles executed";
        cycle_time_us: u32, "us", "Duration of the last cycle";
        max_cycle_time_us: u32, "us", "Longest cycle since boot";
        overruns: u32, "", "Cycles that overran their period";
        tc_accepted: u32, "", "Telecommands accepted";
        tc_rejected: u32, "", "Telecommands rejected";
        cpu_load: f32, "%", "CPU load over the last second";
        mode: u8, "", "Application mode code (crate::codes::Mode)";
        version: [u8; 3], "", "Software version major, minor, patch";
    }

    /// A discrete event: mode change, fault, restart (code in crate::codes::EventCode).
    Event [apid 0x106, msg 42006, "RELNAV_EVENT"] {
        time_us: u64, "us", "App time of the event";
        arg: [u32; 2], "", "Event arguments (meaning per code)";
        code: u16, "", "Event code";
        severity: u8, "", "0 info, 1 warning, 2 error";
    }

    /// Acknowledgement (accepted) or rejection of one telecommand.
    CommandAck [apid 0x107, msg 42007, "RELNAV_COMMAND_ACK"] {
        time_us: u64, "us", "App time of the verdict";
        tc_seq: u16, "", "Sequence count of the telecommand packet (0 if unreadable)";
        command: u8, "", "Command code (0 if unreadable)";
        status: u8, "", "0 accepted, 1 rejected";
        reason: u8, "", "Rejection reason (crate::tc::NackReason), 0 when accepted";
    }

    /// One chunk of a calibration table dump (opaque bytes, CRC-32 over the whole table).
    CalibrationDump [apid 0x108, msg 42008, "RELNAV_CALIBRATION_DUMP"] {
        time_us: u64, "us", "App time";
        table_len: u32, "B", "Length of the whole table";
        table_crc32: u32, "", "Table identifier: CRC-32/ISO-HDLC of the table without its last 4 bytes (a unit table file's own stored CRC)";
        chunk_index: u16, "", "Index of this chunk";
        chunk_count: u16, "", "Chunks in the dump";
        chunk_len: u8, "B", "Bytes of data used in this chunk";
        data: [u8; CAL_CHUNK_LEN], "", "Table bytes (zero after chunk_len)";
        sensor: u8, "", "Sensor whose active table this is";
    }

    /// Covariance blocks of the navigation solution and of the GLSDC fix, and the filter's
    /// innovation test of that fix: what the SIL needs for NEES, NIS and the Cramer-Rao
    /// ratio. Each 3x3 block is its upper triangle `xx xy xz yy yz zz`.
    NavCovariance [apid 0x10A, msg 42010, "RELNAV_NAV_COVARIANCE"] {
        time_us: u64, "us", "App time of the solution";
        filter_blocks: [f32; 24], "", "Filter covariance blocks: position m^2, velocity (m/s)^2, attitude rad^2, rate (rad/s)^2";
        glsdc_blocks: [f32; 12], "", "GLSDC covariance (H^T R^-1 H)^-1 blocks: position m^2, attitude rad^2";
        nis: f32, "", "Normalised innovation squared of this cycle's fix (0 when none)";
        fix_outcome: u8, "", "0 no fix, 1 initialised, 2 accepted, 3 rejected";
        glsdc_valid: u8, "", "1 when glsdc_blocks hold this cycle's converged fix";
    }

    /// Request to the target to change the power of its beacons (to avoid saturation).
    BeaconPowerRequest [apid 0x109, msg 42009, "RELNAV_BEACON_POWER_REQUEST"] {
        time_us: u64, "us", "App time";
        frequency_id: [u8; MAX_BEACONS], "", "Beacon frequency ids (Table XXV), 255 when unused";
        power_pct: [u8; MAX_BEACONS], "%", "Requested LED drive per beacon";
        reason: u8, "", "0 operator, 1 saturation (a beacon saturated), 2 too faint, 3 above the setpoint (dimming, none saturated)";
    }
}

impl TmMessage {
    /// CCSDS APID of the message.
    pub fn apid(&self) -> u16 {
        self.def().apid
    }

    /// MAVLink message id of the message.
    pub fn mavlink_msg_id(&self) -> u32 {
        self.def().msg_id
    }
}

/// Position of an APID in [`CATALOG`], if it is a telemetry APID.
pub fn catalog_index_of_apid(apid: u16) -> Option<usize> {
    CATALOG.iter().position(|d| d.apid == apid)
}

/// The catalog entry of a telemetry APID.
pub fn def_by_apid(apid: u16) -> Option<&'static MessageDef> {
    CATALOG.iter().find(|d| d.apid == apid)
}

/// The catalog entry of a MAVLink message id.
pub fn def_by_msg_id(msg_id: u32) -> Option<&'static MessageDef> {
    CATALOG.iter().find(|d| d.msg_id == msg_id)
}

/// Longest payload in the catalog.
pub const MAX_PAYLOAD_LEN: usize = {
    let mut m = 0;
    let mut rest = CATALOG;
    while let [def, tail @ ..] = rest {
        if def.wire_len > m {
            m = def.wire_len;
        }
        rest = tail;
    }
    m
};
