//! Ground decode throughput (target: at least 200 MB/s on one core), CCSDS and MAVLink, on a
//! stream of every catalog message with 1 % of the bytes garbage between packets.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use ground::decode::decode_all;
use telemetry::{CcsdsFramer, Cuc, Framing, MavlinkFramer, TmMessage, CATALOG, MAX_PACKET_LEN};

fn stream(framing: Framing, target_len: usize) -> Vec<u8> {
    let mut ccsds = CcsdsFramer::new();
    let mut mav = MavlinkFramer::default();
    let mut s = Vec::with_capacity(target_len + MAX_PACKET_LEN);
    let mut seed = 1u64;
    let mut buf = [0u8; MAX_PACKET_LEN];
    let mut payload = [0u8; 255];
    while s.len() < target_len {
        for def in CATALOG {
            for b in payload.iter_mut() {
                seed ^= seed << 13;
                seed ^= seed >> 7;
                seed ^= seed << 17;
                *b = seed as u8;
            }
            let m = TmMessage::decode_payload(def.apid, &payload[..def.wire_len]).unwrap();
            let n = match framing {
                Framing::Ccsds => ccsds
                    .frame_tm(&m, Cuc::from_us(s.len() as u64), &mut buf)
                    .unwrap(),
                Framing::Mavlink => mav.frame(&m, &mut buf).unwrap(),
            };
            s.extend_from_slice(&buf[..n]);
            s.push(0x55); // a little garbage to resynchronise over
        }
    }
    s
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("ground_decode");
    for (name, framing) in [("ccsds", Framing::Ccsds), ("mavlink", Framing::Mavlink)] {
        let data = stream(framing, 4 << 20);
        g.throughput(Throughput::Bytes(data.len() as u64));
        g.bench_function(name, |b| {
            b.iter(|| {
                let mut n = 0u64;
                let s = decode_all(framing, None, &data, &mut |d| {
                    n += d.offset & 1;
                });
                assert!(s.total_packets() > 0);
                std::hint::black_box(n)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
