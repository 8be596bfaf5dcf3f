//! The recording format's checks and the replay port's divergence accounting.

use embedded_io::{Read, ReadReady, Write};
use fsw_core::AppConfig;
use pil_replay::{
    chunk_header, header_bytes, Direction, FormatError, Recording, ReplayPort, Replayer,
};

fn config_bytes() -> Vec<u8> {
    let mut buf = vec![0u8; 1 << 16];
    let n = postcard::to_slice(&AppConfig::case_study(), &mut buf)
        .unwrap()
        .len();
    buf.truncate(n);
    buf
}

/// A recording of `ticks` ticks on 2 ports with the given chunks.
fn recording(ticks: u32, chunks: &[(u32, Direction, u8, &[u8])]) -> Vec<u8> {
    let config = config_bytes();
    let mut out = header_bytes(2, 20_000, ticks, config.len() as u32).to_vec();
    out.extend_from_slice(&config);
    for &(tick, dir, port, bytes) in chunks {
        out.extend_from_slice(&chunk_header(tick, dir, port, bytes.len() as u16));
        out.extend_from_slice(bytes);
    }
    out
}

#[test]
fn a_recording_round_trips_its_header_and_configuration() {
    let bytes = recording(3, &[(1, Direction::FromSensor, 1, b"abc")]);
    let rec = Recording::parse(&bytes).unwrap();
    assert_eq!((rec.ports, rec.period_us, rec.ticks), (2, 20_000, 3));
    assert_eq!(rec.config().unwrap(), AppConfig::case_study());
    assert_eq!(rec.input_bytes(), 3);
}

#[test]
fn each_tick_gets_its_own_bytes_at_its_recorded_time() {
    let bytes = recording(
        3,
        &[
            (0, Direction::FromSensor, 0, b"ab"),
            (2, Direction::FromSensor, 0, b"c"),
            (2, Direction::FromSensor, 1, b"de"),
        ],
    );
    let mut replayer = Replayer::new(Recording::parse(&bytes).unwrap());
    let mut ports = [ReplayPort::new(); 2];
    let mut buf = [0u8; 8];
    let mut seen = Vec::new();
    while let Some((tick, clock)) = replayer.next_tick(&mut ports) {
        assert_eq!(clock.0, u64::from(tick) * 20_000);
        for (i, p) in ports.iter_mut().enumerate() {
            while p.read_ready().unwrap() {
                let n = p.read(&mut buf).unwrap();
                seen.push((tick, i, buf[..n].to_vec()));
            }
        }
    }
    assert_eq!(
        seen,
        vec![
            (0, 0, b"ab".to_vec()),
            (2, 0, b"c".to_vec()),
            (2, 1, b"de".to_vec())
        ]
    );
    assert!(ports.iter().all(|p| p.divergence() == 0));
}

#[test]
fn unread_input_and_wrong_missing_or_extra_writes_are_divergence() {
    let bytes = recording(
        3,
        &[
            (0, Direction::FromSensor, 0, b"abc"),
            (0, Direction::ToSensor, 0, b"xyz"),
            (1, Direction::ToSensor, 1, b"uv"),
        ],
    );
    let mut replayer = Replayer::new(Recording::parse(&bytes).unwrap());
    let mut ports = [ReplayPort::new(); 2];
    let mut buf = [0u8; 2];
    replayer.next_tick(&mut ports).unwrap();
    assert_eq!(ports[0].read(&mut buf).unwrap(), 2); // "c" stays unread: 1
    ports[0].write(b"xyq").unwrap(); // one byte differs: 1
    ports[1].write(b"!").unwrap(); // nothing was expected: 1
    replayer.next_tick(&mut ports).unwrap();
    assert_eq!((ports[0].divergence(), ports[1].divergence()), (2, 1));
    ports[1].write(b"u").unwrap(); // "v" missing: 1
    replayer.next_tick(&mut ports).unwrap();
    assert_eq!(ports[1].divergence(), 2);
    assert_eq!(ports[0].divergence(), 2);
}

#[test]
fn malformed_recordings_are_refused_with_the_field_and_the_value() {
    let good = recording(2, &[(1, Direction::FromSensor, 1, b"abc")]);
    let config_len = config_bytes().len();
    let chunk_at = pil_replay::HEADER_LEN + config_len;
    let cases: Vec<(Vec<u8>, FormatError, &str)> = vec![
        (
            {
                let mut b = good.clone();
                b[0] = b'X';
                b
            },
            FormatError::Magic {
                found: *b"XSPILREC",
            },
            "not a PIL recording",
        ),
        (
            {
                let mut b = good.clone();
                b[8] = 9;
                b
            },
            FormatError::Version { found: 9 },
            "recording version 9, this build reads version 1",
        ),
        (
            {
                let mut b = good.clone();
                b[10] = 0;
                b
            },
            FormatError::Header {
                field: "ports",
                found: 0,
                min: 1,
                max: 4,
            },
            "ports is 0, allowed 1..=4",
        ),
        (
            good[..good.len() - 1].to_vec(),
            FormatError::Truncated {
                field: "chunk bytes",
                offset: chunk_at + 8,
                needed: 3,
                available: 2,
            },
            "needs 3 bytes, 2 left",
        ),
        (
            recording(1, &[(1, Direction::FromSensor, 0, b"a")]),
            FormatError::Chunk {
                offset: chunk_at,
                field: "tick",
                found: 1,
                max: 0,
            },
            "tick is 1, allowed 0..=0",
        ),
        (
            recording(2, &[(0, Direction::FromSensor, 2, b"a")]),
            FormatError::Chunk {
                offset: chunk_at,
                field: "port",
                found: 2,
                max: 1,
            },
            "port is 2, allowed 0..=1",
        ),
        (
            recording(
                3,
                &[
                    (2, Direction::FromSensor, 0, b"a"),
                    (1, Direction::FromSensor, 0, b"b"),
                ],
            ),
            FormatError::Order {
                offset: chunk_at + 9,
                tick: 1,
                previous_tick: 2,
            },
            "is not after the previous one",
        ),
    ];
    for (bytes, want, words) in cases {
        let got = Recording::parse(&bytes).unwrap_err();
        assert_eq!(got, want);
        assert!(got.to_string().contains(words), "{got}");
    }
}

#[test]
fn a_configuration_that_is_not_an_app_config_is_refused() {
    let mut bytes = header_bytes(1, 20_000, 1, 3).to_vec();
    bytes.extend_from_slice(&[0xFF, 0xFF, 0xFF]);
    let rec = Recording::parse(&bytes).unwrap();
    assert_eq!(rec.config().unwrap_err(), FormatError::Config { len: 3 });
}
