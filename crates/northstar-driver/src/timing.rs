//! The report timing law, shared by the driver (timeouts) and the emulator (when reports
//! come out), so the flight app sees realistic gaps.
//!
//! Section IV.C gives one point: five beacons at N = 4500 samples per measurement give
//! "about 6 Hz", and the rate falls as N and the number of beacons grow. The project's
//! law (a documented choice, `docs/northstar-protocol.md`):
//!
//! ```text
//! cycle_us = beacons * N / SAMPLE_RATE_HZ * 1e6 + CYCLE_OVERHEAD_US
//!          = beacons * N * 20/3 us + 16 667 us      (5 x 4500 -> 166 667 us = 6.0 Hz)
//! ```
//!
//! The report must also cross the serial link: a frame of `frame_bytes` takes
//! `frame_bytes * 10 / baud` seconds (8N1: 10 bit times per byte). While the previous
//! report is still being sent the sensor drops the new one (its sequence number is
//! consumed, so the driver counts it lost), so at 1200 baud a 5-beacon, 6 Hz
//! configuration delivers only every third report (49 bytes = 408 ms on the wire). The
//! flight app therefore configures 115200 baud (49 bytes = 4.25 ms).

use crate::protocol::{CRC_LEN, HEADER_LEN, REPORT_BEACON_LEN, REPORT_HEADER_LEN};

/// Demodulator sample rate implied by the law, samples per second per beacon slot.
pub const SAMPLE_RATE_HZ: u64 = 150_000;
/// Fixed per-cycle overhead (solution and output), microseconds.
pub const CYCLE_OVERHEAD_US: u64 = 16_667;
/// Bit times per byte on the wire (8 data bits, 1 start, 1 stop).
pub const BITS_PER_BYTE: u64 = 10;

/// Measurement cycle period for `beacons` beacons at `samples` samples per measurement.
pub const fn cycle_period_us(beacons: usize, samples: u16) -> u64 {
    (beacons as u64 * samples as u64 * 1_000_000) / SAMPLE_RATE_HZ + CYCLE_OVERHEAD_US
}

/// Bytes of a report frame carrying `beacons` beacons.
pub const fn report_frame_bytes(beacons: usize) -> usize {
    HEADER_LEN + REPORT_HEADER_LEN + beacons * REPORT_BEACON_LEN + CRC_LEN
}

/// Time to send `bytes` bytes at `baud`, microseconds (rounded up).
pub const fn wire_time_us(bytes: usize, baud: u32) -> u64 {
    if baud == 0 {
        return u64::MAX;
    }
    (bytes as u64 * BITS_PER_BYTE * 1_000_000).div_ceil(baud as u64)
}

/// Cycles between delivered reports: 1 if the link keeps up, more if reports are dropped
/// while the previous one is still on the wire.
pub const fn cycles_per_delivered_report(beacons: usize, samples: u16, baud: u32) -> u64 {
    let cycle = cycle_period_us(beacons, samples);
    let wire = wire_time_us(report_frame_bytes(beacons), baud);
    if wire <= cycle {
        1
    } else {
        wire.div_ceil(cycle)
    }
}

/// Interval between delivered reports in continuous mode, microseconds.
pub const fn delivered_report_interval_us(beacons: usize, samples: u16, baud: u32) -> u64 {
    cycle_period_us(beacons, samples) * cycles_per_delivered_report(beacons, samples, baud)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn five_beacons_at_4500_is_about_6_hz() {
        // Section IV.C: "about 6 Hz".
        let hz = 1e6 / cycle_period_us(5, 4500) as f64;
        assert!((hz - 6.0).abs() < 0.05, "{hz}");
    }

    #[test]
    fn rate_falls_with_beacons_and_samples() {
        for b in 2..5 {
            assert!(cycle_period_us(b + 1, 4500) > cycle_period_us(b, 4500));
        }
        assert!(cycle_period_us(5, 10_000) > cycle_period_us(5, 4500));
        assert!(cycle_period_us(5, 500) < cycle_period_us(5, 4500));
    }

    #[test]
    fn slow_link_cannot_carry_six_hz() {
        assert_eq!(report_frame_bytes(5), 49);
        // 49 bytes * 10 bits at 1200 baud = 408.3 ms > 166.7 ms cycle: every third report.
        assert_eq!(wire_time_us(49, 1200), 408_334);
        assert_eq!(cycles_per_delivered_report(5, 4500, 1200), 3);
        assert_eq!(cycles_per_delivered_report(5, 4500, 115_200), 1);
        assert_eq!(cycles_per_delivered_report(5, 4500, 9600), 1);
    }
}
