//! Telemetry and telecommand links of the host binary: UDP on loopback, or a file.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::net::{SocketAddr, UdpSocket};

/// Parses `udp://HOST:PORT` into a socket address.
pub fn parse_udp_url(url: &str) -> Option<SocketAddr> {
    url.strip_prefix("udp://")?.parse().ok()
}

/// Where the host sends telemetry: one UDP datagram per packet, or a byte file.
pub enum TelemetryOut {
    /// UDP datagrams to a ground address.
    Udp {
        /// The socket, bound to an ephemeral local port.
        socket: UdpSocket,
        /// Destination.
        to: SocketAddr,
    },
    /// Packets appended back to back to a file.
    File(BufWriter<File>),
}

impl TelemetryOut {
    /// Opens `udp://HOST:PORT` or a file path.
    pub fn open(target: &str) -> Result<Self, String> {
        if target.starts_with("udp://") {
            let to = parse_udp_url(target)
                .filter(|a| a.port() != 0 && !a.ip().is_unspecified())
                .ok_or_else(|| {
                    format!("bad telemetry address '{target}' (want udp://IP:PORT, port not 0)")
                })?;
            let bind: SocketAddr = if to.is_ipv4() {
                "0.0.0.0:0".parse().expect("literal address")
            } else {
                "[::]:0".parse().expect("literal address")
            };
            let socket =
                UdpSocket::bind(bind).map_err(|e| format!("cannot bind UDP socket: {e}"))?;
            socket
                .connect(to)
                .map_err(|e| format!("telemetry address {to} unreachable: {e}"))?;
            Ok(Self::Udp { socket, to })
        } else {
            let file = File::create(target)
                .map_err(|e| format!("cannot create telemetry file {target}: {e}"))?;
            Ok(Self::File(BufWriter::new(file)))
        }
    }

    /// Flushes buffered output (files).
    pub fn flush(&mut self) -> Result<(), String> {
        match self {
            Self::Udp { .. } => Ok(()),
            Self::File(f) => f.flush().map_err(|e| format!("telemetry file: {e}")),
        }
    }
}

impl fsw_core::hal::TelemetrySink for TelemetryOut {
    fn send(&mut self, packet: &[u8]) -> bool {
        match self {
            Self::Udp { socket, to } => socket.send_to(packet, *to).is_ok(),
            Self::File(f) => f.write_all(packet).is_ok(),
        }
    }
}

/// Telecommands received on a UDP port, accepted only from one source address.
pub struct UdpCommands {
    socket: UdpSocket,
    allowed_source: std::net::IpAddr,
    /// Datagrams from any other source, counted and dropped.
    pub rejected_source: u64,
}

impl UdpCommands {
    /// Binds `udp://HOST:PORT`; only datagrams from `allowed_source` get through.
    pub fn bind(url: &str, allowed_source: std::net::IpAddr) -> Result<Self, String> {
        let addr = parse_udp_url(url)
            .ok_or_else(|| format!("bad command address '{url}' (want udp://HOST:PORT)"))?;
        let socket = UdpSocket::bind(addr).map_err(|e| format!("cannot bind {addr}: {e}"))?;
        socket
            .set_nonblocking(true)
            .map_err(|e| format!("cannot make {addr} non-blocking: {e}"))?;
        Ok(Self {
            socket,
            allowed_source: allowed_source.to_canonical(),
            rejected_source: 0,
        })
    }

    /// The bound address (useful with port 0).
    pub fn local_addr(&self) -> Option<SocketAddr> {
        self.socket.local_addr().ok()
    }
}

impl fsw_core::hal::TelecommandSource for UdpCommands {
    fn rejected_count(&self) -> u32 {
        u32::try_from(self.rejected_source).unwrap_or(u32::MAX)
    }

    fn poll(&mut self, buf: &mut [u8]) -> Option<usize> {
        loop {
            match self.socket.recv_from(buf) {
                // An IPv6 socket reports IPv4 peers as mapped addresses.
                Ok((n, from)) if from.ip().to_canonical() == self.allowed_source => return Some(n),
                Ok((_, from)) => {
                    if self.rejected_source == 0 {
                        eprintln!(
                            "fsw-app: telecommand datagram from {from} dropped (only {} may command; further ones are counted)",
                            self.allowed_source
                        );
                    }
                    self.rejected_source += 1;
                }
                Err(_) => return None,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fsw_core::hal::{TelecommandSource, TelemetrySink};

    #[test]
    fn udp_url_parsing() {
        assert_eq!(
            parse_udp_url("udp://127.0.0.1:5000"),
            Some("127.0.0.1:5000".parse().unwrap())
        );
        assert_eq!(parse_udp_url("tcp://127.0.0.1:5000"), None);
        assert_eq!(parse_udp_url("udp://localhost"), None);
        assert!(TelemetryOut::open("udp://nonsense").is_err());
        assert!(TelemetryOut::open("udp://127.0.0.1:0").is_err());
        assert!(TelemetryOut::open("udp://0.0.0.0:5000").is_err());
        let err = TelemetryOut::open("/nonexistent-dir-relnav/tm.bin")
            .err()
            .unwrap();
        assert!(err.contains("cannot create telemetry file"), "{err}");
    }

    #[test]
    fn commands_from_other_sources_are_counted_and_dropped() {
        let loopback: std::net::IpAddr = "127.0.0.1".parse().unwrap();
        let other: std::net::IpAddr = "127.0.0.2".parse().unwrap();
        let mut cmds = UdpCommands::bind("udp://127.0.0.1:0", other).unwrap();
        let to = cmds.local_addr().unwrap();
        let sender = UdpSocket::bind((loopback, 0)).unwrap();
        sender.send_to(&[1, 2, 3], to).unwrap();
        let mut buf = [0u8; 64];
        let mut got = None;
        for _ in 0..200 {
            got = cmds.poll(&mut buf);
            if cmds.rejected_source > 0 {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        assert_eq!(got, None);
        assert_eq!(cmds.rejected_source, 1);

        let mut allowed = UdpCommands::bind("udp://127.0.0.1:0", loopback).unwrap();
        let to = allowed.local_addr().unwrap();
        sender.send_to(&[9, 8, 7], to).unwrap();
        let mut n = None;
        for _ in 0..200 {
            n = allowed.poll(&mut buf);
            if n.is_some() {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        assert_eq!(n, Some(3));
        assert_eq!(&buf[..3], &[9, 8, 7]);

        let mut out = TelemetryOut::open(&format!("udp://{to}")).unwrap();
        assert!(out.send(&[5, 5]));
    }
}
