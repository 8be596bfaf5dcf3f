//! The unit calibration table file (`unit.cal`): what `ground calibrate fit` writes, what
//! the flight app loads at boot or receives by the calibration-upload telecommand.
//!
//! Layout (little-endian):
//!
//! | bytes | content |
//! | --- | --- |
//! | 0..4 | magic `NSCL` |
//! | 4..6 | format version, u16 ([`FORMAT_VERSION`]) |
//! | 6..8 | body length `n`, u16 (at most [`MAX_BODY_LEN`]) |
//! | 8..8+n | body: [`UnitTableFile`], postcard-encoded |
//! | 8+n..12+n | CRC-32/ISO-HDLC (the common "CRC-32", `crc::CRC_32_ISO_HDLC`) of bytes 0..8+n, u32 |
//!
//! Decoding checks, in order: length, magic, version, declared length, CRC, postcard
//! (the body must be consumed exactly), then `UnitCalibration::validate` (plausible
//! ranges), so a corrupt or truncated upload is rejected with a reason and never replaces
//! the table in use.
//!
//! It lives in the (no_std) model crate so the flight app decodes uploads with the same
//! code that `ground calibrate` encodes them with. See `docs/calibration.md`.

use crate::{CalibrationError, UnitCalibration};
use crc::{Crc, CRC_32_ISO_HDLC};
use serde::{Deserialize, Serialize};

/// File magic.
pub const MAGIC: [u8; 4] = *b"NSCL";
/// Current format version.
pub const FORMAT_VERSION: u16 = 1;
/// Header bytes before the body.
pub const HEADER_LEN: usize = 8;
/// CRC bytes after the body.
pub const CRC_LEN: usize = 4;
/// Largest body accepted (the v1 body is about 1.4 kB).
pub const MAX_BODY_LEN: usize = 2048;
/// Largest file.
pub const MAX_FILE_LEN: usize = HEADER_LEN + MAX_BODY_LEN + CRC_LEN;

/// The checksum: CRC-32/ISO-HDLC (poly 0x04C11DB7 reflected, init and xorout 0xFFFFFFFF).
pub static CRC32: Crc<u32> = Crc::<u32>::new(&CRC_32_ISO_HDLC);

/// Fit summary of one level as stored in the file (Table XVII layout).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LevelFitRecord {
    /// Whether this level was fitted (false: the table is the start table, e.g. Appendix B).
    pub fitted: bool,
    /// Points in the fit.
    pub points: u32,
    /// X residual RMS, raw.
    pub x_rms_raw: f64,
    /// Y residual RMS, raw.
    pub y_rms_raw: f64,
    /// Angular residual RMS, degrees.
    pub angle_rms_deg: f64,
    /// Weighted cost per degree of freedom.
    pub reduced_chi2: f64,
}

impl LevelFitRecord {
    /// A level that was not fitted.
    pub const NOT_FITTED: Self = Self {
        fitted: false,
        points: 0,
        x_rms_raw: 0.0,
        y_rms_raw: 0.0,
        angle_rms_deg: 0.0,
        reduced_chi2: 0.0,
    };
}

/// The body of a table file.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct UnitTableFile {
    /// The sensor unit's id (serial number chosen by the team).
    pub unit_id: u32,
    /// The four levels' tables.
    pub calibration: UnitCalibration,
    /// Per-level fit summaries, index = level index.
    pub fits: [LevelFitRecord; 4],
}

impl UnitTableFile {
    /// A file for tables that were not fitted here (for example Appendix B, or a table
    /// dumped from the flight app, which keeps no fit summary).
    pub fn unfitted(unit_id: u32, calibration: UnitCalibration) -> Self {
        Self {
            unit_id,
            calibration,
            fits: [LevelFitRecord::NOT_FITTED; 4],
        }
    }
}

/// Why a table file was rejected.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TableFileError {
    /// Shorter than header plus CRC, or than the declared body.
    Truncated,
    /// Longer than the declared body plus CRC.
    TrailingBytes,
    /// Not a table file.
    BadMagic,
    /// A version this decoder does not know.
    UnsupportedVersion(u16),
    /// Declared body longer than [`MAX_BODY_LEN`].
    BodyTooLong(u16),
    /// The checksum does not match.
    CrcMismatch {
        /// CRC in the file.
        stored: u32,
        /// CRC of the bytes.
        computed: u32,
    },
    /// The body is not a valid postcard encoding of [`UnitTableFile`].
    Decode,
    /// The output buffer is too small, or the body exceeds [`MAX_BODY_LEN`].
    Encode,
    /// The tables decode but fail validation.
    Invalid(CalibrationError),
}

impl core::fmt::Display for TableFileError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Truncated => write!(f, "table file truncated"),
            Self::TrailingBytes => write!(f, "bytes after the CRC"),
            Self::BadMagic => write!(f, "not a calibration table file (bad magic)"),
            Self::UnsupportedVersion(v) => write!(f, "unsupported table file version {v}"),
            Self::BodyTooLong(n) => write!(f, "declared body of {n} bytes is too long"),
            Self::CrcMismatch { stored, computed } => write!(
                f,
                "CRC mismatch: file says {stored:#010x}, bytes give {computed:#010x}"
            ),
            Self::Decode => write!(f, "table file body does not decode"),
            Self::Encode => write!(f, "table file does not fit the buffer"),
            Self::Invalid(e) => write!(f, "calibration rejected: {e}"),
        }
    }
}

/// Encodes `file` into `out`, returning the number of bytes written.
pub fn encode(file: &UnitTableFile, out: &mut [u8]) -> Result<usize, TableFileError> {
    if out.len() < HEADER_LEN + CRC_LEN {
        return Err(TableFileError::Encode);
    }
    let body_cap = (out.len() - HEADER_LEN - CRC_LEN).min(MAX_BODY_LEN);
    let body_len = {
        let body = out
            .get_mut(HEADER_LEN..HEADER_LEN + body_cap)
            .ok_or(TableFileError::Encode)?;
        postcard::to_slice(file, body)
            .map_err(|_| TableFileError::Encode)?
            .len()
    };
    let len16 = u16::try_from(body_len).map_err(|_| TableFileError::Encode)?;
    out[0..4].copy_from_slice(&MAGIC);
    out[4..6].copy_from_slice(&FORMAT_VERSION.to_le_bytes());
    out[6..8].copy_from_slice(&len16.to_le_bytes());
    let end = HEADER_LEN + body_len;
    let crc = CRC32.checksum(&out[..end]);
    out[end..end + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
    Ok(end + CRC_LEN)
}

/// Decodes and validates a table file.
pub fn decode(bytes: &[u8]) -> Result<UnitTableFile, TableFileError> {
    let header = bytes.get(..HEADER_LEN).ok_or(TableFileError::Truncated)?;
    if header[0..4] != MAGIC {
        return Err(TableFileError::BadMagic);
    }
    let version = u16::from_le_bytes([header[4], header[5]]);
    if version != FORMAT_VERSION {
        return Err(TableFileError::UnsupportedVersion(version));
    }
    let body_len = u16::from_le_bytes([header[6], header[7]]);
    if usize::from(body_len) > MAX_BODY_LEN {
        return Err(TableFileError::BodyTooLong(body_len));
    }
    let end = HEADER_LEN + usize::from(body_len);
    let crc_bytes = bytes
        .get(end..end + CRC_LEN)
        .ok_or(TableFileError::Truncated)?;
    if bytes.len() > end + CRC_LEN {
        return Err(TableFileError::TrailingBytes);
    }
    let stored = u32::from_le_bytes([crc_bytes[0], crc_bytes[1], crc_bytes[2], crc_bytes[3]]);
    let computed = CRC32.checksum(&bytes[..end]);
    if stored != computed {
        return Err(TableFileError::CrcMismatch { stored, computed });
    }
    let (file, rest): (UnitTableFile, &[u8]) =
        postcard::take_from_bytes(&bytes[HEADER_LEN..end]).map_err(|_| TableFileError::Decode)?;
    if !rest.is_empty() {
        return Err(TableFileError::Decode);
    }
    file.calibration
        .validate()
        .map_err(TableFileError::Invalid)?;
    Ok(file)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> UnitTableFile {
        UnitTableFile {
            unit_id: 4711,
            calibration: UnitCalibration::appendix_b(),
            fits: [
                LevelFitRecord {
                    fitted: true,
                    points: 7000,
                    x_rms_raw: 1.5,
                    y_rms_raw: 1.4,
                    angle_rms_deg: 0.004,
                    reduced_chi2: 1.01,
                },
                LevelFitRecord::NOT_FITTED,
                LevelFitRecord::NOT_FITTED,
                LevelFitRecord::NOT_FITTED,
            ],
        }
    }

    #[test]
    fn round_trip_is_exact() {
        let mut buf = [0u8; MAX_FILE_LEN];
        let n = encode(&sample(), &mut buf).unwrap();
        assert!(n < MAX_FILE_LEN);
        assert_eq!(&buf[..4], b"NSCL");
        assert_eq!(decode(&buf[..n]).unwrap(), sample());
    }

    /// Every single-bit flip anywhere in the file is rejected (CRC-32 detects all 1-bit
    /// errors), as is every truncation.
    #[test]
    fn corruption_and_truncation_are_rejected() {
        let mut buf = [0u8; MAX_FILE_LEN];
        let n = encode(&sample(), &mut buf).unwrap();
        let good = &buf[..n];
        for byte in 0..n {
            for bit in 0..8 {
                let mut bad = buf;
                bad[byte] ^= 1 << bit;
                assert!(
                    decode(&bad[..n]).is_err(),
                    "flip at byte {byte} bit {bit} accepted"
                );
            }
        }
        for len in 0..n {
            assert!(
                decode(&good[..len]).is_err(),
                "truncation to {len} accepted"
            );
        }
        let long = buf;
        assert_eq!(decode(&long[..n + 1]), Err(TableFileError::TrailingBytes));
        let mut v2 = buf;
        v2[4] = 2;
        assert_eq!(decode(&v2[..n]), Err(TableFileError::UnsupportedVersion(2)));
    }

    /// A well-formed file with an implausible table (correct CRC) is still rejected.
    #[test]
    fn invalid_table_is_rejected_after_crc() {
        let mut f = sample();
        f.calibration.tables[2].o = f64::NAN;
        let mut buf = [0u8; MAX_FILE_LEN];
        let n = encode(&f, &mut buf).unwrap();
        assert!(matches!(decode(&buf[..n]), Err(TableFileError::Invalid(_))));
        let mut small = [0u8; 64];
        assert_eq!(encode(&sample(), &mut small), Err(TableFileError::Encode));
    }
}
