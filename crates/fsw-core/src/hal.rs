//! Hardware seams: everything the core needs from the board, as traits.
//!
//! The integrating team implements these for its bus; the host binary implements them on
//! serial devices and UDP sockets; the SIL implements them in memory on a simulated clock.

/// Monotonic time source, microseconds since an arbitrary epoch. The only source of
/// time the core ever reads.
pub trait MonotonicClock {
    /// Current time.
    fn now_us(&self) -> u64;
}

/// Where encoded telemetry packets go (a radio, a UDP socket, a file, a buffer).
pub trait TelemetrySink {
    /// Takes one complete packet. A sink that cannot take it returns `false`; the core
    /// counts the drop in housekeeping and goes on.
    fn send(&mut self, packet: &[u8]) -> bool;
}

/// Where raw telecommand packets come from. Returns the length of the next packet copied
/// into `buf`, or `None` when there is none. Every packet is validated by the core.
pub trait TelecommandSource {
    /// Next pending telecommand packet, if any.
    fn poll(&mut self, buf: &mut [u8]) -> Option<usize>;

    /// Packets the link itself refused before the app saw them (for example a datagram
    /// from an address that may not command), in total since start. Housekeeping adds them
    /// to the app's own rejections.
    fn rejected_count(&self) -> u32 {
        0
    }
}

/// Optional chaser angular rate from the bus (a gyro), rad/s in the chaser frame.
pub trait ChaserRateSource {
    /// Latest rate, if one is available and valid.
    fn rate_radps(&mut self) -> Option<[f64; 3]>;
}

/// A watchdog, kicked only while the app is healthy.
pub trait Watchdog {
    /// Resets the watchdog timer.
    fn kick(&mut self);
}

/// No chaser gyro.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoChaserRate;

impl ChaserRateSource for NoChaserRate {
    fn rate_radps(&mut self) -> Option<[f64; 3]> {
        None
    }
}

/// No telecommand link.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoTelecommands;

impl TelecommandSource for NoTelecommands {
    fn poll(&mut self, _buf: &mut [u8]) -> Option<usize> {
        None
    }
}

/// A watchdog that does nothing (bench and SIL).
#[derive(Clone, Copy, Debug, Default)]
pub struct NoWatchdog;

impl Watchdog for NoWatchdog {
    fn kick(&mut self) {}
}
