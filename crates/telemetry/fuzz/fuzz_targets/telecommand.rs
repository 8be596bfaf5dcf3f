//! Arbitrary bytes as telecommands and calibration uploads: never a panic, and an accepted
//! command re-encodes to the same packet.
#![no_main]

use libfuzzer_sys::fuzz_target;
use telemetry::{decode_tc, encode_tc, tc::peek_tc, CalibrationUpload, Telecommand, DEFAULT_TC_APID, MAX_PACKET_LEN};

fuzz_target!(|data: &[u8]| {
    let mut up = CalibrationUpload::<2048>::new();
    for part in data.split(|&b| b == 0xA5) {
        let _ = peek_tc(part);
        let Ok(cmd) = decode_tc(part, DEFAULT_TC_APID) else { continue };
        let mut buf = [0u8; MAX_PACKET_LEN];
        let (seq, _) = peek_tc(part);
        let n = encode_tc(&cmd, DEFAULT_TC_APID, seq, &mut buf).unwrap();
        assert_eq!(&buf[..n], part);
        match cmd {
            Telecommand::CalUploadBegin(b) => { let _ = up.begin(&b); }
            Telecommand::CalUploadChunk(c) => { let _ = up.chunk(&c); }
            Telecommand::CalUploadCommit(_) => { let _ = up.commit(); }
            Telecommand::CalUploadAbort(_) => up.abort(),
            _ => {}
        }
    }
});
