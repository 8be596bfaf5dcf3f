//! Telecommand packets, built valid (header and CRC computed) then damaged or not, through
//! the flight decoder, the ground stream scanner and the calibration upload: an accepted
//! command re-encodes to the same packet, an intact valid one is always accepted, the
//! ground side accepts exactly what the flight side accepts, and a committed upload hands
//! over exactly the bytes of its CRC, which then go to the table-file decoder.
#![no_main]

use libfuzzer_sys::fuzz_target;
use relnav_fuzz::tc::TcSpec;
use std::sync::atomic::AtomicBool;
use telemetry::tc::peek_tc;
use telemetry::{decode_tc, encode_tc, CalibrationUpload, Telecommand, UploadState};
use telemetry::{DEFAULT_TC_APID, MAX_PACKET_LEN};

static ACCEPTED: AtomicBool = AtomicBool::new(false);
static COMMITTED: AtomicBool = AtomicBool::new(false);

fn ground_accepts(p: &[u8]) -> Option<Result<Telecommand, telemetry::TcError>> {
    let mut d = ground::decode::Decoder::new(telemetry::Framing::Ccsds, Some(DEFAULT_TC_APID));
    let mut seen = None;
    d.process(p, true, &mut |x| {
        if let ground::decode::Item::Tc { result, .. } = x.item {
            if x.offset == 0 {
                seen = Some(result);
            }
        }
    });
    seen
}

/// A whole upload of `table` as packets (begin, chunks, commit), ahead of the fuzzer's own.
fn upload(table: &[u8]) -> Vec<TcSpec> {
    if table.is_empty() {
        return Vec::new();
    }
    let (begin, chunks) = telemetry::calibration::upload_chunks(table);
    let cmds = core::iter::once(Telecommand::CalUploadBegin(begin))
        .chain(chunks.map(Telecommand::CalUploadChunk))
        .chain(core::iter::once(Telecommand::CalUploadCommit(
            telemetry::tc::CalUploadCommit {},
        )));
    cmds.enumerate()
        .map(|(seq, c)| {
            let mut buf = [0u8; MAX_PACKET_LEN];
            let n = encode_tc(&c, DEFAULT_TC_APID, seq as u16, &mut buf).expect("encodes");
            TcSpec {
                packet: buf[..n].to_vec(),
                intact: Some(c),
            }
        })
        .collect()
}

fuzz_target!(|input: (Vec<u8>, Vec<TcSpec>)| {
    relnav_fuzz::exec();
    let (table, cmds) = input;
    let mut up = CalibrationUpload::<{ fsw_core::app::MAX_TABLE_LEN }>::new();
    let table = &table[..table.len().min(fsw_core::app::MAX_TABLE_LEN)];
    for spec in upload(table).iter().chain(&cmds) {
        let p = &spec.packet;
        let r = decode_tc(p, DEFAULT_TC_APID);
        if let Some(cmd) = spec.intact {
            assert_eq!(r, Ok(cmd), "an intact valid command was refused");
        }
        let Ok(cmd) = r else {
            if let Some(Ok(c)) = ground_accepts(p) {
                panic!("the ground decoder accepted {c:?}, the flight decoder refused it");
            }
            continue;
        };
        relnav_fuzz::milestone("accepted telecommand", &ACCEPTED);
        cmd.validate().expect("decode_tc validated it");
        let mut buf = [0u8; MAX_PACKET_LEN];
        let (seq, _) = peek_tc(p);
        let n = encode_tc(&cmd, DEFAULT_TC_APID, seq, &mut buf).expect("re-encodes");
        assert_eq!(&buf[..n], &p[..], "re-encoded bytes differ");
        assert_eq!(
            ground_accepts(p),
            Some(Ok(cmd)),
            "the ground decoder disagrees"
        );
        upload_step(&mut up, &cmd);
    }
});

fn upload_step<const N: usize>(up: &mut CalibrationUpload<N>, cmd: &Telecommand) {
    match cmd {
        Telecommand::CalUploadBegin(b) => {
            let _ = up.begin(b);
        }
        Telecommand::CalUploadChunk(c) => {
            let _ = up.chunk(c);
        }
        Telecommand::CalUploadCommit(_) => {
            if let Ok(table) = up.commit() {
                relnav_fuzz::milestone("committed upload", &COMMITTED);
                if let Ok(f) = northstar_model::table_file::decode(table) {
                    let mut out = [0u8; northstar_model::table_file::MAX_FILE_LEN];
                    let n = northstar_model::table_file::encode(&f, &mut out).expect("encodes");
                    assert_eq!(northstar_model::table_file::decode(&out[..n]), Ok(f));
                }
            }
        }
        Telecommand::CalUploadAbort(_) => up.abort(),
        _ => {}
    }
    if let UploadState::Receiving {
        chunk_count,
        received,
        table_len,
        ..
    } = up.state()
    {
        assert!(
            received <= chunk_count,
            "{received} of {chunk_count} chunks"
        );
        assert!(table_len as usize <= N, "{table_len} bytes staged in {N}");
    }
}
