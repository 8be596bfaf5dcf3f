//! The frame codec seam: the driver talks to the sensor only through [`FrameCodec`], so a
//! codec for the vendor's (proprietary) protocol can replace the project's own
//! [`NorthstarCodec`] without touching the state machine.

use crate::parser::{Parsed, Parser};
use crate::protocol::{encode_frame, Command, Response};

/// Bytes the driver reserves for one encoded command (the project's largest, SetBeacons
/// with five ids, is 12).
pub const TX_CAPACITY: usize = 16;

/// Host side of a sensor protocol: encodes commands, decodes a byte stream into responses.
pub trait FrameCodec {
    /// Encodes `cmd` into `out` (the driver passes [`TX_CAPACITY`] bytes), returning the
    /// frame length, or `None` if it does not fit.
    fn encode_command(&self, cmd: &Command, out: &mut [u8]) -> Option<usize>;

    /// Decodes received bytes; frames and faults go to `sink` in stream order.
    fn decode<F: FnMut(Parsed<Response>)>(&mut self, bytes: &[u8], sink: F);

    /// Total bytes discarded while hunting for frames.
    fn bytes_skipped(&self) -> u32;

    /// Drops any partial frame (after a baud change the half-received bytes are garbage).
    fn reset(&mut self);
}

/// The project's protocol (`docs/northstar-protocol.md`).
#[derive(Clone, Debug, Default)]
pub struct NorthstarCodec {
    parser: Parser<Response>,
}

impl NorthstarCodec {
    /// A codec hunting for sync.
    pub const fn new() -> Self {
        Self {
            parser: Parser::new(),
        }
    }
}

impl FrameCodec for NorthstarCodec {
    fn encode_command(&self, cmd: &Command, out: &mut [u8]) -> Option<usize> {
        encode_frame(cmd, out)
    }

    fn decode<F: FnMut(Parsed<Response>)>(&mut self, bytes: &[u8], sink: F) {
        self.parser.feed(bytes, sink);
    }

    fn bytes_skipped(&self) -> u32 {
        self.parser.bytes_skipped()
    }

    fn reset(&mut self) {
        self.parser.reset();
    }
}
