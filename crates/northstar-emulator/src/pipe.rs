//! An in-memory duplex serial line implementing the `embedded-io` traits on both ends.
//!
//! Each byte carries the baud it was sent at; a reader at a different baud receives a
//! garbled byte instead (a UART at the wrong rate sees framing errors and junk), so a
//! sensor that restarts at its 1200 baud power-on default while the host listens at
//! 115200 looks, to the host, like garbage followed by silence, as on a real link.
//! Writes never block (the line model of the emulator paces the bytes); a read with no
//! byte available returns `Ok(0)`, so callers check [`embedded_io::ReadReady`] first.

use std::collections::VecDeque;
use std::convert::Infallible;
use std::sync::{Arc, Mutex, MutexGuard};

#[derive(Debug, Default)]
struct Shared {
    // Index 0: bytes travelling to the host end; 1: to the sensor end.
    queues: [VecDeque<(u8, u32)>; 2],
    baud: [u32; 2],
}

/// One end of the line.
#[derive(Debug, Clone)]
pub struct PipeEnd {
    shared: Arc<Mutex<Shared>>,
    // 0 = host end, 1 = sensor end.
    side: usize,
}

/// A connected pair: (host end, sensor end), both at `baud`.
pub fn duplex(baud: u32) -> (PipeEnd, PipeEnd) {
    let shared = Arc::new(Mutex::new(Shared {
        queues: [VecDeque::new(), VecDeque::new()],
        baud: [baud, baud],
    }));
    (
        PipeEnd {
            shared: shared.clone(),
            side: 0,
        },
        PipeEnd { shared, side: 1 },
    )
}

/// What a UART at the wrong baud makes of a byte: deterministic junk.
pub fn garble(byte: u8, sent_baud: u32, read_baud: u32) -> u8 {
    let mix = (sent_baud ^ read_baud.rotate_left(7)) as u8;
    byte.rotate_left(3) ^ mix ^ 0x3C
}

impl PipeEnd {
    fn lock(&self) -> MutexGuard<'_, Shared> {
        // A poisoned lock only means another thread panicked mid-test; the data is bytes.
        self.shared.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Sets this end's UART baud (applies to bytes written from now on and to how
    /// received bytes are read).
    pub fn set_baud(&self, baud: u32) {
        let side = self.side;
        self.lock().baud[side] = baud;
    }

    /// This end's baud.
    pub fn baud(&self) -> u32 {
        self.lock().baud[self.side]
    }

    /// Bytes waiting to be read at this end.
    pub fn available(&self) -> usize {
        self.lock().queues[self.side].len()
    }

    /// Reads everything waiting (as [`embedded_io::Read`] would, garbling included).
    pub fn drain(&self) -> Vec<u8> {
        let mut g = self.lock();
        let me = g.baud[self.side];
        let q = std::mem::take(&mut g.queues[self.side]);
        q.into_iter()
            .map(|(b, sent)| if sent == me { b } else { garble(b, sent, me) })
            .collect()
    }
}

impl embedded_io::ErrorType for PipeEnd {
    type Error = Infallible;
}

impl embedded_io::Read for PipeEnd {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, Infallible> {
        let mut g = self.lock();
        let me = g.baud[self.side];
        let q = &mut g.queues[self.side];
        let n = buf.len().min(q.len());
        for slot in buf.iter_mut().take(n) {
            if let Some((b, sent)) = q.pop_front() {
                *slot = if sent == me { b } else { garble(b, sent, me) };
            }
        }
        Ok(n)
    }
}

impl embedded_io::ReadReady for PipeEnd {
    fn read_ready(&mut self) -> Result<bool, Infallible> {
        Ok(!self.lock().queues[self.side].is_empty())
    }
}

impl embedded_io::Write for PipeEnd {
    fn write(&mut self, buf: &[u8]) -> Result<usize, Infallible> {
        let mut g = self.lock();
        let baud = g.baud[self.side];
        let other = 1 - self.side;
        g.queues[other].extend(buf.iter().map(|&b| (b, baud)));
        Ok(buf.len())
    }

    fn flush(&mut self) -> Result<(), Infallible> {
        Ok(())
    }
}

impl embedded_io::WriteReady for PipeEnd {
    fn write_ready(&mut self) -> Result<bool, Infallible> {
        Ok(true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_io::{Read, ReadReady, Write};

    #[test]
    fn bytes_cross_intact_at_equal_baud_and_garbled_otherwise() {
        let (mut host, mut sensor) = duplex(1200);
        sensor.write_all(&[1, 2, 3]).unwrap();
        assert!(host.read_ready().unwrap());
        let mut buf = [0u8; 8];
        assert_eq!(host.read(&mut buf).unwrap(), 3);
        assert_eq!(&buf[..3], &[1, 2, 3]);
        assert!(!host.read_ready().unwrap());
        host.set_baud(115_200);
        sensor.write_all(&[0xA5, 0x5A]).unwrap();
        let got = host.drain();
        assert_eq!(got.len(), 2);
        assert_ne!(got, vec![0xA5, 0x5A]);
        host.write_all(&[9]).unwrap();
        sensor.set_baud(115_200);
        assert_eq!(sensor.drain(), vec![9]);
    }
}
