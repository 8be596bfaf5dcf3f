//! The emulated firmware's command handling: parse the host's frames, obey each command of
//! Table XI (or nack it) and queue the answers.

use crate::*;
use nav_types::FrequencyId;
use northstar_driver::config::{SAMPLES_MAX, SAMPLES_MIN, SUPPORTED_BAUDS};
use northstar_driver::protocol::{
    encode_frame, Command, Message, NackReason, Response, Sensitivity, MAX_FRAME, MIN_BEACONS,
};
use northstar_driver::Parsed;

impl Emulator {
    pub(crate) fn queue<M: Message>(&mut self, msg: &M, ready_us: u64, is_report: bool) {
        let mut buf = [0u8; MAX_FRAME];
        if let Some(n) = encode_frame(msg, &mut buf) {
            self.tx.push_back(TxFrame {
                bytes: buf[..n].to_vec(),
                baud: self.settings.baud,
                is_report,
                ready_us,
            });
        }
    }

    pub(crate) fn read_commands(&mut self, now_us: u64) {
        self.port.set_baud(self.settings.baud);
        let bytes = self.port.drain();
        let mut cmds = Vec::new();
        self.parser.feed(&bytes, |p| cmds.push(p));
        for p in cmds {
            match p {
                Parsed::Frame(c) => self.obey(c, now_us),
                Parsed::Fault(northstar_driver::FrameFault::BadPayload { frame_type }) => {
                    self.nack(frame_type, NackReason::Malformed, now_us)
                }
                Parsed::Fault(_) => {}
            }
        }
    }

    pub(crate) fn ack(&mut self, command: u8, now_us: u64) {
        self.queue(&Response::Ack { command }, now_us, false);
    }

    pub(crate) fn nack(&mut self, command: u8, reason: NackReason, now_us: u64) {
        self.stats.nacks += 1;
        self.queue(&Response::Nack { command, reason }, now_us, false);
    }

    pub(crate) fn obey(&mut self, c: Command, now_us: u64) {
        self.stats.commands += 1;
        let t = c.frame_type();
        match c {
            Command::SetSensitivity(m) => {
                self.settings.sensitivity = m;
                if let Sensitivity::Fixed(l) = m {
                    self.settings.level = l;
                }
                self.ack(t, now_us);
            }
            Command::SetSamples(n) if (SAMPLES_MIN..=SAMPLES_MAX).contains(&n) => {
                self.settings.samples = n;
                self.ack(t, now_us);
            }
            Command::SetBaud(b) if SUPPORTED_BAUDS.contains(&b) => {
                // Ack at the old rate, then switch (frames queued later use the new one).
                self.ack(t, now_us);
                self.settings.baud = b;
            }
            Command::SetIntensityScale(d) if d >= 1 => {
                self.settings.intensity_scale = d;
                self.ack(t, now_us);
            }
            Command::SetAutocalibration(on) => {
                self.settings.autocalibration = on;
                self.ack(t, now_us);
            }
            Command::SetBeacons(ids) => {
                let parsed: Option<Vec<FrequencyId>> =
                    ids.iter().map(|&i| FrequencyId::new(i)).collect();
                let ok = parsed.filter(|p| {
                    p.len() >= MIN_BEACONS && p.iter().enumerate().all(|(i, f)| !p[..i].contains(f))
                });
                match ok {
                    Some(p) => {
                        self.settings.beacons = p;
                        self.ack(t, now_us);
                    }
                    None => self.nack(t, NackReason::OutOfRange, now_us),
                }
            }
            Command::SetContinuous(on) => {
                self.settings.continuous = on;
                if on && self.next_cycle_end_us.is_none() {
                    self.next_cycle_end_us = Some(now_us + self.cycle_us());
                }
                self.ack(t, now_us);
            }
            Command::Query => {
                if self.next_cycle_end_us.is_none() {
                    self.next_cycle_end_us = Some(now_us + self.cycle_us());
                }
                self.query_pending = true;
            }
            Command::GetFirmware => {
                let revision = self.cfg.firmware_revision;
                self.queue(&Response::Firmware { revision }, now_us, false);
            }
            Command::Reset => {
                self.ack(t, now_us);
                // Let the ack out, then restart as from power-on.
                self.transmit(now_us + 100_000);
                self.power_off(now_us, 0);
            }
            _ => self.nack(t, NackReason::OutOfRange, now_us),
        }
    }
}
