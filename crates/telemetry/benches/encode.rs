//! Encoding a navigation packet (target: at most 1 microsecond), in both framings.
// Bench code runs on the host only: a failed unwrap, index or cast is how it reports a broken setup (the
// flight lint policy is for library code).
#![allow(clippy::unwrap_used)]

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use telemetry::{CcsdsFramer, Cuc, MavlinkFramer, NavSolution, TmMessage, MAX_PACKET_LEN};

fn nav() -> TmMessage {
    NavSolution {
        time_us: 123_456_789,
        position_m: [0.12, -0.03, 0.254],
        velocity_mps: [0.001, 0.0, -0.0127],
        attitude_q: [0.999, 0.01, -0.02, 0.03],
        rate_radps: [0.001, 0.002, 0.003],
        cov_diag: [1e-5; 12],
        time_since_fix_s: 0.2,
        mode: 2,
        quality: 3,
        fixes_used: 200,
    }
    .into()
}

fn bench(c: &mut Criterion) {
    let m = nav();
    let mut buf = [0u8; MAX_PACKET_LEN];
    let mut ccsds = CcsdsFramer::new();
    c.bench_function("encode_nav_ccsds", |b| {
        b.iter(|| {
            ccsds
                .frame_tm(
                    black_box(&m),
                    Cuc::from_us(black_box(123_456_789)),
                    &mut buf,
                )
                .unwrap()
        })
    });
    let mut mav = MavlinkFramer::default();
    c.bench_function("encode_nav_mavlink", |b| {
        b.iter(|| mav.frame(black_box(&m), &mut buf).unwrap())
    });
    let mut p = [0u8; 255];
    c.bench_function("encode_nav_payload", |b| {
        b.iter(|| black_box(&m).encode_payload(&mut p).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
