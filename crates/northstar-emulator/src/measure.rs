//! Measurement reports: the detailed forward model, the power-cycle shift, the eq 5.6-5.8
//! noise, saturation and quantisation (steps 1-5 of the crate docs), and their timing on the
//! wire.

use crate::config::*;
use crate::*;
use embedded_io::Write as _;
use nav_types::SensitivityLevel;
use northstar_driver::config::INTENSITY_SCALE_CALIBRATED;
use northstar_driver::protocol::{RawBeacon, RawReport, Response, Sensitivity};
use northstar_driver::timing;
use northstar_model::noise;
use northstar_model::{forward_m_with_normals, LedEmitter, RawXyi};
use rand::RngExt;
use rand_chacha::ChaCha20Rng;
use rand_distr::StandardNormal;

/// A standard normal draw (rand_distr's ziggurat; deterministic for a seeded generator).
pub(crate) fn normal(rng: &mut ChaCha20Rng) -> f64 {
    rng.sample(StandardNormal)
}

pub(crate) fn quantise_i16(v: f64) -> i16 {
    if v.is_nan() {
        0
    } else {
        v.round().clamp(i16::MIN as f64, i16::MAX as f64) as i16
    }
}

pub(crate) fn quantise_u16(v: f64) -> u16 {
    if v.is_nan() {
        0
    } else {
        v.round().clamp(0.0, u16::MAX as f64) as u16
    }
}

/// Saturation of section V.A.3 at `sat`: intensity clips, X and Y shrink by the same
/// ratio. Returns the reading and whether it clipped.
pub fn saturate(raw: RawXyi, sat: f64) -> (RawXyi, bool) {
    if raw.i > sat && raw.i > 0.0 {
        let k = sat / raw.i;
        (
            RawXyi {
                x: raw.x * k,
                y: raw.y * k,
                i: sat,
            },
            true,
        )
    } else {
        (raw, false)
    }
}

/// Auto-mode level choice after a cycle whose brightest beacon read `max_i_raw` at
/// `level`: one level less sensitive at 90 % of the level's saturation, one more
/// sensitive when the brightest would read under half of that level's saturation
/// (Table XV scale factors convert between levels; the gap is the hysteresis).
pub fn auto_level(level: SensitivityLevel, max_i_raw: f64) -> SensitivityLevel {
    if max_i_raw >= 0.9 * noise::saturation_intensity_raw(level) {
        if let Some(l) = level.less_sensitive() {
            return l;
        }
    }
    if let Some(m) = level.more_sensitive() {
        let predicted =
            max_i_raw * noise::intensity_scale_factor(level) / noise::intensity_scale_factor(m);
        if predicted < 0.5 * noise::saturation_intensity_raw(m) {
            return m;
        }
    }
    level
}

impl Emulator {
    pub(crate) fn cycle_us(&self) -> u64 {
        timing::cycle_period_us(self.settings.beacons.len(), self.settings.samples)
    }

    pub(crate) fn run_cycles(&mut self, now_us: u64, beacons: &[BeaconInView]) {
        let mut guard = 0;
        while let Some(end) = self.next_cycle_end_us {
            if end > now_us || guard > 64 {
                break;
            }
            guard += 1;
            let report = self.measure(end, beacons);
            self.stats.cycles += 1;
            self.seq = self.seq.wrapping_add(1);
            self.deliver(report, end);
            self.query_pending = false;
            self.next_cycle_end_us = if self.settings.continuous {
                Some(end + self.cycle_us())
            } else {
                None
            };
        }
    }

    pub(crate) fn deliver(&mut self, report: RawReport, at_us: u64) {
        if self.lose_reports > 0 {
            self.lose_reports -= 1;
            self.stats.dropped_fault += 1;
            return;
        }
        let busy = self.tx.iter().any(|f| f.is_report)
            || self.wire.as_ref().is_some_and(|w| {
                w.frame.is_report
                    && w.start_us + timing::wire_time_us(w.frame.bytes.len(), w.frame.baud) > at_us
            });
        if busy {
            self.stats.dropped_line_busy += 1;
            return;
        }
        self.queue(&Response::Report(report), at_us, true);
        if self.truncate.0 > 0 {
            self.truncate.0 -= 1;
            let keep = self.truncate.1 as usize;
            if let Some(f) = self.tx.back_mut() {
                f.bytes.truncate(keep);
            }
            self.stats.frames_truncated += 1;
        }
        self.stats.reports_sent += 1;
    }

    pub(crate) fn measure(&mut self, at_us: u64, beacons: &[BeaconInView]) -> RawReport {
        let level = self.settings.level;
        let stuck = at_us < self.stuck_until_us;
        if let (true, Some(last)) = (stuck, self.last_beacons.clone()) {
            return RawReport {
                seq: self.seq,
                beacons: last,
            };
        }
        let table = *self.cfg.calibration.table(level);
        // index() is 0..=3 by construction (as in `UnitCalibration::table`).
        let normals = self.normals[level.index()];
        let gain = if at_us < self.bright.1 {
            self.bright.0
        } else {
            1.0
        };
        let (scale, rho) = match self.cfg.division {
            Division::TimeDivision => (self.cfg.noise_scale, 0.0),
            Division::FrequencyDivision {
                inflation,
                correlation,
            } => (self.cfg.noise_scale * inflation, correlation),
        };
        let common = [
            normal(&mut self.noise_rng),
            normal(&mut self.noise_rng),
            normal(&mut self.noise_rng),
        ];
        let sat = noise::saturation_intensity_raw(level);
        let divider_ratio =
            INTENSITY_SCALE_CALIBRATED as f64 / self.settings.intensity_scale as f64;
        let mut out = heapless::Vec::new();
        let mut max_i = 0.0f64;
        for &f in &self.settings.beacons.clone() {
            let own = [
                normal(&mut self.noise_rng),
                normal(&mut self.noise_rng),
                normal(&mut self.noise_rng),
            ];
            let mut beacon = RawBeacon {
                frequency: f,
                level,
                x_raw: 0,
                y_raw: 0,
                intensity_raw: 0,
            };
            let seen = beacons.iter().find(|b| b.frequency == f).and_then(|b| {
                let led = LedEmitter {
                    power: b.led.power * gain,
                    axis_n: b.led.axis_n,
                };
                forward_m_with_normals(&table, &normals, &b.position_n_m, &led).ok()
            });
            if let Some(mean) = seen.filter(|m| m.i > 0.0) {
                let mean = RawXyi {
                    x: mean.x + self.bias.x_raw,
                    y: mean.y + self.bias.y_raw,
                    i: mean.i * self.bias.intensity_factor,
                };
                let n = [0, 1, 2].map(|k| (1.0 - rho).sqrt() * own[k] + rho.sqrt() * common[k]);
                let noisy = noise::sample_xyi(level, &mean, scale, n);
                let (r, clipped) = saturate(noisy, sat);
                if clipped {
                    self.stats.saturated_readings += 1;
                }
                max_i = max_i.max(r.i);
                beacon.x_raw = quantise_i16(r.x);
                beacon.y_raw = quantise_i16(r.y);
                beacon.intensity_raw = quantise_u16(r.i.max(0.0) * divider_ratio);
            }
            let _ = out.push(beacon);
        }
        if self.settings.sensitivity == Sensitivity::Auto {
            let next = auto_level(level, max_i);
            if next != level {
                self.stats.auto_level_switches += 1;
                self.settings.level = next;
            }
        }
        self.last_beacons = Some(out.clone());
        RawReport {
            seq: self.seq,
            beacons: out,
        }
    }

    pub(crate) fn transmit(&mut self, now_us: u64) {
        loop {
            if self.wire.is_none() {
                let Some(f) = self.tx.pop_front() else { break };
                let start_us = f.ready_us.max(self.line_free_us);
                self.wire = Some(OnWire {
                    frame: f,
                    start_us,
                    sent: 0,
                });
            }
            let Some(w) = self.wire.as_mut() else { break };
            let due = if now_us < w.start_us {
                0
            } else {
                (((now_us - w.start_us) * w.frame.baud as u64)
                    / (timing::BITS_PER_BYTE * 1_000_000)) as usize
            };
            let due = due.min(w.frame.bytes.len());
            if due > w.sent {
                let mut chunk = w.frame.bytes[w.sent..due].to_vec();
                for b in chunk.iter_mut() {
                    if self.corrupt_bytes > 0 {
                        self.corrupt_bytes -= 1;
                        self.stats.bytes_corrupted += 1;
                        *b ^= 1 << self.fault_rng.random_range(0..8u32);
                    }
                }
                self.port.set_baud(w.frame.baud);
                let _ = self.port.write_all(&chunk);
                w.sent = due;
            }
            if w.sent < w.frame.bytes.len() {
                break;
            }
            self.line_free_us =
                w.start_us + timing::wire_time_us(w.frame.bytes.len(), w.frame.baud);
            self.wire = None;
        }
        self.port.set_baud(self.settings.baud);
    }
}
