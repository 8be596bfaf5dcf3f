//! Byte-at-a-time frame parser that resynchronises after garbage.
//!
//! The parser buffers one candidate frame (at most [`MAX_FRAME`] bytes). When a candidate
//! fails (second sync byte wrong, unknown type, impossible length, oversize length, bad
//! CRC, a payload that does not decode) its first byte is discarded and the rest is replayed through the parser, so a
//! valid frame that starts anywhere inside a false candidate is still found: a valid
//! frame embedded in arbitrary garbage is always recovered. Work per input byte is
//! bounded (each byte is replayed at most [`MAX_FRAME`] times) and nothing allocates.
//!
//! Accounting invariant (tested): every input byte ends up in exactly one of: an accepted
//! frame, `bytes_skipped`, or the candidate currently buffered ([`Parser::buffered`]).

use crate::protocol::{
    LengthCheck, Message, CRC16, CRC_LEN, HEADER_LEN, MAX_FRAME, MAX_PAYLOAD, SYNC0, SYNC1,
};
use core::marker::PhantomData;

/// Why a candidate frame was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum FrameFault {
    /// The length byte exceeds [`MAX_PAYLOAD`].
    #[error("frame length byte {len} exceeds the largest payload of {MAX_PAYLOAD} bytes")]
    Oversize {
        /// The length byte.
        len: u8,
    },
    /// The type byte is not a frame type of this direction.
    #[error("frame type {frame_type:#04x} is not defined in this direction")]
    UnknownType {
        /// The type byte.
        frame_type: u8,
    },
    /// The length is impossible for the (known) type.
    #[error("frame type {frame_type:#04x} cannot have a {len}-byte payload")]
    BadLength {
        /// The type byte.
        frame_type: u8,
        /// The length byte.
        len: u8,
    },
    /// The CRC does not match.
    #[error(
        "frame type {frame_type:#04x}: CRC in the frame {found:#06x}, bytes give {computed:#06x}"
    )]
    BadCrc {
        /// The type byte.
        frame_type: u8,
        /// The CRC the frame carries.
        found: u16,
        /// The CRC of the frame's type, length and payload bytes.
        computed: u16,
    },
    /// CRC valid but the payload values are invalid (e.g. frequency id >= 40). The
    /// candidate is replayed like any other rejected one: a 16-bit CRC passes one false
    /// candidate in 65,536, and a false candidate (a frame cut short, then whatever
    /// followed it) must not swallow the real frames inside it.
    #[error("frame type {frame_type:#04x}: CRC valid but the payload does not decode")]
    BadPayload {
        /// The type byte.
        frame_type: u8,
    },
}

/// What the parser hands to its sink.
#[derive(Clone, Debug, PartialEq)]
pub enum Parsed<M> {
    /// A complete, CRC-checked, decoded frame.
    Frame(M),
    /// A rejected candidate (counted by the consumer).
    Fault(FrameFault),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Stage {
    Hunt,
    Sync1,
    Type,
    Len,
    /// Waiting for the rest of a frame of `total` bytes (header, payload, CRC).
    Body {
        total: usize,
    },
}

/// Resynchronising parser for frames of message type `M`.
#[derive(Clone, Debug)]
pub struct Parser<M> {
    buf: [u8; MAX_FRAME],
    n: u8,
    stage: Stage,
    bytes_skipped: u32,
    _m: PhantomData<M>,
}

impl<M: Message> Default for Parser<M> {
    fn default() -> Self {
        Self::new()
    }
}

enum Step<M> {
    More,
    Done(Parsed<M>),
    /// Reject the candidate: discard its first byte, replay the rest.
    Reject(Option<FrameFault>),
}

impl<M: Message> Parser<M> {
    /// An empty parser hunting for sync.
    pub const fn new() -> Self {
        Self {
            buf: [0; MAX_FRAME],
            n: 0,
            stage: Stage::Hunt,
            bytes_skipped: 0,
            _m: PhantomData,
        }
    }

    /// Bytes discarded so far (garbage, and the first byte of every rejected candidate).
    pub fn bytes_skipped(&self) -> u32 {
        self.bytes_skipped
    }

    /// Bytes of the candidate frame currently buffered.
    pub fn buffered(&self) -> usize {
        self.n as usize
    }

    /// Drops any partial candidate (its bytes count as skipped), e.g. after a baud change.
    pub fn reset(&mut self) {
        self.bytes_skipped = self.bytes_skipped.saturating_add(self.n as u32);
        self.n = 0;
        self.stage = Stage::Hunt;
    }

    /// Feeds bytes; every frame and fault found goes to `sink`, in stream order.
    pub fn feed<F: FnMut(Parsed<M>)>(&mut self, bytes: &[u8], mut sink: F) {
        for &b in bytes {
            self.feed_byte(b, &mut sink);
        }
    }

    /// Feeds one byte.
    #[inline]
    pub fn feed_byte<F: FnMut(Parsed<M>)>(&mut self, byte: u8, sink: &mut F) {
        // Fast path: no replay needed.
        match self.step(byte) {
            Step::More => {}
            Step::Done(p) => sink(p),
            Step::Reject(fault) => self.replay(fault, sink),
        }
    }

    #[cold]
    fn replay<F: FnMut(Parsed<M>)>(&mut self, fault: Option<FrameFault>, sink: &mut F) {
        // Pending bytes to re-scan. Their count never grows past MAX_FRAME: a nested
        // rejection replays bytes that were themselves taken from the pending ones.
        let mut pending = [0u8; MAX_FRAME];
        let mut start = 0usize;
        let mut end = 0usize;
        let mut fault = fault;
        loop {
            if let Some(f) = fault.take() {
                sink(Parsed::Fault(f));
            }
            // Discard the candidate's first byte; queue the rest ahead of what is pending.
            let cand = self.n as usize;
            self.bytes_skipped = self.bytes_skipped.saturating_add(1);
            let tail_len = cand.saturating_sub(1);
            let rest = end - start;
            let mut next = [0u8; MAX_FRAME];
            let total = (tail_len + rest).min(MAX_FRAME);
            for (i, slot) in next.iter_mut().take(total).enumerate() {
                *slot = if i < tail_len {
                    self.buf.get(1 + i).copied().unwrap_or(0)
                } else {
                    pending.get(start + i - tail_len).copied().unwrap_or(0)
                };
            }
            pending = next;
            start = 0;
            end = total;
            self.n = 0;
            self.stage = Stage::Hunt;
            // Re-scan until the next rejection (loop again) or the pending bytes run out.
            let mut rejected = false;
            while start < end {
                let b = pending.get(start).copied().unwrap_or(0);
                start += 1;
                match self.step(b) {
                    Step::More => {}
                    Step::Done(p) => sink(p),
                    Step::Reject(f) => {
                        fault = f;
                        rejected = true;
                        break;
                    }
                }
            }
            if !rejected {
                return;
            }
        }
    }

    #[inline]
    fn push(&mut self, byte: u8) {
        if let Some(slot) = self.buf.get_mut(self.n as usize) {
            *slot = byte;
            self.n += 1;
        }
    }

    #[inline]
    fn step(&mut self, byte: u8) -> Step<M> {
        match self.stage {
            Stage::Hunt => {
                if byte == SYNC0 {
                    self.n = 0;
                    self.push(byte);
                    self.stage = Stage::Sync1;
                } else {
                    self.bytes_skipped = self.bytes_skipped.saturating_add(1);
                }
                Step::More
            }
            Stage::Sync1 => {
                self.push(byte);
                if byte == SYNC1 {
                    self.stage = Stage::Type;
                    Step::More
                } else {
                    // A lone SYNC0 in garbage: not a fault, just skip it.
                    Step::Reject(None)
                }
            }
            Stage::Type => {
                self.push(byte);
                // Any length check tells unknown types apart from known ones.
                if M::check_length(byte, 0) == LengthCheck::UnknownType {
                    return Step::Reject(Some(FrameFault::UnknownType { frame_type: byte }));
                }
                self.stage = Stage::Len;
                Step::More
            }
            Stage::Len => {
                self.push(byte);
                let ft = self.buf[2];
                if byte as usize > MAX_PAYLOAD {
                    return Step::Reject(Some(FrameFault::Oversize { len: byte }));
                }
                if M::check_length(ft, byte as usize) != LengthCheck::Ok {
                    return Step::Reject(Some(FrameFault::BadLength {
                        frame_type: ft,
                        len: byte,
                    }));
                }
                self.stage = Stage::Body {
                    total: HEADER_LEN + usize::from(byte) + CRC_LEN,
                };
                Step::More
            }
            Stage::Body { total } => {
                self.push(byte);
                if usize::from(self.n) < total {
                    return Step::More;
                }
                self.finish()
            }
        }
    }

    fn finish(&mut self) -> Step<M> {
        // A complete candidate always holds a header and a CRC (the Len stage sized it);
        // `Reject(None)` below is only the answer to a buffer that somehow does not.
        let frame = self.buf.get(..usize::from(self.n)).unwrap_or_default();
        let Some((checked, &crc)) = frame.split_last_chunk::<CRC_LEN>() else {
            return Step::Reject(None);
        };
        let Some((&[_, _, ft, _], payload)) = checked.split_first_chunk::<HEADER_LEN>() else {
            return Step::Reject(None);
        };
        // The CRC covers type, length and payload: everything after the two sync bytes.
        let covered = checked.get(2..).unwrap_or_default();
        let found = u16::from_le_bytes(crc);
        let computed = CRC16.checksum(covered);
        if computed != found {
            return Step::Reject(Some(FrameFault::BadCrc {
                frame_type: ft,
                found,
                computed,
            }));
        }
        match M::decode(ft, payload) {
            Some(m) => {
                self.n = 0;
                self.stage = Stage::Hunt;
                Step::Done(Parsed::Frame(m))
            }
            None => Step::Reject(Some(FrameFault::BadPayload { frame_type: ft })),
        }
    }
}
