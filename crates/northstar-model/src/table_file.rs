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
//! (the body must be consumed exactly, and be the canonical encoding of what it decodes
//! to), then `UnitCalibration::validate` (plausible ranges), so a corrupt or truncated
//! upload is rejected with a reason and never replaces the table in use.
//!
//! Canonical form: postcard's varints accept overlong encodings (4711 as `e7 a4 00` as
//! well as `e7 24`), so without the check two different files, each with a valid CRC,
//! would decode to one table, and a ground tool comparing an upload's bytes or CRC with a
//! dump's would see them differ. The decoder re-encodes what it decoded, comparing byte
//! by byte as postcard produces them (no buffer), and refuses any difference: one table,
//! one file.
//!
//! It lives in the (no_std) model crate so the flight app decodes uploads with the same
//! code that `ground calibrate` encodes them with. See `docs/calibration.md`.

use crate::{CalibrationError, UnitCalibration};
use crc::{Crc, CRC_32_ISO_HDLC};
use postcard::ser_flavors::Flavor;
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
    /// The body decodes, but is not the canonical encoding of what it decodes to (for
    /// example an overlong varint), so the file is not the one `encode` writes.
    #[error(
        "table file body is not in canonical form: byte {offset} of its {body_len} differs \
         from the canonical encoding of the table it decodes to (an overlong number?); \
         re-encode the table"
    )]
    NotCanonical {
        /// First body byte that differs from the canonical encoding.
        offset: usize,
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

/// A postcard output that stores nothing: it compares each byte of an encoding, as it is
/// produced, with `expected`, and gives the offset of the first difference (a length
/// difference counts as one at the shorter length), or `None` when they are equal.
struct CompareWith<'a> {
    expected: &'a [u8],
    at: usize,
    first_difference: Option<usize>,
}

impl Flavor for CompareWith<'_> {
    type Output = Option<usize>;

    fn try_push(&mut self, byte: u8) -> postcard::Result<()> {
        if self.first_difference.is_none() && self.expected.get(self.at) != Some(&byte) {
            self.first_difference = Some(self.at);
        }
        self.at = self.at.saturating_add(1);
        Ok(())
    }

    fn finalize(self) -> postcard::Result<Option<usize>> {
        let short = (self.at != self.expected.len()).then(|| self.at.min(self.expected.len()));
        Ok(self.first_difference.or(short))
    }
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
    let check = CompareWith {
        expected: body,
        at: 0,
        first_difference: None,
    };
    // The comparing output never fails; were it to, the body is taken as not canonical.
    match postcard::serialize_with_flavor(&file, check) {
        Ok(None) => {}
        Ok(Some(offset)) => return Err(TableFileError::NotCanonical { offset, body_len }),
        Err(_) => {
            return Err(TableFileError::NotCanonical {
                offset: 0,
                body_len,
            })
        }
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

    /// The file with its header's body length and its CRC made to fit a new body.
    fn file_with_body(body: &[u8]) -> std::vec::Vec<u8> {
        let mut f = header_bytes(u16::try_from(body.len()).unwrap()).to_vec();
        f.extend_from_slice(body);
        let crc = CRC32.checksum(&f);
        f.extend_from_slice(&crc.to_le_bytes());
        f
    }

    /// The unit id (the first field, a varint) written overlong: postcard alone reads it
    /// as the same table, the decoder refuses it, naming the first byte that differs.
    #[test]
    fn overlong_varint_is_refused() {
        let mut buf = [0u8; MAX_FILE_LEN];
        let n = encode(&sample(), &mut buf).unwrap();
        let body = &buf[HEADER_LEN..n - CRC_LEN];
        // 4711 = 0x1267: canonical varint e7 24, overlong e7 a4 00.
        assert_eq!(&body[..2], &[0xe7, 0x24]);
        let mut long = std::vec![0xe7, 0xa4, 0x00];
        long.extend_from_slice(&body[2..]);
        let (same, rest): (UnitTableFile, &[u8]) = postcard::take_from_bytes(&long).unwrap();
        assert_eq!((same, rest.len()), (sample(), 0));
        let file = file_with_body(&long);
        let e = decode(&file).unwrap_err();
        assert_eq!(
            e,
            TableFileError::NotCanonical {
                offset: 1,
                body_len: long.len()
            }
        );
        assert!(
            e.to_string()
                .contains("not in canonical form: byte 1 of its"),
            "{e}"
        );
        // The canonical body through the same path is accepted: the helper is faithful.
        assert_eq!(decode(&file_with_body(body)), Ok(sample()));
        // A zero varint padded (00 -> 80 00) in the last fit record's `points` is refused
        // as well: the check covers the whole body, not only its start.
        let tail = body.len() - 4 * 8 - 1;
        assert_eq!(body[tail], 0, "points of the last (unfitted) level");
        let mut padded = body[..tail].to_vec();
        padded.extend_from_slice(&[0x80, 0x00]);
        padded.extend_from_slice(&body[tail + 1..]);
        assert_eq!(
            decode(&file_with_body(&padded)),
            Err(TableFileError::NotCanonical {
                offset: tail,
                body_len: padded.len()
            })
        );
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
