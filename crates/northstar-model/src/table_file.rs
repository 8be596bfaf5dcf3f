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
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TableFileError {
    /// Shorter than header plus CRC, or than the declared body.
    #[error("table file truncated: {available} bytes, the header and declared body need {needed}")]
    Truncated {
        /// Bytes the header (and, once read, its declared body and the CRC) need.
        needed: usize,
        /// Bytes there are.
        available: usize,
    },
    /// Longer than the declared body plus CRC.
    #[error("table file of {found} bytes has bytes after the CRC: the header declares {expected}")]
    TrailingBytes {
        /// Bytes the header declares (header, body and CRC).
        expected: usize,
        /// Bytes there are.
        found: usize,
    },
    /// Not a table file.
    #[error(
        "not a calibration table file: bad magic {found:02x?}, expected {MAGIC:02x?} (\"NSCL\")"
    )]
    BadMagic {
        /// The first four bytes.
        found: [u8; 4],
    },
    /// A version this decoder does not know.
    #[error(
        "table file version {0} is not supported (this decoder reads version {FORMAT_VERSION})"
    )]
    UnsupportedVersion(u16),
    /// Declared (or encoded) body longer than [`MAX_BODY_LEN`].
    #[error("body of {length} bytes is longer than the {MAX_BODY_LEN} allowed")]
    BodyTooLong {
        /// The body's length, bytes.
        length: usize,
    },
    /// The checksum does not match.
    #[error("CRC mismatch: file says {stored:#010x}, bytes give {computed:#010x}")]
    CrcMismatch {
        /// CRC in the file.
        stored: u32,
        /// CRC of the bytes.
        computed: u32,
    },
    /// The body is not a valid postcard encoding of [`UnitTableFile`].
    #[error("table file body does not decode: {0}")]
    Decode(#[source] postcard::Error),
    /// The body decodes but leaves bytes unread.
    #[error("table file body decodes with {unread} of its {body_len} bytes unread")]
    BodyNotConsumed {
        /// Bytes left over.
        unread: usize,
        /// The declared body length.
        body_len: usize,
    },
    /// The output buffer cannot hold the header and CRC.
    #[error(
        "a {available}-byte buffer cannot hold a table file (header and CRC alone need {needed})"
    )]
    BufferTooSmall {
        /// Bytes needed.
        needed: usize,
        /// Bytes in the buffer.
        available: usize,
    },
    /// The body does not fit the buffer or [`MAX_BODY_LEN`].
    #[error("table file body does not encode into {capacity} bytes: {source}")]
    Encode {
        /// Room for the body (the buffer's, at most [`MAX_BODY_LEN`]).
        capacity: usize,
        /// What postcard reported.
        #[source]
        source: postcard::Error,
    },
    /// The tables decode but fail validation.
    #[error("calibration rejected: {0}")]
    Invalid(#[from] CalibrationError),
}

/// The eight header bytes: magic, version, body length (all little-endian).
fn header_bytes(body_len: u16) -> [u8; HEADER_LEN] {
    let [m0, m1, m2, m3] = MAGIC;
    let [v0, v1] = FORMAT_VERSION.to_le_bytes();
    let [l0, l1] = body_len.to_le_bytes();
    [m0, m1, m2, m3, v0, v1, l0, l1]
}

/// Encodes `file` into `out`, returning the number of bytes written.
pub fn encode(file: &UnitTableFile, out: &mut [u8]) -> Result<usize, TableFileError> {
    let available = out.len();
    let too_small = |needed| TableFileError::BufferTooSmall { needed, available };
    let (header, rest) = out
        .split_first_chunk_mut::<HEADER_LEN>()
        .ok_or(too_small(HEADER_LEN + CRC_LEN))?;
    let body_cap = rest
        .len()
        .checked_sub(CRC_LEN)
        .ok_or(too_small(HEADER_LEN + CRC_LEN))?
        .min(MAX_BODY_LEN);
    let body_len = {
        let body = rest
            .get_mut(..body_cap)
            .ok_or(too_small(HEADER_LEN + CRC_LEN))?;
        postcard::to_slice(file, body)
            .map_err(|source| TableFileError::Encode {
                capacity: body_cap,
                source,
            })?
            .len()
    };
    let len16 =
        u16::try_from(body_len).map_err(|_| TableFileError::BodyTooLong { length: body_len })?;
    *header = header_bytes(len16);
    let (body, after_body) = rest
        .split_at_mut_checked(body_len)
        .ok_or(too_small(HEADER_LEN + body_len + CRC_LEN))?;
    let crc_slot = after_body
        .first_chunk_mut::<CRC_LEN>()
        .ok_or(too_small(HEADER_LEN + body_len + CRC_LEN))?;
    let mut digest = CRC32.digest();
    digest.update(header);
    digest.update(body);
    *crc_slot = digest.finalize().to_le_bytes();
    Ok(HEADER_LEN + body_len + CRC_LEN)
}

/// Decodes and validates a table file.
pub fn decode(bytes: &[u8]) -> Result<UnitTableFile, TableFileError> {
    let available = bytes.len();
    let truncated = |needed| TableFileError::Truncated { needed, available };
    let (header, after_header) = bytes
        .split_first_chunk::<HEADER_LEN>()
        .ok_or(truncated(HEADER_LEN + CRC_LEN))?;
    let [m0, m1, m2, m3, v0, v1, l0, l1] = *header;
    if [m0, m1, m2, m3] != MAGIC {
        return Err(TableFileError::BadMagic {
            found: [m0, m1, m2, m3],
        });
    }
    let version = u16::from_le_bytes([v0, v1]);
    if version != FORMAT_VERSION {
        return Err(TableFileError::UnsupportedVersion(version));
    }
    let body_len = usize::from(u16::from_le_bytes([l0, l1]));
    if body_len > MAX_BODY_LEN {
        return Err(TableFileError::BodyTooLong { length: body_len });
    }
    let expected = HEADER_LEN + body_len + CRC_LEN;
    let (body, after_body) = after_header
        .split_at_checked(body_len)
        .ok_or(truncated(expected))?;
    let (crc_bytes, trailing) = after_body
        .split_first_chunk::<CRC_LEN>()
        .ok_or(truncated(expected))?;
    if !trailing.is_empty() {
        return Err(TableFileError::TrailingBytes {
            expected,
            found: available,
        });
    }
    let stored = u32::from_le_bytes(*crc_bytes);
    let mut digest = CRC32.digest();
    digest.update(header);
    digest.update(body);
    let computed = digest.finalize();
    if stored != computed {
        return Err(TableFileError::CrcMismatch { stored, computed });
    }
    let (file, rest): (UnitTableFile, &[u8]) =
        postcard::take_from_bytes(body).map_err(TableFileError::Decode)?;
    if !rest.is_empty() {
        return Err(TableFileError::BodyNotConsumed {
            unread: rest.len(),
            body_len,
        });
    }
    file.calibration.validate()?;
    Ok(file)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::string::ToString;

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
        assert_eq!(
            decode(&long[..n + 1]),
            Err(TableFileError::TrailingBytes {
                expected: n,
                found: n + 1
            })
        );
        assert_eq!(
            decode(&good[..n - 1]),
            Err(TableFileError::Truncated {
                needed: n,
                available: n - 1
            })
        );
        let mut bad_magic = buf;
        bad_magic[0] = b'X';
        let e = decode(&bad_magic[..n]).unwrap_err();
        assert_eq!(e, TableFileError::BadMagic { found: *b"XSCL" });
        assert!(e.to_string().contains("bad magic [58, 53, 43, 4c]"), "{e}");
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
        let e = decode(&buf[..n]).unwrap_err();
        assert!(
            matches!(
                e,
                TableFileError::Invalid(CalibrationError::NonFinite {
                    level: nav_types::SensitivityLevel::L3,
                    field: "o",
                    ..
                })
            ),
            "{e:?}"
        );
        assert!(core::error::Error::source(&e).is_some());
        let mut small = [0u8; 64];
        assert!(matches!(
            encode(&sample(), &mut small),
            Err(TableFileError::Encode { capacity: 52, .. })
        ));
        let mut tiny = [0u8; 11];
        assert_eq!(
            encode(&sample(), &mut tiny),
            Err(TableFileError::BufferTooSmall {
                needed: 12,
                available: 11
            })
        );
    }
}
