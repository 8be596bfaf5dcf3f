//! The calibration upload state machine against a model of it. A real table file (the
//! Appendix B unit, fuzzer-chosen unit id and fit records) is cut into chunks; the fuzzer
//! orders, repeats, damages, aborts and re-begins; every step goes through the
//! telecommand encoder and decoder, and each answer must be what the model predicts. A
//! commit must hand over exactly the bytes received, and when those are the file, the
//! table-file decoder must give the file back.
#![no_main]

use arbitrary::Arbitrary;
use libfuzzer_sys::fuzz_target;
use northstar_model::table_file::{self, LevelFitRecord, UnitTableFile, MAX_FILE_LEN};
use northstar_model::UnitCalibration;
use std::sync::atomic::AtomicBool;
use telemetry::calibration::{table_identifier, upload_chunks};
use telemetry::catalog::CAL_CHUNK_LEN;
use telemetry::tc::{CalUploadBegin, CalUploadChunk, CalUploadCommit};
use telemetry::NackReason;
use telemetry::{decode_tc, encode_tc, CalibrationUpload, Telecommand, DEFAULT_TC_APID};

static COMMITTED: AtomicBool = AtomicBool::new(false);
static APPLIED: AtomicBool = AtomicBool::new(false);

#[derive(Arbitrary, Debug)]
enum Op {
    Begin,
    /// A begin announcing another length (a multiple of the chunk length away).
    BeginOther(i8),
    Chunk(u8),
    ChunkDamaged {
        index: u8,
        at: u8,
        xor: u8,
    },
    ChunkShort(u8),
    AllChunks,
    Commit,
    Abort,
}

#[derive(Arbitrary, Debug)]
struct Input {
    unit_id: u32,
    fits: [(bool, u32, f64, f64, f64, f64); 4],
    ops: Vec<Op>,
}

/// The model: what the staging buffer should hold.
enum Model {
    Idle,
    Receiving {
        begin: CalUploadBegin,
        have: Vec<Option<Vec<u8>>>,
    },
}

fn through_tc(cmd: &Telecommand) -> Telecommand {
    let mut buf = [0u8; telemetry::MAX_PACKET_LEN];
    let n = encode_tc(cmd, DEFAULT_TC_APID, 7, &mut buf).expect("encodes");
    decode_tc(&buf[..n], DEFAULT_TC_APID).expect("an encoded valid command decodes")
}

fn table(input: &Input) -> Vec<u8> {
    let mut f = UnitTableFile::unfitted(input.unit_id, UnitCalibration::appendix_b());
    for (r, &(fitted, points, x, y, a, c)) in f.fits.iter_mut().zip(&input.fits) {
        *r = LevelFitRecord {
            fitted,
            points,
            x_rms_raw: x,
            y_rms_raw: y,
            angle_rms_deg: a,
            reduced_chi2: c,
        };
    }
    let mut out = [0u8; MAX_FILE_LEN];
    let n = table_file::encode(&f, &mut out).expect("an Appendix B file fits");
    out[..n].to_vec()
}

fuzz_target!(|input: Input| {
    relnav_fuzz::exec();
    let file = table(&input);
    let (begin, chunks) = upload_chunks(&file);
    let chunks: Vec<CalUploadChunk> = chunks.collect();
    let mut up = CalibrationUpload::<{ fsw_core::app::MAX_TABLE_LEN }>::new();
    let mut model = Model::Idle;
    for op in input.ops.iter().take(200) {
        let steps: Vec<Telecommand> = match op {
            Op::Begin => vec![Telecommand::CalUploadBegin(begin)],
            Op::BeginOther(d) => {
                let len = (begin.table_len as i64 + i64::from(*d) * CAL_CHUNK_LEN as i64)
                    .clamp(1, 60_000) as u32;
                vec![Telecommand::CalUploadBegin(CalUploadBegin {
                    table_len: len,
                    table_crc32: begin.table_crc32,
                    chunk_count: len.div_ceil(CAL_CHUNK_LEN as u32) as u16,
                })]
            }
            Op::Chunk(i) => vec![Telecommand::CalUploadChunk(
                chunks[usize::from(*i) % chunks.len()],
            )],
            Op::ChunkDamaged { index, at, xor } => {
                let mut c = chunks[usize::from(*index) % chunks.len()];
                let n = usize::from(c.chunk_len);
                c.data[usize::from(*at) % n] ^= xor | 1;
                vec![Telecommand::CalUploadChunk(c)]
            }
            Op::ChunkShort(i) => {
                let mut c = chunks[usize::from(*i) % chunks.len()];
                c.chunk_len -= 1;
                if c.chunk_len == 0 {
                    continue;
                }
                c.data[usize::from(c.chunk_len)] = 0;
                vec![Telecommand::CalUploadChunk(c)]
            }
            Op::AllChunks => chunks
                .iter()
                .map(|c| Telecommand::CalUploadChunk(*c))
                .collect(),
            Op::Commit => vec![Telecommand::CalUploadCommit(CalUploadCommit {})],
            Op::Abort => vec![Telecommand::CalUploadAbort(
                telemetry::tc::CalUploadAbort {},
            )],
        };
        for cmd in steps {
            step(&mut up, &mut model, &through_tc(&cmd), &file);
        }
    }
});

fn step<const N: usize>(
    up: &mut CalibrationUpload<N>,
    model: &mut Model,
    cmd: &Telecommand,
    file: &[u8],
) {
    match cmd {
        Telecommand::CalUploadBegin(b) => {
            let chunks = u64::from(b.table_len).div_ceil(CAL_CHUNK_LEN as u64);
            let expected = match model {
                Model::Receiving { .. } => Err(NackReason::BadState),
                Model::Idle if b.table_len as usize > N => Err(NackReason::TooLarge),
                Model::Idle if b.table_len == 0 || u64::from(b.chunk_count) != chunks => {
                    Err(NackReason::BadChunk)
                }
                Model::Idle => Ok(()),
            };
            // The model judges by the ack the ground would see (the error's nack reason).
            assert_eq!(
                up.begin(b).map_err(NackReason::from),
                expected,
                "begin {b:?}"
            );
            if expected.is_ok() {
                *model = Model::Receiving {
                    begin: *b,
                    have: vec![None; usize::from(b.chunk_count)],
                };
            }
        }
        Telecommand::CalUploadChunk(c) => {
            let expected = model_chunk(model, c);
            let got = up.chunk(c).map_err(NackReason::from);
            assert_eq!(got, expected, "chunk {}", c.chunk_index);
        }
        Telecommand::CalUploadCommit(_) => commit(up, model, file),
        Telecommand::CalUploadAbort(_) => {
            up.abort();
            *model = Model::Idle;
        }
        _ => unreachable!("only upload commands are sent"),
    }
}

fn model_chunk(model: &mut Model, c: &CalUploadChunk) -> Result<(), NackReason> {
    let Model::Receiving { begin, have } = model else {
        return Err(NackReason::BadState);
    };
    let i = usize::from(c.chunk_index);
    let start = i * CAL_CHUNK_LEN;
    let expected_len = (begin.table_len as usize)
        .saturating_sub(start)
        .min(CAL_CHUNK_LEN);
    let data = &c.data[..usize::from(c.chunk_len)];
    let Some(slot) = have.get_mut(i) else {
        return Err(NackReason::BadChunk);
    };
    if data.len() != expected_len {
        return Err(NackReason::BadChunk);
    }
    match slot {
        Some(old) if old.as_slice() == data => Ok(()),
        Some(_) => Err(NackReason::BadChunk),
        None => {
            *slot = Some(data.to_vec());
            Ok(())
        }
    }
}

fn commit<const N: usize>(up: &mut CalibrationUpload<N>, model: &mut Model, file: &[u8]) {
    let r = up.commit().map(|t| t.to_vec()).map_err(NackReason::from);
    let Model::Receiving { begin, have } = model else {
        assert_eq!(r, Err(NackReason::BadState));
        return;
    };
    if have.iter().any(Option::is_none) {
        assert_eq!(r, Err(NackReason::Incomplete));
        return;
    }
    let bytes: Vec<u8> = have.iter().flatten().flatten().copied().collect();
    let crc_ok = table_identifier(&bytes) == begin.table_crc32;
    *model = Model::Idle;
    if !crc_ok {
        assert_eq!(r, Err(NackReason::TableCrc));
        return;
    }
    assert_eq!(
        r.as_deref(),
        Ok(bytes.as_slice()),
        "the committed bytes are not what was sent"
    );
    relnav_fuzz::milestone("committed upload", &COMMITTED);
    if bytes == file {
        let f = table_file::decode(&bytes).expect("the uploaded file decodes");
        let mut out = [0u8; MAX_FILE_LEN];
        let n = table_file::encode(&f, &mut out).expect("encodes");
        assert_eq!(&out[..n], file);
        relnav_fuzz::milestone("table decoded from an upload", &APPLIED);
    }
}
