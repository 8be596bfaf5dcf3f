//! The calibration table file decoder: raw bytes, or a real file (the Appendix B unit) with
//! fuzzer edits and its CRC recomputed, so the postcard body and the plausibility checks
//! behind the CRC are reached. Whatever decodes passes `UnitCalibration::validate` and
//! re-encodes to exactly the bytes it was decoded from (one table, one file: the decoder
//! refuses non-canonical bodies such as overlong varints, which this target found;
//! docs/fuzzing.md); the file unedited decodes to what was encoded.
#![no_main]

use arbitrary::{Arbitrary, Unstructured};
use libfuzzer_sys::fuzz_target;
use northstar_model::table_file::{self, UnitTableFile, CRC32, CRC_LEN, MAX_FILE_LEN};
use northstar_model::UnitCalibration;
use std::sync::atomic::AtomicBool;

static DECODED_EDITED: AtomicBool = AtomicBool::new(false);

#[derive(Arbitrary, Debug)]
struct Edited {
    unit_id: u32,
    edits: Vec<(u16, u8)>,
    reseal: bool,
    cut: u8,
}

// First byte below 0x80: the rest is a raw file (the seeds are real files); otherwise the
// rest chooses edits to a real file.
fuzz_target!(|data: &[u8]| {
    relnav_fuzz::exec();
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    let input = if mode < 0x80 {
        None
    } else {
        Some(
            Edited::arbitrary(&mut Unstructured::new(rest)).unwrap_or(Edited {
                unit_id: 0,
                edits: Vec::new(),
                reseal: false,
                cut: 0,
            }),
        )
    };
    let (bytes, original) = match input {
        None => (rest.to_vec(), None),
        Some(Edited {
            unit_id,
            edits,
            reseal,
            cut,
        }) => {
            let f = UnitTableFile::unfitted(unit_id, UnitCalibration::appendix_b());
            let mut out = [0u8; MAX_FILE_LEN];
            let n = table_file::encode(&f, &mut out).expect("the Appendix B file fits");
            let mut b = out[..n].to_vec();
            for (at, xor) in &edits {
                let i = usize::from(*at) % (n - CRC_LEN);
                b[i] ^= xor;
            }
            if reseal {
                let crc = CRC32.checksum(&b[..n - CRC_LEN]);
                b[n - CRC_LEN..].copy_from_slice(&crc.to_le_bytes());
            }
            if cut > 250 {
                b.truncate(n - usize::from(cut - 250));
            }
            let unedited = edits.iter().all(|(_, x)| *x == 0) && b.len() == n;
            (b, unedited.then_some(f))
        }
    };
    match table_file::decode(&bytes) {
        Ok(f) => {
            f.calibration.validate().expect("a decoded table is valid");
            let mut out = [0u8; MAX_FILE_LEN];
            let n = table_file::encode(&f, &mut out).expect("re-encodes");
            assert_eq!(
                &out[..n],
                &bytes[..],
                "an accepted file is not what its table encodes to"
            );
            if let Some(o) = original {
                assert_eq!(f, o);
            } else {
                relnav_fuzz::milestone("edited table decoded", &DECODED_EDITED);
            }
        }
        Err(e) => {
            assert!(original.is_none(), "the unedited file was refused: {e}");
            assert!(!e.to_string().is_empty());
        }
    }
});
