//! Parser throughput on a stream of 5-beacon report frames (target >= 50 MB/s on one
//! core) and the driver's memory (target <= 1 KiB per sensor, also asserted by a test).
// Bench code runs on the host only: a failed unwrap, index or cast is how it reports a broken setup (the
// flight lint policy is for library code).
#![allow(
    clippy::cast_possible_truncation,
    clippy::indexing_slicing,
    clippy::unwrap_used
)]

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use heapless::Vec as HVec;
use nav_types::{FrequencyId, SensitivityLevel, SensorId};
use northstar_driver::protocol::{encode_frame, RawBeacon, RawReport, Response, MAX_FRAME};
use northstar_driver::{Driver, Parsed, Parser, SensorConfig};
use std::hint::black_box;

fn report_stream(reports: usize) -> Vec<u8> {
    let mut out = Vec::new();
    for k in 0..reports {
        let beacons: HVec<RawBeacon, 5> = (0..5u8)
            .map(|b| RawBeacon {
                frequency: FrequencyId::new(b).unwrap(),
                level: SensitivityLevel::L1,
                x_raw: (k as i16).wrapping_mul(37).wrapping_add(b as i16 * 1000),
                y_raw: (k as i16).wrapping_mul(-53),
                intensity_raw: 5000 + (k % 100) as u16,
            })
            .collect();
        let r = Response::Report(RawReport {
            seq: k as u16,
            beacons,
        });
        let mut buf = [0u8; MAX_FRAME];
        let n = encode_frame(&r, &mut buf).unwrap();
        out.extend_from_slice(&buf[..n]);
    }
    out
}

fn parse(c: &mut Criterion) {
    let stream = report_stream(20_000); // ~1 MB
    let beacons: Vec<FrequencyId> = (0..5).map(|i| FrequencyId::new(i).unwrap()).collect();
    let cfg = SensorConfig::flight(&beacons).unwrap();
    eprintln!(
        "size_of::<Driver>() = {} bytes (target <= 1024); size_of::<Parser<Response>>() = {}",
        core::mem::size_of::<Driver>(),
        core::mem::size_of::<Parser<Response>>()
    );
    let _ = Driver::new(SensorId(0), cfg);
    let mut g = c.benchmark_group("parse");
    g.throughput(Throughput::Bytes(stream.len() as u64));
    g.bench_function("report_frames", |b| {
        b.iter(|| {
            let mut p = Parser::<Response>::new();
            let mut n = 0u32;
            p.feed(black_box(&stream), |x| {
                if let Parsed::Frame(Response::Report(r)) = x {
                    n = n.wrapping_add(r.beacons.len() as u32);
                }
            });
            black_box(n)
        })
    });
    g.finish();
}

criterion_group!(benches, parse);
criterion_main!(benches);
