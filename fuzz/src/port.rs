//! An in-memory serial port: reads come from a queue the target fills (in chunks of a
//! fuzzer-chosen size), writes are kept so the target can check what the driver sent.

use std::collections::VecDeque;

/// One end of a fake UART.
#[derive(Debug, Default)]
pub struct MemPort {
    /// Bytes waiting to be read.
    pub rx: VecDeque<u8>,
    /// Bytes written.
    pub tx: Vec<u8>,
    /// Largest read (at least 1).
    pub max_read: usize,
    /// Baud the driver set last.
    pub baud: u32,
    /// Bytes handed out by reads.
    pub read_total: usize,
}

impl MemPort {
    /// A port handing out at most `max_read` bytes per read.
    pub fn new(max_read: usize) -> Self {
        Self {
            max_read: max_read.max(1),
            ..Self::default()
        }
    }
}

impl embedded_io::ErrorType for MemPort {
    type Error = core::convert::Infallible;
}

impl embedded_io::ReadReady for MemPort {
    fn read_ready(&mut self) -> Result<bool, Self::Error> {
        Ok(!self.rx.is_empty())
    }
}

impl embedded_io::Read for MemPort {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, Self::Error> {
        let n = buf.len().min(self.rx.len()).min(self.max_read);
        for (d, s) in buf.iter_mut().zip(self.rx.drain(..n)) {
            *d = s;
        }
        self.read_total += n;
        Ok(n)
    }
}

impl embedded_io::Write for MemPort {
    fn write(&mut self, buf: &[u8]) -> Result<usize, Self::Error> {
        self.tx.extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> Result<(), Self::Error> {
        Ok(())
    }
}

impl fsw_core::SensorPort for MemPort {
    fn set_baud(&mut self, baud: u32) {
        self.baud = baud;
    }
}

/// Every driver counter, for the "counters only grow" checks.
pub fn driver_counters(c: &northstar_driver::DriverCounters) -> [u32; 21] {
    [
        c.frames_ok,
        c.bytes_skipped,
        c.bad_crc,
        c.oversize,
        c.unknown_type,
        c.bad_length,
        c.bad_payload,
        c.reports,
        c.reports_lost,
        c.duplicate_reports,
        c.identical_reports,
        c.sequence_errors,
        c.retries,
        c.timeouts,
        c.nacks,
        c.unexpected_frames,
        c.restarts,
        c.silences,
        c.config_failures,
        c.port_errors,
        c.tx_overflows,
    ]
}

/// Panics unless every counter of `after` is at least the one of `before`.
pub fn assert_grew(before: &[u32], after: &[u32], what: &str) {
    for (k, (b, a)) in before.iter().zip(after).enumerate() {
        assert!(a >= b, "{what}: counter {k} went down: {b} -> {a}");
    }
}
