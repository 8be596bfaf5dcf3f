//! The emulated Northstar's command handling: command frames (built valid with their CRC,
//! then damaged or not) and raw bytes sent at fuzzer-chosen times. The emulator never
//! panics, its counters only grow, it answers no more commands than it was sent, and until
//! a baud change every byte it sends parses as a response frame (no garbage, nothing
//! skipped).
#![no_main]

use arbitrary::{Arbitrary, Unstructured};
use embedded_io::{Read, ReadReady, Write};
use libfuzzer_sys::fuzz_target;
use nav_types::SensitivityLevel;
use northstar_driver::protocol::{encode_frame, Command, Response, Sensitivity, MAX_FRAME};
use northstar_driver::{Parsed, Parser};
use northstar_emulator::{Emulator, EmulatorConfig};
use std::sync::atomic::AtomicBool;

static ACKED: AtomicBool = AtomicBool::new(false);

fn command(u: &mut Unstructured) -> arbitrary::Result<Command> {
    Ok(match u.choose_index(10)? {
        0 => Command::SetSensitivity(if u.arbitrary()? {
            Sensitivity::Auto
        } else {
            Sensitivity::Fixed(*u.choose(&SensitivityLevel::ALL)?)
        }),
        1 => Command::SetSamples(u.int_in_range(400..=11_000)?),
        2 => Command::SetBaud(*u.choose(&northstar_driver::config::SUPPORTED_BAUDS)?),
        3 => Command::SetIntensityScale(u.int_in_range(0..=40)?),
        4 => Command::SetAutocalibration(u.arbitrary()?),
        5 => {
            let mut v = heapless::Vec::new();
            for _ in 0..u.int_in_range(0..=5)? {
                let _ = v.push(u.int_in_range(0..=45)?);
            }
            Command::SetBeacons(v)
        }
        6 => Command::SetContinuous(u.arbitrary()?),
        7 => Command::Query,
        8 => Command::GetFirmware,
        _ => Command::Reset,
    })
}

#[derive(Debug)]
enum Op {
    Send(Vec<u8>, bool),
    Raw(Vec<u8>),
    Wait(u16),
}

impl<'a> Arbitrary<'a> for Op {
    fn arbitrary(u: &mut Unstructured<'a>) -> arbitrary::Result<Self> {
        Ok(match u.choose_index(4)? {
            0 | 1 => {
                let c = command(u)?;
                let baud = matches!(c, Command::SetBaud(_) | Command::Reset);
                let mut buf = [0u8; MAX_FRAME];
                let n = encode_frame(&c, &mut buf).ok_or(arbitrary::Error::IncorrectFormat)?;
                let mut f = buf[..n].to_vec();
                if u.ratio(1, 8)? {
                    let i = u.choose_index(n)?;
                    f[i] ^= u.int_in_range(1..=255)?;
                }
                Op::Send(f, baud)
            }
            2 => Op::Raw(u.arbitrary()?),
            _ => Op::Wait(u.arbitrary()?),
        })
    }
}

fuzz_target!(|input: (u64, Vec<Op>)| {
    relnav_fuzz::exec();
    let (seed, ops) = input;
    let mut emu = Emulator::new(EmulatorConfig::appendix_b(seed)).expect("emulator");
    let mut host = emu.host_port();
    let view = &relnav_fuzz::harness::case_study_views()[0];
    let mut parser = Parser::<Response>::new();
    let (mut now, mut sent, mut baud_changed, mut faults) = (0u64, 0u64, false, 0u32);
    let mut before = emu.stats();
    let mut buf = [0u8; 4096];
    for op in ops.iter().take(300) {
        match op {
            Op::Send(f, baud) => {
                baud_changed |= *baud;
                sent += 1;
                let _ = host.write(f);
            }
            Op::Raw(b) => {
                // Raw bytes may hold frames too (and any command): count them all.
                sent += (b.len() / 6) as u64 + 1;
                baud_changed = true;
                let _ = host.write(b);
            }
            Op::Wait(_) => {}
        }
        now += match op {
            Op::Wait(us) => u64::from(*us) * 32,
            _ => 10_000,
        };
        emu.step(now, view);
        while host.read_ready().unwrap_or(false) {
            let n = host.read(&mut buf).unwrap_or(0);
            if n == 0 {
                break;
            }
            parser.feed(&buf[..n], |p| match p {
                Parsed::Frame(Response::Ack { .. }) => {
                    relnav_fuzz::milestone("emulator ack", &ACKED)
                }
                Parsed::Frame(_) => {}
                Parsed::Fault(_) => faults += 1,
            });
        }
        let s = emu.stats();
        assert!(s.commands >= before.commands && s.cycles >= before.cycles);
        assert!(s.reports_sent >= before.reports_sent && s.nacks >= before.nacks);
        assert!(
            s.commands <= sent,
            "{} commands handled, {sent} sent",
            s.commands
        );
        before = s;
        if !baud_changed {
            assert_eq!(faults, 0, "the emulator sent a frame its parser refuses");
            assert_eq!(parser.bytes_skipped(), 0, "the emulator sent garbage");
        }
    }
});
