//! Arbitrary bytes as the sensor's output, in arbitrary chunks and times: the driver
//! never panics.
#![no_main]
use libfuzzer_sys::fuzz_target;
use nav_types::{FrequencyId, SensorId};
use northstar_driver::{Driver, SensorConfig};

struct Port<'a> {
    data: &'a [u8],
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
        Ok(buf.len())
    }
    fn flush(&mut self) -> Result<(), Self::Error> {
        Ok(())
    }
}

fuzz_target!(|data: &[u8]| {
    let ids: Vec<FrequencyId> = (0..5).filter_map(FrequencyId::new).collect();
    let mut d = Driver::new(SensorId(0), SensorConfig::flight(&ids).unwrap()).unwrap();
    let mut now = 0u64;
    for chunk in data.chunks(16) {
        now += 1 + chunk.first().copied().unwrap_or(0) as u64 * 10_000;
        let mut port = Port { data: chunk };
        d.poll(&mut port, now, &mut |_| {});
    }
    let _ = d.counters();
    let _ = d.state();
});
