//! Serial devices for the bench: a POSIX terminal (a real UART adapter or a
//! pseudo-terminal) in raw mode, non-blocking, behind the `embedded-io` traits the
//! driver speaks.

use nix::poll::{poll, PollFd, PollFlags, PollTimeout};
use nix::sys::termios::{self, BaudRate, SetArg};
use std::fs::{File, OpenOptions};
use std::io::{ErrorKind, Read, Write};
use std::os::fd::AsFd;
use std::os::unix::fs::OpenOptionsExt;

/// Errors from a terminal device.
#[derive(Debug)]
pub struct TtyError(pub std::io::Error);

impl core::fmt::Display for TtyError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}", self.0)
    }
}

impl std::error::Error for TtyError {}

impl embedded_io::Error for TtyError {
    fn kind(&self) -> embedded_io::ErrorKind {
        match self.0.kind() {
            ErrorKind::TimedOut => embedded_io::ErrorKind::TimedOut,
            ErrorKind::Interrupted => embedded_io::ErrorKind::Interrupted,
            ErrorKind::InvalidInput => embedded_io::ErrorKind::InvalidInput,
            _ => embedded_io::ErrorKind::Other,
        }
    }
}

/// A terminal device in raw, non-blocking mode.
pub struct TtyPort {
    file: File,
    path: String,
    baud_errors: u32,
}

/// The termios speed for a baud rate of Table XI (1200-115200).
fn baud_rate(baud: u32) -> Option<BaudRate> {
    Some(match baud {
        1200 => BaudRate::B1200,
        2400 => BaudRate::B2400,
        4800 => BaudRate::B4800,
        9600 => BaudRate::B9600,
        19200 => BaudRate::B19200,
        38400 => BaudRate::B38400,
        57600 => BaudRate::B57600,
        115200 => BaudRate::B115200,
        _ => return None,
    })
}

impl TtyPort {
    /// Opens `path` (for example `/dev/ttyUSB0` or `/dev/pts/3`), raw mode at `baud`.
    pub fn open(path: &str, baud: u32) -> Result<Self, String> {
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags((nix::fcntl::OFlag::O_NONBLOCK | nix::fcntl::OFlag::O_NOCTTY).bits())
            .open(path)
            .map_err(|e| format!("cannot open serial device {path}: {e}"))?;
        let mut port = Self {
            file,
            path: path.to_string(),
            baud_errors: 0,
        };
        port.configure(baud)?;
        Ok(port)
    }

    /// Sets raw mode and the baud rate.
    pub fn configure(&mut self, baud: u32) -> Result<(), String> {
        let speed = baud_rate(baud)
            .ok_or_else(|| format!("{}: unsupported baud rate {baud}", self.path))?;
        let mut t = termios::tcgetattr(self.file.as_fd())
            .map_err(|e| format!("{}: not a terminal ({e})", self.path))?;
        termios::cfmakeraw(&mut t);
        termios::cfsetspeed(&mut t, speed).map_err(|e| format!("{}: {e}", self.path))?;
        termios::tcsetattr(self.file.as_fd(), SetArg::TCSANOW, &t)
            .map_err(|e| format!("{}: {e}", self.path))?;
        Ok(())
    }

    /// Changes only the line speed, keeping raw mode (the driver's baud switches).
    ///
    /// Applied at once (`TCSANOW`): the driver switches only after the sensor has acked the
    /// command at the old rate, so nothing it wrote is still waiting in the output queue;
    /// waiting for the queue to drain (`TCSADRAIN`) could block the cycle forever on a
    /// pseudo-terminal nobody reads.
    pub fn set_speed(&mut self, baud: u32) -> Result<(), String> {
        let speed = baud_rate(baud)
            .ok_or_else(|| format!("{}: unsupported baud rate {baud}", self.path))?;
        let mut t = termios::tcgetattr(self.file.as_fd())
            .map_err(|e| format!("{}: not a terminal ({e})", self.path))?;
        termios::cfsetspeed(&mut t, speed).map_err(|e| format!("{}: {e}", self.path))?;
        termios::tcsetattr(self.file.as_fd(), SetArg::TCSANOW, &t)
            .map_err(|e| format!("{}: {e}", self.path))
    }

    /// The line speed in force, as read back from the terminal.
    pub fn speed(&self) -> Option<u32> {
        let t = termios::tcgetattr(self.file.as_fd()).ok()?;
        speed_baud(termios::cfgetospeed(&t))
    }

    /// The device path.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// Baud switches that the terminal refused (each also reported once on stderr).
    pub fn baud_errors(&self) -> u32 {
        self.baud_errors
    }
}

/// The baud rate of a termios speed of Table XI, if it is one.
pub fn speed_baud(speed: BaudRate) -> Option<u32> {
    [1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200]
        .into_iter()
        .find(|&b| baud_rate(b) == Some(speed))
}

impl fsw_core::SensorPort for TtyPort {
    /// Reconfigures the terminal's speed. The trait cannot fail, so a refusal is counted
    /// and reported on stderr (once per device); the driver then sees a dead link, probes
    /// again and reports the failure in its counters.
    fn set_baud(&mut self, baud: u32) {
        if let Err(e) = self.set_speed(baud) {
            if self.baud_errors == 0 {
                eprintln!("fsw-app: {e}");
            }
            self.baud_errors = self.baud_errors.saturating_add(1);
        }
    }
}

impl embedded_io::ErrorType for TtyPort {
    type Error = TtyError;
}

impl embedded_io::ReadReady for TtyPort {
    fn read_ready(&mut self) -> Result<bool, TtyError> {
        let mut fds = [PollFd::new(self.file.as_fd(), PollFlags::POLLIN)];
        match poll(&mut fds, PollTimeout::ZERO) {
            Ok(n) => Ok(n > 0
                && fds[0]
                    .revents()
                    .is_some_and(|r| r.contains(PollFlags::POLLIN))),
            Err(nix::errno::Errno::EINTR) => Ok(false),
            Err(e) => Err(TtyError(std::io::Error::from(e))),
        }
    }
}

impl embedded_io::Read for TtyPort {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, TtyError> {
        match self.file.read(buf) {
            Ok(n) => Ok(n),
            // Non-blocking: nothing there yet is not end of stream.
            Err(e) if e.kind() == ErrorKind::WouldBlock || e.kind() == ErrorKind::Interrupted => {
                Ok(0)
            }
            Err(e) => Err(TtyError(e)),
        }
    }
}

impl embedded_io::Write for TtyPort {
    fn write(&mut self, buf: &[u8]) -> Result<usize, TtyError> {
        match self.file.write(buf) {
            Ok(n) => Ok(n),
            Err(e) if e.kind() == ErrorKind::WouldBlock || e.kind() == ErrorKind::Interrupted => {
                Ok(0)
            }
            Err(e) => Err(TtyError(e)),
        }
    }

    fn flush(&mut self) -> Result<(), TtyError> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_io::{Read as _, ReadReady as _, Write as _};

    #[test]
    fn pty_round_trip_in_raw_mode() {
        let pty = nix::pty::openpty(None, None).expect("openpty");
        let name = nix::unistd::ttyname(pty.slave.as_fd()).expect("ttyname");
        let mut port = TtyPort::open(name.to_str().unwrap(), 115200).expect("open");
        let mut master = File::from(pty.master);
        assert!(!port.read_ready().unwrap());
        // Raw mode: bytes that a cooked terminal would eat (^C, ^D, CR) pass untouched.
        let bytes = [0x03u8, 0x04, 0x0d, 0xaa, 0x55, 0x00];
        master.write_all(&bytes).unwrap();
        let mut got = Vec::new();
        for _ in 0..1000 {
            let mut buf = [0u8; 16];
            let n = port.read(&mut buf).unwrap();
            got.extend_from_slice(&buf[..n]);
            if got.len() >= bytes.len() {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        assert_eq!(got, bytes);
        assert_eq!(port.write(&[1, 2, 3]).unwrap(), 3);
        let mut back = [0u8; 3];
        master.read_exact(&mut back).unwrap();
        assert_eq!(back, [1, 2, 3]);
        assert!(port.configure(1234).is_err());
    }

    #[test]
    fn set_baud_changes_the_speed_and_keeps_raw_mode() {
        use fsw_core::SensorPort as _;
        let pty = nix::pty::openpty(None, None).expect("openpty");
        let name = nix::unistd::ttyname(pty.slave.as_fd()).expect("ttyname");
        let mut port = TtyPort::open(name.to_str().unwrap(), 1200).expect("open");
        assert_eq!(port.speed(), Some(1200));
        port.set_baud(115_200);
        assert_eq!(port.speed(), Some(115_200));
        assert_eq!(port.baud_errors(), 0);
        // The pty master sees the slave's settings (what the e2e test's bridge relies on).
        let t = termios::tcgetattr(pty.master.as_fd()).unwrap();
        assert_eq!(speed_baud(termios::cfgetospeed(&t)), Some(115_200));
        // Still raw: ^C passes through.
        let mut master = File::from(pty.master);
        master.write_all(&[0x03]).unwrap();
        let mut got = [0u8; 1];
        let mut n = 0;
        for _ in 0..1000 {
            n = port.read(&mut got).unwrap();
            if n > 0 {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        assert_eq!((n, got[0]), (1, 0x03));
        port.set_baud(1234);
        assert_eq!(port.baud_errors(), 1);
        assert_eq!(port.speed(), Some(115_200));
    }

    #[test]
    fn missing_device_is_a_clear_error() {
        let err = TtyPort::open("/dev/does-not-exist-relnav", 115200)
            .err()
            .unwrap();
        assert!(
            err.contains("cannot open serial device /dev/does-not-exist-relnav"),
            "{err}"
        );
    }
}
