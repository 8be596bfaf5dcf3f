//! The commanding component: the telecommand counters, the calibration upload (begin,
//! chunks, commit; crate `telemetry`'s state machine) and the calibration dump.
//!
//! Which component owns which telecommand is in `docs/architecture.md`; the app's
//! dispatch hands each decoded telecommand to its owner and acks or nacks it here.

use crate::downlink::Downlink;
use crate::hal::TelemetrySink;
use crate::sensors::SensorManager;
use telemetry::{CalibrationUpload, CommandAck, NackReason, TmMessage};

/// Largest calibration table the upload accepts, bytes.
pub const MAX_TABLE_LEN: usize = northstar_model::table_file::MAX_FILE_LEN;

/// Telecommand counters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CommandCounters {
    /// Telecommands accepted.
    pub accepted: u32,
    /// Telecommands rejected by the app.
    pub rejected: u32,
    /// Telecommands the link rejected before the app saw them (the source's own count).
    pub link_rejected: u32,
    /// Calibration tables applied (one per sensor that took one).
    pub tables_applied: u32,
}

/// Where the calibration dump in progress stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct DumpCursor {
    sensor: u8,
    chunk: u16,
}

/// The commanding component.
pub struct Commanding {
    upload: CalibrationUpload<MAX_TABLE_LEN>,
    dump: Option<DumpCursor>,
    counters: CommandCounters,
}

impl Default for Commanding {
    fn default() -> Self {
        Self::new()
    }
}

impl Commanding {
    /// No upload, no dump, nothing counted.
    pub fn new() -> Self {
        Self {
            upload: CalibrationUpload::new(),
            dump: None,
            counters: CommandCounters::default(),
        }
    }

    /// The counters.
    pub fn counters(&self) -> CommandCounters {
        self.counters
    }

    /// Takes the link's own rejection count.
    pub fn set_link_rejected(&mut self, count: u32) {
        self.counters.link_rejected = count;
    }

    /// Counts an ack and sends it.
    pub fn send_ack(
        &mut self,
        ack: &CommandAck,
        now: u64,
        downlink: &mut Downlink,
        sink: &mut dyn TelemetrySink,
    ) {
        let c = &mut self.counters;
        if ack.status == 0 {
            c.accepted = c.accepted.saturating_add(1);
        } else {
            c.rejected = c.rejected.saturating_add(1);
        }
        downlink.send(&TmMessage::CommandAck(*ack), now, sink);
    }

    /// `CalUploadBegin`, `CalUploadChunk`, `CalUploadAbort`.
    pub fn upload(&mut self) -> &mut CalibrationUpload<MAX_TABLE_LEN> {
        &mut self.upload
    }

    /// `CalUploadCommit`: the uploaded table, checked whole (every chunk, whole-table CRC).
    pub fn commit_upload(&mut self) -> Result<&[u8], NackReason> {
        self.upload.commit().map_err(NackReason::from)
    }

    /// Counts tables applied.
    pub fn count_tables(&mut self, applied: u32) {
        let c = &mut self.counters;
        c.tables_applied = c.tables_applied.saturating_add(applied);
    }

    /// `RequestCalDump`: refused while a dump is under way.
    pub fn request_dump(&mut self) -> Result<(), NackReason> {
        if self.dump.is_some() {
            return Err(NackReason::BadState);
        }
        self.dump = Some(DumpCursor {
            sensor: 0,
            chunk: 0,
        });
        Ok(())
    }

    /// Sends one chunk of the calibration dump in progress (sensor by sensor).
    pub fn dump_step(
        &mut self,
        now: u64,
        sensors: &SensorManager,
        downlink: &mut Downlink,
        sink: &mut dyn TelemetrySink,
    ) {
        let Some(at) = self.dump else {
            return;
        };
        self.dump = None;
        let Some(file) = sensors.table_file(usize::from(at.sensor)) else {
            return;
        };
        let mut bytes = [0u8; MAX_TABLE_LEN];
        let Ok(len) = northstar_model::table_file::encode(&file, &mut bytes) else {
            return;
        };
        let table = bytes.get(..len).unwrap_or(&[]);
        let mut chunks = telemetry::calibration::dump_chunks(table, at.sensor, now);
        let count = u16::try_from(len.div_ceil(telemetry::CAL_CHUNK_LEN)).unwrap_or(u16::MAX);
        if let Some(msg) = chunks.nth(usize::from(at.chunk)) {
            downlink.send(&TmMessage::CalibrationDump(msg), now, sink);
        }
        self.dump = if at.chunk + 1 < count {
            Some(DumpCursor {
                chunk: at.chunk + 1,
                ..at
            })
        } else if usize::from(at.sensor) + 1 < sensors.len() {
            Some(DumpCursor {
                sensor: at.sensor + 1,
                chunk: 0,
            })
        } else {
            None
        };
    }
}
