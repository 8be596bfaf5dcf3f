//! The emulator alone: timing law, eq 5.9 power-cycle statistics, frequency-division
//! inflation, saturation, determinism.

use embedded_io::Write;
use nalgebra::Vector3;
use nav_types::{FrequencyId, SensitivityLevel};
use northstar_driver::protocol::{encode_frame, Command, Response, Sensitivity, MAX_FRAME};
use northstar_driver::{timing, Parsed, Parser, RawReport};
use northstar_emulator::pipe::PipeEnd;
use northstar_emulator::{saturate, BeaconInView, Division, Emulator, EmulatorConfig, Fault};
use northstar_model::{noise, LedEmitter, RawXyi};

fn send(port: &mut PipeEnd, cmd: Command) {
    let mut buf = [0u8; MAX_FRAME];
    let n = encode_frame(&cmd, &mut buf).unwrap();
    port.write_all(&buf[..n]).unwrap();
}

fn beacons() -> Vec<BeaconInView> {
    [(0.0, 0.0), (0.05, 0.02)]
        .iter()
        .enumerate()
        .map(|(k, &(x, y))| BeaconInView {
            frequency: FrequencyId::new(k as u8).unwrap(),
            position_n_m: Vector3::new(x, y, 0.25),
            led: LedEmitter::facing_sensor(0.6),
        })
        .collect()
}

/// Boots the unit, configures 2 beacons at N, 115200 baud, level 1, continuous, and
/// returns the reports received until `end_us`, with their arrival step times.
fn stream(cfg: EmulatorConfig, samples: u16, end_us: u64) -> Vec<(u64, RawReport)> {
    let mut emu = Emulator::new(cfg).unwrap();
    let mut port = emu.host_port();
    let b = beacons();
    let mut parser = Parser::<Response>::new();
    let mut out = Vec::new();
    let mut now = 0;
    let step = 1000;
    while now < end_us {
        now += step;
        emu.step(now, &b);
        if now == 200_000 {
            send(&mut port, Command::SetSamples(samples));
            send(
                &mut port,
                Command::SetSensitivity(Sensitivity::Fixed(SensitivityLevel::L1)),
            );
            send(&mut port, Command::SetIntensityScale(10));
            send(&mut port, Command::SetBaud(115_200));
        }
        if now == 600_000 {
            port.set_baud(115_200);
            send(&mut port, Command::SetContinuous(true));
        }
        let bytes = port.drain();
        parser.feed(&bytes, |p| {
            if let Parsed::Frame(Response::Report(r)) = p {
                out.push((now, r));
            }
        });
    }
    out
}

#[test]
fn report_rate_follows_the_timing_law() {
    for samples in [1000u16, 4500] {
        let reps = stream(EmulatorConfig::appendix_b(1), samples, 4_600_000);
        let period = timing::cycle_period_us(2, samples);
        let span = reps.last().unwrap().0 - reps[0].0;
        let mean = span as f64 / (reps.len() - 1) as f64;
        assert!(
            (mean - period as f64).abs() < 1000.0,
            "{samples}: {mean} vs {period}"
        );
        // Consecutive sequence numbers: the link keeps up at 115200.
        for w in reps.windows(2) {
            assert_eq!(w[1].1.seq, w[0].1.seq.wrapping_add(1));
        }
    }
}

fn std_of(v: &[f64]) -> f64 {
    let m = v.iter().sum::<f64>() / v.len() as f64;
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}

#[test]
fn power_cycle_shift_has_the_eq_5_9_spread() {
    let mut emu = Emulator::new(EmulatorConfig::appendix_b(99)).unwrap();
    let (mut xs, mut ys, mut is) = (Vec::new(), Vec::new(), Vec::new());
    let mut now = 0;
    for _ in 0..400 {
        now += 1000;
        emu.inject(Fault::PowerCycle { off_us: 10 }, now);
        let b = emu.current_bias();
        xs.push(b.x_raw);
        ys.push(b.y_raw);
        is.push(b.intensity_factor - 1.0);
    }
    // Sample standard deviation within 3.29 sigma of its sampling distribution.
    let tol = 3.29 / (2.0 * 399.0f64).sqrt();
    for (v, sigma) in [
        (&xs, noise::SIGMA_XBIAS_RAW),
        (&ys, noise::SIGMA_YBIAS_RAW),
        (&is, noise::K_SIGMA_B),
    ] {
        let r = std_of(v) / sigma;
        assert!((r - 1.0).abs() < tol, "{r}");
    }
}

#[test]
fn frequency_division_inflates_the_noise() {
    let time = stream(EmulatorConfig::appendix_b(5), 1000, 10_000_000);
    let mut cfg = EmulatorConfig::appendix_b(5);
    cfg.division = Division::FrequencyDivision {
        inflation: 3.0,
        correlation: 0.5,
    };
    let freq = stream(cfg, 1000, 10_000_000);
    let x = |r: &[(u64, RawReport)], k: usize| -> Vec<f64> {
        r.iter().map(|(_, r)| r.beacons[k].x_raw as f64).collect()
    };
    let ratio = std_of(&x(&freq, 0)) / std_of(&x(&time, 0));
    let n = time.len().min(freq.len()) as f64;
    assert!(n > 250.0);
    // The ratio of two sample standard deviations: ~3 within 4 sigma (each ~1/sqrt(2n)).
    assert!(
        (ratio - 3.0).abs() < 3.0 * 4.0 * (1.0 / n).sqrt(),
        "{ratio}"
    );
    // The common-mode share correlates the two beacons of one report (rho = 0.5 on the
    // standard-normal draws); time division leaves them independent.
    let corr = |r: &[(u64, RawReport)]| {
        let (a, b) = (x(r, 0), x(r, 1));
        let (ma, mb) = (
            a.iter().sum::<f64>() / a.len() as f64,
            b.iter().sum::<f64>() / b.len() as f64,
        );
        let c: f64 = a
            .iter()
            .zip(&b)
            .map(|(p, q)| (p - ma) * (q - mb))
            .sum::<f64>()
            / (a.len() - 1) as f64;
        c / (std_of(&a) * std_of(&b))
    };
    let bound = 4.0 / n.sqrt();
    assert!(corr(&time).abs() < bound, "{}", corr(&time));
    assert!(corr(&freq) > 0.5 - 0.3, "{}", corr(&freq));
}

#[test]
fn saturation_clips_intensity_and_pulls_xy_in() {
    let sat = noise::saturation_intensity_raw(SensitivityLevel::L1);
    let (r, clipped) = saturate(
        RawXyi {
            x: 1000.0,
            y: -500.0,
            i: 2.0 * sat,
        },
        sat,
    );
    assert!(clipped);
    assert_eq!(r.i, sat);
    assert_eq!((r.x, r.y), (500.0, -250.0));
    let below = RawXyi {
        x: 1.0,
        y: 2.0,
        i: 0.5 * sat,
    };
    assert_eq!(saturate(below, sat), (below, false));
}

#[test]
fn same_seed_same_reports() {
    let a = stream(EmulatorConfig::appendix_b(8), 2000, 2_000_000);
    assert!(!a.is_empty());
    assert_eq!(a, stream(EmulatorConfig::appendix_b(8), 2000, 2_000_000));
    assert_ne!(a, stream(EmulatorConfig::appendix_b(9), 2000, 2_000_000));
}

#[test]
fn out_of_range_settings_are_nacked_and_ignored() {
    let mut emu = Emulator::new(EmulatorConfig::appendix_b(2)).unwrap();
    let mut port = emu.host_port();
    emu.step(100_000, &[]);
    let _ = port.drain(); // banner
    send(&mut port, Command::SetSamples(100));
    send(
        &mut port,
        Command::SetBeacons(heapless::Vec::from_slice(&[3, 3]).unwrap()),
    );
    send(&mut port, Command::SetBaud(1000));
    send(&mut port, Command::SetSamples(10_000));
    emu.step(2_000_000, &[]);
    // Four 7-8 byte answers at 1200 baud take ~250 ms on the wire.
    emu.step(2_100_000, &[]);
    assert!(port.available() < 30);
    emu.step(2_400_000, &[]);
    let mut got = Vec::new();
    Parser::<Response>::new().feed(&port.drain(), |p| got.push(p));
    use northstar_driver::protocol::NackReason::OutOfRange;
    assert_eq!(
        got,
        vec![
            Parsed::Frame(Response::Nack {
                command: 0x02,
                reason: OutOfRange
            }),
            Parsed::Frame(Response::Nack {
                command: 0x06,
                reason: OutOfRange
            }),
            Parsed::Frame(Response::Nack {
                command: 0x03,
                reason: OutOfRange
            }),
            Parsed::Frame(Response::Ack { command: 0x02 }),
        ]
    );
    assert_eq!(emu.settings().samples, 10_000);
    assert_eq!(emu.settings().baud, 1200);
    assert_eq!(emu.stats().nacks, 3);
}
