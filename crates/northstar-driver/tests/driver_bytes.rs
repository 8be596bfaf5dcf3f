//! Arbitrary sensor output, in arbitrary chunks at arbitrary times: the driver never
//! panics, its state stays one of the enum's, and every received byte is accounted.
// Test code: a failed unwrap, index or cast is how it reports a broken setup (the
// flight lint policy is for library code).
#![allow(clippy::indexing_slicing)]

use nav_types::{FrequencyId, SensorId};
use northstar_driver::{Driver, DriverOutput, SensorConfig};
use proptest::prelude::*;

struct Port<'a> {
    data: &'a [u8],
    written: usize,
}
impl embedded_io::ErrorType for Port<'_> {
    type Error = core::convert::Infallible;
}
impl embedded_io::ReadReady for Port<'_> {
    fn read_ready(&mut self) -> Result<bool, Self::Error> {
        Ok(!self.data.is_empty())
    }
}
impl embedded_io::Read for Port<'_> {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, Self::Error> {
        let n = buf.len().min(self.data.len()).min(7);
        buf[..n].copy_from_slice(&self.data[..n]);
        self.data = &self.data[n..];
        Ok(n)
    }
}
impl embedded_io::Write for Port<'_> {
    fn write(&mut self, buf: &[u8]) -> Result<usize, Self::Error> {
        self.written += buf.len();
        Ok(buf.len())
    }
    fn flush(&mut self) -> Result<(), Self::Error> {
        Ok(())
    }
}

proptest! {
    #[test]
    fn arbitrary_input_never_panics(
        chunks in proptest::collection::vec((proptest::collection::vec(any::<u8>(), 0..80), 0u64..2_000_000), 0..40)
    ) {
        let ids: Vec<FrequencyId> = (0..5).filter_map(FrequencyId::new).collect();
        let mut d = Driver::new(SensorId(0), SensorConfig::flight(&ids).unwrap()).unwrap();
        let mut now = 0u64;
        let mut reports = 0u32;
        let mut total = 0usize;
        for (bytes, dt) in &chunks {
            now += dt;
            total += bytes.len();
            let mut port = Port { data: bytes, written: 0 };
            d.poll(&mut port, now, &mut |o| if let DriverOutput::Report(_) = o { reports += 1 });
            // The poll budget (1024 bytes) is larger than any chunk: everything is read.
            prop_assert!(port.data.is_empty());
            prop_assert!(port.written <= 32);
        }
        let c = d.counters();
        prop_assert_eq!(c.reports, reports);
        prop_assert!(c.bytes_skipped as usize <= total);
        let _ = d.state();
    }
}
