//! The host side of processor-in-the-loop: [`record`] a SIL run's app<->sensor exchange,
//! and [`replay_recording`] on the host build of `fsw-core` exactly as the flight image
//! (`fsw-app/mps2-an386`, binary `pil`) does on the target.

pub mod record;

use fsw_core::hal::{NoWatchdog, TelemetrySink};
use pil_replay::{BootFailure, FormatError, Recording, ReplayPort, Replayer};
use std::fmt;

/// Appends every packet (the SIL's and the image's telemetry are the packets back to back).
pub struct AppendSink<'a>(pub &'a mut Vec<u8>);

impl TelemetrySink for AppendSink<'_> {
    fn send(&mut self, packet: &[u8]) -> bool {
        self.0.extend_from_slice(packet);
        true
    }
}

/// Why a replay failed.
#[derive(Debug)]
pub enum ReplayError {
    /// The recording is malformed.
    Format(FormatError),
    /// Its configuration does not boot.
    Boot(BootFailure),
    /// The app read or wrote differently from the recorded run.
    Diverged {
        /// Sensor port.
        port: usize,
        /// Bytes that differed.
        bytes: u32,
    },
}

impl fmt::Display for ReplayError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Format(e) => write!(f, "{e}"),
            Self::Boot(e) => write!(f, "{e}"),
            Self::Diverged { port, bytes } => write!(
                f,
                "the replay diverged from the recording on sensor port {port}: {bytes} bytes read or written differently"
            ),
        }
    }
}

/// Runs the host build of the app on a recording: its ticks and its telemetry.
pub fn replay_recording(bytes: &[u8]) -> Result<(u32, Vec<u8>), ReplayError> {
    let rec = Recording::parse(bytes).map_err(ReplayError::Format)?;
    let cfg = rec.config().map_err(ReplayError::Format)?;
    let mut app = fsw_core::App::new(cfg, &[]).map_err(|e| ReplayError::Boot(BootFailure(e)))?;
    let mut ports = vec![ReplayPort::new(); usize::from(rec.ports)];
    let mut telemetry = Vec::new();
    let mut replayer = Replayer::new(rec);
    while let Some((_, clock)) = replayer.next_tick(&mut ports) {
        let sink = &mut AppendSink(&mut telemetry);
        pil_replay::replay_tick(&mut app, &clock, &mut ports, sink, &mut NoWatchdog);
    }
    if let Some((port, p)) = ports.iter().enumerate().find(|(_, p)| p.divergence() > 0) {
        return Err(ReplayError::Diverged {
            port,
            bytes: p.divergence(),
        });
    }
    Ok((rec.ticks, telemetry))
}
