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
    def_by_apid, def_by_msg_id, Cuc, Framing, MessageDef, TcError, Telecommand, TmMessage,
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
    /// Every gap, in stream order.
    pub gaps: Vec<Gap>,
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
        Ok(())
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
        /// The message.
        message: TmMessage,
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
    last_seq: BTreeMap<SeqKey, u16>,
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
            last_seq: BTreeMap::new(),
            summary: Summary::default(),
        }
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

    fn track(&mut self, key: SeqKey, seq: u16, modulus: u32, offset: u64) {
        if let Some(last) = self.last_seq.insert(key, seq) {
            let expected = ((u32::from(last) + 1) % modulus) as u16;
            if seq != expected {
                let missing = (u32::from(seq) + modulus - u32::from(expected)) % modulus;
                self.summary.gaps.push(Gap {
                    key,
                    offset,
                    expected,
                    got: seq,
                    missing,
                });
            }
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
                let Ok(message) = TmMessage::decode_payload(h.apid, payload) else {
                    return;
                };
                let mut t = [0u8; 6];
                t.copy_from_slice(&p[PRIMARY_HEADER_LEN..PRIMARY_HEADER_LEN + 6]);
                debug_assert_eq!(p.len(), TM_OVERHEAD + def.wire_len);
                *self.summary.packets.entry(h.apid).or_insert(0) += 1;
                self.track(
                    SeqKey::Apid(h.apid),
                    h.seq_count,
                    u32::from(SEQ_COUNT_MASK) + 1,
                    offset,
                );
                out(&Decoded {
                    offset,
                    item: Item::Tm {
                        def,
                        seq: h.seq_count,
                        time_s: Cuc::from_bytes(t).seconds(),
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
        self.track(SeqKey::Link(p[5], p[6]), u16::from(p[4]), 256, offset);
        out(&Decoded {
            offset,
            item: Item::Tm {
                def,
                seq: u16::from(p[4]),
                time_s: message.time_us() as f64 * 1e-6,
                message,
                payload,
            },
        });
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
            if let Item::Tm { message, .. } = d.item {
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
}
