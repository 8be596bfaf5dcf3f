//! The decoding core: turns a byte stream (file, pipe or datagrams) into verified packets,
//! counts what was lost, and tracks sequence gaps.
//!
//! Every packet whose bytes are intact is recovered: the scanner ([`telemetry::scan`])
//! re-synchronises one byte at a time after anything that fails its header checks or CRC.
//! Nothing is invented: a packet is reported only when its header is one the flight side
//! sends and its CRC matches. Gaps come from the CCSDS 14-bit sequence count of each APID, or
//! from MAVLink's 8-bit sequence of each (system, component) link.

use std::collections::BTreeMap;
use std::fmt;

use telemetry::ccsds::{
    PacketType, PrimaryHeader, CRC_LEN, PRIMARY_HEADER_LEN, SEQ_COUNT_MASK, TM_OVERHEAD,
};
use telemetry::mavlink::{HEADER_LEN, MAX_FRAME_LEN};
use telemetry::{
    def_by_apid, def_by_msg_id, CommandAck, Cuc, Event, Framing, Message, MessageDef, TcError,
    Telecommand, TmMessage,
};

/// The counter a sequence number belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum SeqKey {
    /// CCSDS: one 14-bit counter per APID.
    Apid(u16),
    /// MAVLink: one 8-bit counter per sending system and component.
    Link(u8, u8),
}

impl fmt::Display for SeqKey {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        match self {
            SeqKey::Apid(a) => write!(f, "APID 0x{a:03X}"),
            SeqKey::Link(s, c) => write!(f, "link {s}/{c}"),
        }
    }
}

/// One break in a sequence.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Gap {
    /// Which counter.
    pub key: SeqKey,
    /// Stream offset of the packet after the gap.
    pub offset: u64,
    /// Count that was expected.
    pub expected: u16,
    /// Count that arrived.
    pub got: u16,
    /// Packets missing (modulo the counter's range).
    pub missing: u32,
}

/// What a decode run saw.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Summary {
    /// Bytes read.
    pub bytes: u64,
    /// Bytes that belonged to no verified packet.
    pub bytes_skipped: u64,
    /// Packet candidates whose header looked right but whose CRC failed.
    pub bad_crc: u64,
    /// Verified telemetry packets per APID.
    pub packets: BTreeMap<u16, u64>,
    /// Verified telecommand packets, and of those the ones `decode_tc` rejects.
    pub telecommands: u64,
    /// Telecommands that fail argument checks.
    pub telecommands_rejected: u64,
    /// Every gap still open (packets later found out of order close theirs), in stream
    /// order.
    pub gaps: Vec<Gap>,
    /// Packets whose sequence count was seen already (a repeated packet).
    pub duplicates: u64,
    /// Packets that arrived after a later one of their counter (out of order, not lost).
    pub reordered: u64,
    /// Counter restarts (a new run in a concatenated file, a reboot): the count jumped back
    /// beyond the reordering window or the packet time went back.
    pub resets: Vec<Reset>,
    /// What the telemetry said: events, mode changes, telecommand verdicts.
    pub activity: Activity,
}

/// A counter restart.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Reset {
    /// Which counter.
    pub key: SeqKey,
    /// Stream offset of the first packet after the restart.
    pub offset: u64,
    /// Count before.
    pub from: u16,
    /// Count after.
    pub to: u16,
}

/// A mode change reported by an event.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModeChange {
    /// Event time, s.
    pub time_s: f64,
    /// Mode code before.
    pub from: u8,
    /// Mode code after.
    pub to: u8,
}

/// Events, mode changes and telecommand verdicts seen in the telemetry.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Activity {
    /// Events by `Event::code`.
    pub events: BTreeMap<u16, u64>,
    /// Mode changes in stream order.
    pub mode_changes: Vec<ModeChange>,
    /// `CommandAck`s that accepted.
    pub acks: u64,
    /// `CommandAck`s that rejected, by (command code, reason code).
    pub nacks: BTreeMap<(u8, u8), u64>,
}

impl Activity {
    fn note(&mut self, m: &TmMessage, time_s: f64) {
        match m {
            TmMessage::Event(e) => {
                *self.events.entry(e.code).or_insert(0) += 1;
                if let Some((from, to)) = crate::names::mode_change(e.code, e.arg[1]) {
                    self.mode_changes.push(ModeChange { time_s, from, to });
                }
            }
            TmMessage::CommandAck(a) if a.status == 0 => self.acks += 1,
            TmMessage::CommandAck(a) => *self.nacks.entry((a.command, a.reason)).or_insert(0) += 1,
            _ => {}
        }
    }
}

impl fmt::Display for Activity {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        use crate::names::{event_name, nack_reason_name};
        let or_code = |n: Option<String>, c: u32| n.unwrap_or(format!("code 0x{c:04X}"));
        if !self.events.is_empty() {
            let list: Vec<String> = self
                .events
                .iter()
                .map(|(c, n)| format!("{} {n}", or_code(event_name(*c), u32::from(*c))))
                .collect();
            let total: u64 = self.events.values().sum();
            writeln!(f, "  events: {total}: {}", list.join(", "))?;
        }
        if !self.mode_changes.is_empty() {
            const SHOWN: usize = 12;
            let mode = |c: u8| {
                telemetry::codes::Mode::from_code(c)
                    .map_or(format!("mode {c}"), |m| m.name().into())
            };
            let list: Vec<String> = self
                .mode_changes
                .iter()
                .take(SHOWN)
                .map(|m| format!("{}->{} at {:.1} s", mode(m.from), mode(m.to), m.time_s))
                .collect();
            let more = self.mode_changes.len().saturating_sub(SHOWN);
            let more = if more > 0 {
                format!(" and {more} more")
            } else {
                String::new()
            };
            writeln!(
                f,
                "  mode changes: {}: {}{more}",
                self.mode_changes.len(),
                list.join(", ")
            )?;
        }
        if self.acks > 0 || !self.nacks.is_empty() {
            let rejected: u64 = self.nacks.values().sum();
            write!(
                f,
                "  telecommand acks: {} accepted, {rejected} rejected",
                self.acks
            )?;
            let list: Vec<String> = self
                .nacks
                .iter()
                .map(|((c, r), n)| {
                    let cmd = telemetry::tc::command_def(*c)
                        .map_or(format!("code 0x{c:02X}"), |d| d.name.into());
                    format!("{cmd} {} {n}", or_code(nack_reason_name(*r), u32::from(*r)))
                })
                .collect();
            if list.is_empty() {
                writeln!(f)?;
            } else {
                writeln!(f, ": {}", list.join(", "))?;
            }
        }
        Ok(())
    }
}

impl Summary {
    /// Total verified packets.
    pub fn total_packets(&self) -> u64 {
        self.packets.values().sum::<u64>() + self.telecommands
    }

    /// Total packets missing according to the sequence counters.
    pub fn total_missing(&self) -> u64 {
        self.gaps.iter().map(|g| u64::from(g.missing)).sum()
    }

    /// True when the stream held no packet at all.
    pub fn is_empty(&self) -> bool {
        self.total_packets() == 0
    }
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        writeln!(
            f,
            "summary: {} bytes, {} packets",
            self.bytes,
            self.total_packets()
        )?;
        for (apid, n) in &self.packets {
            let name = def_by_apid(*apid).map_or("?", |d| d.name);
            let missing: u64 = self
                .gaps
                .iter()
                .filter(|g| g.key == SeqKey::Apid(*apid))
                .map(|g| u64::from(g.missing))
                .sum();
            writeln!(
                f,
                "  APID 0x{apid:03X} {name:<20} {n:>8} packets, {missing} missing"
            )?;
        }
        if self.telecommands > 0 {
            writeln!(
                f,
                "  telecommands {:>21} packets, {} rejected",
                self.telecommands, self.telecommands_rejected
            )?;
        }
        writeln!(f, "  bad CRC: {}", self.bad_crc)?;
        writeln!(f, "  bytes skipped: {}", self.bytes_skipped)?;
        writeln!(
            f,
            "  gaps: {} ({} packets missing)",
            self.gaps.len(),
            self.total_missing()
        )?;
        for g in &self.gaps {
            writeln!(
                f,
                "    {} at byte {}: expected {}, got {} ({} missing)",
                g.key, g.offset, g.expected, g.got, g.missing
            )?;
        }
        writeln!(
            f,
            "  duplicates: {}; out of order: {}; counter resets: {}",
            self.duplicates,
            self.reordered,
            self.resets.len()
        )?;
        for r in &self.resets {
            writeln!(
                f,
                "    {} at byte {}: restarted from {} at {}",
                r.key, r.offset, r.from, r.to
            )?;
        }
        write!(f, "{}", self.activity)
    }
}

/// A verified item of the stream.
#[derive(Clone, Copy, Debug)]
pub enum Item<'a> {
    /// Telemetry.
    Tm {
        /// Catalog entry.
        def: &'static MessageDef,
        /// Sequence count (CCSDS 14-bit, MAVLink 8-bit).
        seq: u16,
        /// Packet time: the CUC of a CCSDS packet, the message's `time_us` for MAVLink.
        time_s: f64,
        /// The message; `None` from a [`Decoder::payloads_only`] decoder, except for the
        /// messages the summary reads (events and telecommand acknowledgements).
        message: Option<TmMessage>,
        /// The full-length payload bytes (MAVLink truncation undone).
        payload: &'a [u8],
    },
    /// A telecommand (CCSDS only).
    Tc {
        /// APID.
        apid: u16,
        /// Sequence count.
        seq: u16,
        /// Command code.
        code: u8,
        /// What the flight side would make of it.
        result: Result<Telecommand, TcError>,
        /// The argument bytes.
        args: &'a [u8],
    },
}

/// A verified packet and where it started in the stream.
#[derive(Clone, Copy, Debug)]
pub struct Decoded<'a> {
    /// Stream offset of the first byte.
    pub offset: u64,
    /// The packet.
    pub item: Item<'a>,
}

/// Incremental decoder over a byte stream.
#[derive(Debug)]
pub struct Decoder {
    framing: Framing,
    tc_apid: Option<u16>,
    pending: Vec<u8>,
    offset: u64,
    counters: BTreeMap<SeqKey, Counter>,
    /// Whether every CCSDS payload is decoded into its [`TmMessage`].
    messages: bool,
    /// What has been seen so far.
    pub summary: Summary,
}

impl Decoder {
    /// A decoder for `framing`; `tc_apid` also decodes telecommands to that APID.
    pub fn new(framing: Framing, tc_apid: Option<u16>) -> Self {
        Self {
            framing,
            tc_apid,
            pending: Vec::new(),
            offset: 0,
            counters: BTreeMap::new(),
            messages: true,
            summary: Summary::default(),
        }
    }

    /// The same decoder, leaving CCSDS payloads as bytes ([`Item::Tm`]'s `message` is
    /// `None`) except the events and acknowledgements the summary reads: every output format
    /// works from the payload bytes, and decoding every message into its struct costs a
    /// tenth of a Parquet decode's CPU time (docs/telemetry.md).
    pub fn payloads_only(mut self) -> Self {
        self.messages = false;
        self
    }

    /// Decodes as much of `data` as possible, calling `out` for each packet, and returns the
    /// bytes consumed. Without `at_eof` a possible packet cut off at the end is left
    /// unconsumed (the caller keeps it and offers it again with more bytes).
    pub fn process(&mut self, data: &[u8], at_eof: bool, out: &mut dyn FnMut(&Decoded)) -> usize {
        let mut i = 0;
        loop {
            let s = telemetry::scan(self.framing, &data[i..], self.tc_apid, at_eof);
            self.summary.bad_crc += u64::from(s.bad_crc);
            self.summary.bytes_skipped += s.skipped as u64;
            i += s.skipped;
            let Some(len) = s.packet_len else { break };
            self.handle(&data[i..i + len], self.offset + i as u64, out);
            i += len;
        }
        self.summary.bytes += i as u64;
        self.offset += i as u64;
        i
    }

    /// The framing decoded.
    pub fn framing(&self) -> Framing {
        self.framing
    }

    /// Feeds more bytes of a stream (buffering an incomplete tail).
    pub fn push(&mut self, data: &[u8], out: &mut dyn FnMut(&Decoded)) {
        if self.pending.is_empty() {
            let n = self.process(data, false, out);
            self.pending.extend_from_slice(&data[n..]);
        } else {
            let mut buf = std::mem::take(&mut self.pending);
            buf.extend_from_slice(data);
            let n = self.process(&buf, false, out);
            buf.drain(..n);
            self.pending = buf;
        }
    }

    /// Ends the stream: whatever is left is decoded without waiting for more.
    pub fn finish(&mut self, out: &mut dyn FnMut(&Decoded)) -> &Summary {
        let buf = std::mem::take(&mut self.pending);
        self.process(&buf, true, out);
        &self.summary
    }

    /// Classifies packet `seq` of counter `key` (range `modulus`) at packet time `time_s`
    /// (`None` for telecommands, which carry none): next in line, after a gap, a duplicate,
    /// out of order (late, closing the gap it left), or a counter restart.
    fn track(&mut self, key: SeqKey, seq: u16, modulus: u32, time_s: Option<f64>, offset: u64) {
        let Some(c) = self.counters.get_mut(&key) else {
            self.counters.insert(key, Counter::new(seq, time_s));
            return;
        };
        let s = &mut self.summary;
        let fwd = (u32::from(seq) + modulus - u32::from(c.last)) % modulus;
        let back = (modulus - fwd) % modulus;
        // A packet time that went back by more than a second means a new run, whatever the
        // counter says (a reordered packet is late by a few packets, not seconds).
        let time_back = matches!((time_s, c.time_s), (Some(t), Some(l)) if t < l - 1.0);
        if fwd == 0 {
            s.duplicates += 1;
        } else if fwd < modulus / 2 && !time_back {
            if fwd > 1 {
                s.gaps.push(Gap {
                    key,
                    offset,
                    expected: ((u32::from(c.last) + 1) % modulus) as u16,
                    got: seq,
                    missing: fwd - 1,
                });
            }
            c.advance(seq, fwd, time_s);
        } else if !time_back && back < Counter::WINDOW && c.seen(back) {
            s.duplicates += 1;
        } else if !time_back && close_gap(&mut s.gaps, key, seq, modulus) {
            s.reordered += 1;
            c.mark(back);
        } else {
            s.resets.push(Reset {
                key,
                offset,
                from: c.last,
                to: seq,
            });
            *c = Counter::new(seq, time_s);
        }
    }

    fn handle(&mut self, p: &[u8], offset: u64, out: &mut dyn FnMut(&Decoded)) {
        match self.framing {
            Framing::Ccsds => self.handle_ccsds(p, offset, out),
            Framing::Mavlink => self.handle_mavlink(p, offset, out),
        }
    }

    fn handle_ccsds(&mut self, p: &[u8], offset: u64, out: &mut dyn FnMut(&Decoded)) {
        // The scanner verified header, length and CRC.
        let Some(h) = PrimaryHeader::parse(p) else {
            return;
        };
        match h.packet_type {
            PacketType::Tm => {
                let Some(def) = def_by_apid(h.apid) else {
                    return;
                };
                let payload = &p[PRIMARY_HEADER_LEN + 6..p.len() - CRC_LEN];
                if payload.len() != def.wire_len {
                    return;
                }
                let summarised = h.apid == Event::DEF.apid || h.apid == CommandAck::DEF.apid;
                let message = if self.messages || summarised {
                    let Ok(m) = TmMessage::decode_payload(h.apid, payload) else {
                        return;
                    };
                    Some(m)
                } else {
                    None
                };
                let mut t = [0u8; 6];
                t.copy_from_slice(&p[PRIMARY_HEADER_LEN..PRIMARY_HEADER_LEN + 6]);
                debug_assert_eq!(p.len(), TM_OVERHEAD + def.wire_len);
                *self.summary.packets.entry(h.apid).or_insert(0) += 1;
                let time_s = Cuc::from_bytes(t).seconds();
                self.track(
                    SeqKey::Apid(h.apid),
                    h.seq_count,
                    u32::from(SEQ_COUNT_MASK) + 1,
                    Some(time_s),
                    offset,
                );
                if let Some(m) = &message {
                    self.summary.activity.note(m, time_s);
                }
                out(&Decoded {
                    offset,
                    item: Item::Tm {
                        def,
                        seq: h.seq_count,
                        time_s,
                        message,
                        payload,
                    },
                });
            }
            PacketType::Tc => {
                let result = telemetry::decode_tc(p, h.apid);
                self.summary.telecommands += 1;
                if result.is_err() {
                    self.summary.telecommands_rejected += 1;
                }
                self.track(
                    SeqKey::Apid(h.apid),
                    h.seq_count,
                    u32::from(SEQ_COUNT_MASK) + 1,
                    None,
                    offset,
                );
                out(&Decoded {
                    offset,
                    item: Item::Tc {
                        apid: h.apid,
                        seq: h.seq_count,
                        code: p[PRIMARY_HEADER_LEN],
                        result,
                        args: &p[PRIMARY_HEADER_LEN + 2..p.len() - CRC_LEN],
                    },
                });
            }
        }
    }

    fn handle_mavlink(&mut self, p: &[u8], offset: u64, out: &mut dyn FnMut(&Decoded)) {
        let Some(def) = def_by_msg_id(u32::from_le_bytes([p[7], p[8], p[9], 0])) else {
            return;
        };
        let mut payload = [0u8; MAX_FRAME_LEN];
        let plen = p.len() - HEADER_LEN - 2;
        payload[..plen].copy_from_slice(&p[HEADER_LEN..HEADER_LEN + plen]);
        let payload = &payload[..def.wire_len];
        let Ok(message) = TmMessage::decode_payload(def.apid, payload) else {
            return;
        };
        *self.summary.packets.entry(def.apid).or_insert(0) += 1;
        let time_s = message.time_us() as f64 * 1e-6;
        self.track(
            SeqKey::Link(p[5], p[6]),
            u16::from(p[4]),
            256,
            Some(time_s),
            offset,
        );
        self.summary.activity.note(&message, time_s);
        out(&Decoded {
            offset,
            item: Item::Tm {
                def,
                seq: u16::from(p[4]),
                time_s,
                message: Some(message),
                payload,
            },
        });
    }
}

/// The state of one sequence counter.
#[derive(Clone, Copy, Debug)]
struct Counter {
    /// The furthest count seen.
    last: u16,
    /// Bit `i` set: count `last - i` was seen (`i < WINDOW`).
    seen: u64,
    /// Packet time of `last`.
    time_s: Option<f64>,
}

impl Counter {
    /// How far back duplicates are recognised by their count.
    const WINDOW: u32 = 64;

    fn new(seq: u16, time_s: Option<f64>) -> Self {
        Self {
            last: seq,
            seen: 1,
            time_s,
        }
    }

    fn advance(&mut self, seq: u16, fwd: u32, time_s: Option<f64>) {
        self.seen = if fwd >= Self::WINDOW {
            1
        } else {
            self.seen << fwd | 1
        };
        self.last = seq;
        self.time_s = time_s.or(self.time_s);
    }

    fn seen(&self, back: u32) -> bool {
        back < Self::WINDOW && self.seen >> back & 1 == 1
    }

    fn mark(&mut self, back: u32) {
        if back < Self::WINDOW {
            self.seen |= 1 << back;
        }
    }
}

/// Closes the gap of `key` that `seq` fell into, if there is one: one packet fewer missing,
/// and a gap with none left is removed (it was reordering, not loss).
fn close_gap(gaps: &mut Vec<Gap>, key: SeqKey, seq: u16, modulus: u32) -> bool {
    let dist = |a: u16, b: u16| (u32::from(b) + modulus - u32::from(a)) % modulus;
    let Some(i) = gaps
        .iter()
        .rposition(|g| g.key == key && dist(g.expected, seq) < dist(g.expected, g.got))
    else {
        return false;
    };
    gaps[i].missing -= 1;
    if gaps[i].missing == 0 {
        gaps.remove(i);
    }
    true
}

/// How many bytes [`detect_framing`] wants to look at.
pub const DETECT_LEN: usize = 64 * 1024;

/// The framing that recovers more packets from `sample` (CCSDS on a tie, and for a sample
/// in which neither finds any).
pub fn detect_framing(sample: &[u8], tc_apid: Option<u16>) -> Framing {
    let count = |f| decode_all(f, tc_apid, sample, &mut |_| {}).total_packets();
    if count(Framing::Mavlink) > count(Framing::Ccsds) {
        Framing::Mavlink
    } else {
        Framing::Ccsds
    }
}

/// Decodes a whole in-memory stream, calling `out` for each packet.
pub fn decode_all(
    framing: Framing,
    tc_apid: Option<u16>,
    data: &[u8],
    out: &mut dyn FnMut(&Decoded),
) -> Summary {
    let mut d = Decoder::new(framing, tc_apid);
    d.process(data, true, out);
    d.summary
}

#[cfg(test)]
mod tests {
    use super::*;
    use telemetry::{CcsdsFramer, Event, MavlinkFramer, NavSolution, MAX_PACKET_LEN};

    fn nav(t: u64) -> TmMessage {
        NavSolution {
            time_us: t,
            position_m: [1.0, 2.0, 3.0],
            ..Default::default()
        }
        .into()
    }

    fn ccsds_stream(n: usize, drop: &[usize], corrupt: &[usize]) -> (Vec<u8>, usize) {
        let mut f = CcsdsFramer::new();
        let mut s = Vec::new();
        let mut kept = 0;
        for i in 0..n {
            let mut b = [0u8; MAX_PACKET_LEN];
            let m = if i % 3 == 0 {
                Event::default().into()
            } else {
                nav(i as u64 * 200_000)
            };
            let len = f
                .frame_tm(&m, Cuc::from_us(i as u64 * 200_000), &mut b)
                .unwrap();
            if drop.contains(&i) {
                continue;
            }
            if corrupt.contains(&i) {
                b[20] ^= 0x10;
            } else {
                kept += 1;
            }
            s.extend_from_slice(&b[..len]);
            s.extend_from_slice(b"\x00garbage\xff");
        }
        (s, kept)
    }

    #[test]
    fn counts_packets_gaps_bad_crcs_and_skipped_bytes() {
        let (s, kept) = ccsds_stream(30, &[4, 5, 9], &[13]);
        let mut got = 0;
        let sum = decode_all(Framing::Ccsds, None, &s, &mut |_| got += 1);
        assert_eq!(got, kept);
        assert_eq!(sum.total_packets() as usize, kept);
        assert_eq!(sum.bad_crc, 1);
        // Packet 4 (Nav, nav seq 2) and 5 (Nav seq 3) dropped, 9 (Event seq 3) dropped,
        // 13 (Nav seq 8) corrupted: three gaps.
        let nav_missing: u32 = sum
            .gaps
            .iter()
            .filter(|g| g.key == SeqKey::Apid(0x101))
            .map(|g| g.missing)
            .sum();
        let ev_missing: u32 = sum
            .gaps
            .iter()
            .filter(|g| g.key == SeqKey::Apid(0x106))
            .map(|g| g.missing)
            .sum();
        assert_eq!((nav_missing, ev_missing), (3, 1));
        assert_eq!(sum.bytes, s.len() as u64);
        // Nine garbage bytes after each of the 27 packets sent, and the corrupted packet.
        assert_eq!(
            sum.bytes_skipped,
            27 * 9 + (TM_OVERHEAD + NavSolution::WIRE_LEN) as u64
        );
        let text = sum.to_string();
        assert!(text.contains("bad CRC: 1"), "{text}");
    }

    #[test]
    fn streaming_in_small_pieces_matches_one_shot() {
        let (s, _) = ccsds_stream(20, &[7], &[3]);
        let mut a = Vec::new();
        let one = decode_all(Framing::Ccsds, None, &s, &mut |d| a.push(d.offset));
        for piece in [1, 7, 64, 1000] {
            let mut b = Vec::new();
            let mut d = Decoder::new(Framing::Ccsds, None);
            for c in s.chunks(piece) {
                d.push(c, &mut |x| b.push(x.offset));
            }
            let sum = d.finish(&mut |x| b.push(x.offset)).clone();
            assert_eq!(a, b, "piece {piece}");
            assert_eq!(sum, one, "piece {piece}");
        }
    }

    #[test]
    fn mavlink_gaps_are_per_link() {
        let mut f1 = MavlinkFramer::new(1, 191);
        let mut f2 = MavlinkFramer::new(2, 191);
        let mut s = Vec::new();
        let mut b = [0u8; MAX_PACKET_LEN];
        for i in 0..10u64 {
            let n = f1.frame(&nav(i), &mut b).unwrap();
            if i != 5 {
                s.extend_from_slice(&b[..n]);
            }
            let n = f2.frame(&nav(i), &mut b).unwrap();
            s.extend_from_slice(&b[..n]);
        }
        let mut got = Vec::new();
        let sum = decode_all(Framing::Mavlink, None, &s, &mut |d| {
            if let Item::Tm {
                message: Some(message),
                ..
            } = d.item
            {
                got.push(message.time_us())
            }
        });
        assert_eq!(got.len(), 19);
        assert_eq!(sum.gaps.len(), 1);
        assert_eq!(sum.gaps[0].key, SeqKey::Link(1, 191));
        assert_eq!(
            (sum.gaps[0].expected, sum.gaps[0].got, sum.gaps[0].missing),
            (5, 6, 1)
        );
        assert_eq!(sum.bytes_skipped, 0);
    }

    /// Nav packets framed with the given sequence counts and times (seconds).
    fn with_counts(counts: &[(u16, u64)]) -> Vec<u8> {
        let mut s = Vec::new();
        for &(seq, t) in counts {
            let mut b = [0u8; MAX_PACKET_LEN];
            let mut f = CcsdsFramer::new();
            for _ in 0..seq {
                f.frame_tm(&nav(0), Cuc::from_us(0), &mut b).unwrap();
            }
            let n = f
                .frame_tm(&nav(t * 1_000_000), Cuc::from_us(t * 1_000_000), &mut b)
                .unwrap();
            s.extend_from_slice(&b[..n]);
        }
        s
    }

    #[test]
    fn duplicates_reordering_and_resets_are_not_counted_as_loss() {
        // One duplicate: not 16383 missing.
        let sum = decode_all(
            Framing::Ccsds,
            None,
            &with_counts(&[(0, 0), (1, 1), (1, 1), (2, 2)]),
            &mut |_| {},
        );
        assert_eq!(
            (sum.duplicates, sum.total_missing(), sum.gaps.len()),
            (1, 0, 0)
        );
        // Swapped pair: out of order, the gap it opened closes.
        let sum = decode_all(
            Framing::Ccsds,
            None,
            &with_counts(&[(0, 0), (2, 2), (1, 1), (3, 3)]),
            &mut |_| {},
        );
        assert_eq!(
            (sum.reordered, sum.total_missing(), sum.gaps.len()),
            (1, 0, 0)
        );
        // Real loss next to a late packet: 1..5 sent, 2 late, 4 lost.
        let sum = decode_all(
            Framing::Ccsds,
            None,
            &with_counts(&[(1, 1), (3, 3), (2, 2), (5, 5)]),
            &mut |_| {},
        );
        assert_eq!((sum.reordered, sum.total_missing()), (1, 1));
        // A second run appended: the counter and the time restart; nothing is missing.
        let sum = decode_all(
            Framing::Ccsds,
            None,
            &with_counts(&[(700, 140), (701, 141), (0, 0), (1, 1)]),
            &mut |_| {},
        );
        assert_eq!((sum.resets.len(), sum.total_missing()), (1, 0));
        assert_eq!((sum.resets[0].from, sum.resets[0].to), (701, 0));
        // ... also when the new run's count lies "ahead" of the old one.
        let sum = decode_all(
            Framing::Ccsds,
            None,
            &with_counts(&[(10, 100), (11, 101), (2000, 0), (2001, 1)]),
            &mut |_| {},
        );
        assert_eq!((sum.resets.len(), sum.total_missing()), (1, 0));
        // A real jump forward in time is a gap.
        let sum = decode_all(
            Framing::Ccsds,
            None,
            &with_counts(&[(10, 1), (20, 3)]),
            &mut |_| {},
        );
        assert_eq!((sum.resets.len(), sum.total_missing()), (0, 9));
        let text = sum.to_string();
        assert!(
            text.contains("duplicates: 0; out of order: 0; counter resets: 0"),
            "{text}"
        );
    }

    #[test]
    fn events_mode_changes_and_nacks_are_summarised_by_name() {
        use telemetry::CommandAck;
        let mut f = CcsdsFramer::new();
        let mut s = Vec::new();
        let mut b = [0u8; MAX_PACKET_LEN];
        let msgs: Vec<TmMessage> = vec![
            Event {
                time_us: 1,
                arg: [0xFF, 1 << 8 | 2],
                code: 0x101,
                severity: 0,
            }
            .into(),
            Event {
                time_us: 2,
                arg: [0, 0],
                code: 0x105,
                severity: 1,
            }
            .into(),
            Event {
                time_us: 3,
                arg: [0, 0],
                code: 0x105,
                severity: 1,
            }
            .into(),
            Event {
                time_us: 4,
                arg: [0, 0],
                code: 0x0999,
                severity: 1,
            }
            .into(),
            CommandAck::accepted(5, 1, 1).into(),
            CommandAck::rejected(6, 2, 6, telemetry::NackReason::BadArgument).into(),
        ];
        for (i, m) in msgs.iter().enumerate() {
            let n = f
                .frame_tm(m, Cuc::from_us(i as u64 * 1_000_000), &mut b)
                .unwrap();
            s.extend_from_slice(&b[..n]);
        }
        let sum = decode_all(Framing::Ccsds, None, &s, &mut |_| {});
        assert_eq!(sum.activity.events.get(&0x105), Some(&2));
        assert_eq!(sum.activity.mode_changes.len(), 1);
        assert_eq!(
            (sum.activity.acks, sum.activity.nacks.get(&(6, 5))),
            (1, Some(&1))
        );
        let text = sum.to_string();
        assert!(text.contains("health.SensorSilent 2"), "{text}");
        assert!(text.contains("code 0x0999 1"), "{text}");
        assert!(text.contains("Acquire->Track at 0.0 s"), "{text}");
        assert!(
            text.contains("1 accepted, 1 rejected: SetMode BadArgument 1"),
            "{text}"
        );
    }

    #[test]
    fn framing_is_detected_from_the_bytes() {
        let (ccsds, _) = ccsds_stream(10, &[], &[]);
        assert_eq!(detect_framing(&ccsds, None), Framing::Ccsds);
        let mut m = MavlinkFramer::new(1, 191);
        let mut s = b"junk".to_vec();
        let mut b = [0u8; MAX_PACKET_LEN];
        for i in 0..5 {
            let n = m.frame(&nav(i), &mut b).unwrap();
            s.extend_from_slice(&b[..n]);
        }
        assert_eq!(detect_framing(&s, None), Framing::Mavlink);
        assert_eq!(detect_framing(b"nothing at all", None), Framing::Ccsds);
    }
}
