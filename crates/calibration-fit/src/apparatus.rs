//! The characterization test apparatus (CTA, section IV.D) and its simulation.
//!
//! Geometry (section IV.D.1): four boards of 10 x 10 Vishay VSML4710 LEDs on a 1 in grid,
//! mounted as a 2 x 2 mosaic, so a 20 x 20 grid at x, y = -9.5 .. 9.5 in centred on the N
//! frame origin (choice: the seed gives no offset of the array from the N origin), facing
//! down (-Z). Heights 5.5 to 30.5 in in 18 steps (section IV.D.2: "one inch intervals from
//! 5.5 up to 15.5", then only high power up to 30.5; we take 1 in steps to 15.5 and 2 in
//! steps above, which gives the 18 heights the text states). Low LED power is recorded only
//! up to 15.5 in. Modulation 2070 Hz, autocalibration off, 100 samples per LED.
//!
//! Sessions (choice, see `docs/calibration.md`): the sensor is power-cycled whenever the
//! plate height or LED power changes, so each (height, power) scan is one session, shared
//! by all four sensitivity levels scanned in it. Each session shifts the whole field by a
//! draw from eq 5.9: X, Y by sigma_xbias = 46.5, sigma_ybias = 50.3 raw and the intensity by
//! a factor 1 + k_sigma_b n, k_sigma_b = 1 %.
//!
//! Samples come from the detailed forward model (eqs 5.10-5.18, B.2-B.4) with the noise of
//! eqs 5.2, 5.6-5.8 (`noise::sample_xyi`), rounded to the sensor's integer outputs.

use nalgebra::Vector3;
use nav_types::{FrequencyId, SensitivityLevel};
use northstar_model::{forward_in, noise, CalibrationTable, LedEmitter, RawXyi, UnitCalibration};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha20Rng;
use rand_distr::StandardNormal;

use crate::csv::{CtaRow, LedPower};

/// Number of LEDs on the full array (4 boards x 100).
pub const CTA_LEDS: u16 = 400;

/// The 18 heights of the vertical scan, inches (section IV.D.2; spacing is our choice).
pub const CTA_HEIGHTS_IN: [f64; 18] = [
    5.5, 6.5, 7.5, 8.5, 9.5, 10.5, 11.5, 12.5, 13.5, 14.5, 15.5, 18.5, 20.5, 22.5, 24.5, 26.5,
    28.5, 30.5,
];

/// Low LED power is recorded up to this height (section IV.D.2).
pub const LOW_POWER_MAX_HEIGHT_IN: f64 = 15.5;

/// High/low intensity ratio of the CTA LEDs, section V.A (mean 3.58).
pub const HIGH_LOW_RATIO: f64 = 3.58;

/// High-power LED P0 in model units (choice): about 7,000 raw intensity on boresight at
/// 10.5 in at level 1, inside Fig 35's 500-10,000 range; the centre of the array then
/// saturates levels 1-2 (section V.A.3) below about 9 in at high power, which is why the
/// CTA also scans at low power up to 15.5 in.
pub const P0_HIGH: f64 = 1.0;

/// Position of LED `id` (0..400) in the N frame at plate height `height_in`: board
/// `id / 100` (0: -x -y, 1: +x -y, 2: -x +y, 3: +x +y), row-major within the board.
pub fn led_position_in(id: u16, height_in: f64) -> Option<[f64; 3]> {
    if id >= CTA_LEDS {
        return None;
    }
    let board = id / 100;
    let within = id % 100;
    let col = f64::from(within % 10);
    let row = f64::from(within / 10);
    let x0 = if board.is_multiple_of(2) { -10.0 } else { 0.0 };
    let y0 = if board / 2 == 0 { -10.0 } else { 0.0 };
    Some([x0 + col + 0.5, y0 + row + 0.5, height_in])
}

/// What to simulate.
#[derive(Clone, Debug, PartialEq)]
pub struct Apparatus {
    /// Plate heights, inches.
    pub heights_in: Vec<f64>,
    /// LEDs in use (ids 0..400).
    pub led_ids: Vec<u16>,
    /// Record low LED power up to this height (None: high power only).
    pub low_power_max_height_in: Option<f64>,
    /// Samples per LED (100 in section IV.D.2).
    pub samples_per_led: u32,
    /// High-power P0, model units.
    pub p0_high: f64,
    /// Modulation frequency.
    pub frequency: FrequencyId,
    /// Levels scanned at each height.
    pub levels: Vec<SensitivityLevel>,
    /// Noise multiplier on eqs 5.2 and 5.6-5.8 (1 = Table XIV literally).
    pub noise_scale: f64,
    /// Whether each (height, power) scan is a new power-cycle session with an eq 5.9 shift.
    pub power_cycle_shifts: bool,
    /// Points whose noiseless intensity is below this are not recorded (sensor detection
    /// floor, our choice).
    pub min_intensity_raw: f64,
}

impl Apparatus {
    /// The full CTA of section IV.D: 400 LEDs, 18 heights, 100 samples, all four levels.
    pub fn cta() -> Self {
        Self {
            heights_in: CTA_HEIGHTS_IN.to_vec(),
            led_ids: (0..CTA_LEDS).collect(),
            low_power_max_height_in: Some(LOW_POWER_MAX_HEIGHT_IN),
            samples_per_led: 100,
            p0_high: P0_HIGH,
            frequency: F_2070,
            levels: SensitivityLevel::ALL.to_vec(),
            noise_scale: 1.0,
            power_cycle_shifts: true,
            min_intensity_raw: 100.0,
        }
    }

    /// A smaller apparatus for tests: every `led_step`-th LED along both grid axes and every
    /// `height_step`-th height (always keeping the lowest and highest).
    pub fn subsampled(led_step: u16, height_step: usize) -> Self {
        let mut a = Self::cta();
        let step = led_step.max(1);
        a.led_ids = (0..CTA_LEDS)
            .filter(|&id| {
                let [x, y, _] = led_position_in(id, 1.0).unwrap_or([0.0; 3]);
                let (ix, iy) = ((x + 9.5) as u16, (y + 9.5) as u16);
                ix % step == 0 && iy % step == 0
            })
            .collect();
        let hs = height_step.max(1);
        let n = CTA_HEIGHTS_IN.len();
        a.heights_in = CTA_HEIGHTS_IN
            .iter()
            .enumerate()
            .filter(|(i, _)| i % hs == 0 || *i == n - 1)
            .map(|(_, h)| *h)
            .collect();
        a
    }

    /// The (height, power) scans in session order.
    pub fn scans(&self) -> Vec<(f64, LedPower)> {
        let mut out = Vec::new();
        for &h in &self.heights_in {
            out.push((h, LedPower::High));
            if self.low_power_max_height_in.is_some_and(|max| h <= max) {
                out.push((h, LedPower::Low));
            }
        }
        out
    }
}

/// 2070 Hz, Table XXV index 0: the frequency of the vertical scan (section IV.D.2).
pub const F_2070: FrequencyId = match FrequencyId::new(0) {
    Some(f) => f,
    None => panic!("Table XXV has 40 entries"),
};

/// One power-cycle shift (eq 5.9): raw X, Y offsets and an intensity factor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SessionShift {
    /// X shift, raw units.
    pub dx_raw: f64,
    /// Y shift, raw units.
    pub dy_raw: f64,
    /// Intensity factor.
    pub i_factor: f64,
}

/// A standard normal draw (rand_distr's ziggurat; deterministic for a seeded generator).
pub fn standard_normal(rng: &mut ChaCha20Rng) -> f64 {
    rng.sample(StandardNormal)
}

/// The simulated data set: the rows and the truth behind them.
#[derive(Clone, Debug, PartialEq)]
pub struct Simulation {
    /// CSV rows (raw samples or means, see [`simulate`]).
    pub rows: Vec<CtaRow>,
    /// Shift of each session (index = session id).
    pub shifts: Vec<SessionShift>,
    /// Points not recorded (saturated, too dim, outside the i16 range, or no signal).
    pub skipped: usize,
}

/// Simulates the CTA for `unit`. With `raw`, every sample is a row (720,000 rows per level
/// for the full CTA); otherwise one mean row per LED with its sample statistics.
pub fn simulate(unit: &UnitCalibration, app: &Apparatus, seed: u64, raw: bool) -> Simulation {
    let mut rng = ChaCha20Rng::seed_from_u64(seed);
    let scans = app.scans();
    let shifts: Vec<SessionShift> = scans
        .iter()
        .map(|_| {
            if app.power_cycle_shifts {
                SessionShift {
                    dx_raw: noise::SIGMA_XBIAS_RAW * standard_normal(&mut rng),
                    dy_raw: noise::SIGMA_YBIAS_RAW * standard_normal(&mut rng),
                    i_factor: 1.0 + noise::K_SIGMA_B * standard_normal(&mut rng),
                }
            } else {
                SessionShift {
                    dx_raw: 0.0,
                    dy_raw: 0.0,
                    i_factor: 1.0,
                }
            }
        })
        .collect();
    let n = app.samples_per_led.max(1) as usize;
    let mut rows = Vec::with_capacity(if raw { 1 } else { 0 });
    let mut skipped = 0;
    let led = LedEmitter::facing_sensor(1.0);
    for (session, (&(height, power), shift)) in scans.iter().zip(&shifts).enumerate() {
        let p0 = match power {
            LedPower::High => app.p0_high,
            LedPower::Low => app.p0_high / HIGH_LOW_RATIO,
        };
        let led = LedEmitter { power: p0, ..led };
        for &level in &app.levels {
            let table = unit.table(level);
            let sat = noise::saturation_intensity_raw(level);
            for &id in &app.led_ids {
                let Some(pos) = led_position_in(id, height) else {
                    continue;
                };
                let Some(mean) = shifted_mean(table, &pos, &led, shift) else {
                    skipped += 1;
                    continue;
                };
                if mean.i > sat
                    || mean.i < app.min_intensity_raw
                    || mean.x.abs() >= 32767.0
                    || mean.y.abs() >= 32767.0
                {
                    skipped += 1;
                    continue;
                }
                let base = CtaRow {
                    session: session as u32,
                    level,
                    height_in: height,
                    led_id: id,
                    led_n_in: pos,
                    power,
                    led_p0: p0,
                    frequency: app.frequency,
                    autocal: false,
                    count: 1,
                    xyi_raw: [0.0; 3],
                    std_raw: None,
                    xy_corr: None,
                };
                let mut acc = Moments::default();
                for _ in 0..n {
                    let z = [
                        standard_normal(&mut rng),
                        standard_normal(&mut rng),
                        standard_normal(&mut rng),
                    ];
                    let s = noise::sample_xyi(level, &mean, app.noise_scale, z);
                    // The sensor reports integers: X, Y as i16, I as u16 (section IV.B).
                    let q = [
                        s.x.round().clamp(-32768.0, 32767.0),
                        s.y.round().clamp(-32768.0, 32767.0),
                        s.i.round().clamp(0.0, 65535.0),
                    ];
                    if raw {
                        rows.push(CtaRow { xyi_raw: q, ..base });
                    } else {
                        acc.push(q);
                    }
                }
                if !raw {
                    rows.push(acc.row(base));
                }
            }
        }
    }
    Simulation {
        rows,
        shifts,
        skipped,
    }
}

/// The noiseless reading of one LED with its session's power-cycle shift applied.
fn shifted_mean(
    table: &CalibrationTable,
    pos: &[f64; 3],
    led: &LedEmitter,
    shift: &SessionShift,
) -> Option<RawXyi> {
    let m = forward_in(table, &Vector3::new(pos[0], pos[1], pos[2]), led).ok()?;
    Some(RawXyi {
        x: m.x + shift.dx_raw,
        y: m.y + shift.dy_raw,
        i: m.i * shift.i_factor,
    })
}

/// Welford accumulation of X, Y, I and the X/Y co-moment.
#[derive(Default)]
struct Moments {
    n: f64,
    mean: [f64; 3],
    m2: [f64; 3],
    cxy: f64,
}

impl Moments {
    fn push(&mut self, v: [f64; 3]) {
        self.n += 1.0;
        let dx_old = v[0] - self.mean[0];
        for ((&vk, mean), m2) in v.iter().zip(&mut self.mean).zip(&mut self.m2) {
            let d = vk - *mean;
            *mean += d / self.n;
            *m2 += d * (vk - *mean);
        }
        self.cxy += dx_old * (v[1] - self.mean[1]);
    }

    fn row(&self, base: CtaRow) -> CtaRow {
        let k = if self.n > 1.0 {
            1.0 / (self.n - 1.0)
        } else {
            0.0
        };
        let sd = [
            (self.m2[0] * k).sqrt(),
            (self.m2[1] * k).sqrt(),
            (self.m2[2] * k).sqrt(),
        ];
        let corr = if sd[0] > 0.0 && sd[1] > 0.0 {
            (self.cxy * k / (sd[0] * sd[1])).clamp(-1.0, 1.0)
        } else {
            0.0
        };
        let multi = self.n > 1.0;
        CtaRow {
            count: self.n as u32,
            xyi_raw: self.mean,
            std_raw: multi.then_some(sd),
            xy_corr: multi.then_some(corr),
            ..base
        }
    }
}

/// A unit whose parameters differ from Appendix B, for the end-to-end calibration test:
/// one set of standard-normal draws (seeded) applied to every level, so the unit's
/// geometry (cell normals) moves consistently. Per unit of `scale` (1-sigma): epsilon
/// +- 0.005, s_I x(1 +- 1 %), g x(1 +- 1 %), phi and rho +- 0.005 rad, beta_1..5
/// x(1 +- 2 %), o x(1 +- 2 %), I_scale x(1 +- 2 %); the cell positions d (measured, Table
/// XXIII) stay. Scale 1 moves the outputs by of order 1,000 raw units RMS over the CTA
/// (seed 7, level 2: 1,315), ten times Table XVII's model residual; a smaller scale gives a
/// unit closer to Appendix B.
/// The draws are clamped to 3 sigma so any `scale <= 1` passes `validate`.
pub fn perturbed_unit(seed: u64, scale: f64) -> UnitCalibration {
    let mut rng = ChaCha20Rng::seed_from_u64(seed ^ 0x6361_6c69_6272_6174);
    let mut draw = || standard_normal(&mut rng).clamp(-3.0, 3.0) * scale;
    let d_eps: [f64; 4] = core::array::from_fn(|_| draw());
    let d_s: [f64; 4] = core::array::from_fn(|_| draw());
    let d_g: [f64; 4] = core::array::from_fn(|_| draw());
    let d_phi: [f64; 4] = core::array::from_fn(|_| draw());
    let d_rho: [f64; 4] = core::array::from_fn(|_| draw());
    let d_beta: [f64; 6] = core::array::from_fn(|_| draw());
    let d_o = draw();
    let d_iscale = draw();
    let mut unit = UnitCalibration::appendix_b();
    for t in &mut unit.tables {
        for k in 0..4 {
            t.epsilon[k] += 0.005 * d_eps[k];
            t.s_i[k] *= 1.0 + 0.01 * d_s[k];
            if k > 0 {
                t.g[k] *= 1.0 + 0.01 * d_g[k];
            }
            t.phi_rad[k] += 0.005 * d_phi[k];
            t.rho_rad[k] += 0.005 * d_rho[k];
        }
        for (b, d) in t.beta.iter_mut().zip(&d_beta).skip(1) {
            *b *= 1.0 + 0.02 * d;
        }
        t.o *= 1.0 + 0.02 * d_o;
        t.i_scale *= 1.0 + 0.02 * d_iscale;
    }
    unit
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn led_grid_is_the_cta() {
        let mut xs = std::collections::BTreeSet::new();
        for id in 0..CTA_LEDS {
            let p = led_position_in(id, 7.5).unwrap();
            assert!(p[0].abs() <= 9.5 && p[1].abs() <= 9.5 && p[2] == 7.5);
            xs.insert(((p[0] * 2.0) as i32, (p[1] * 2.0) as i32));
        }
        assert_eq!(xs.len(), 400, "400 distinct grid positions");
        assert!(led_position_in(400, 1.0).is_none());
        assert_eq!(CTA_HEIGHTS_IN.len(), 18);
        assert_eq!(CTA_HEIGHTS_IN[0], 5.5);
        assert_eq!(CTA_HEIGHTS_IN[17], 30.5);
        assert_eq!(Apparatus::subsampled(2, 1).led_ids.len(), 100);
        // 18 high-power scans plus 11 low-power scans (5.5 .. 15.5 in).
        assert_eq!(Apparatus::cta().scans().len(), 29);
    }

    #[test]
    fn perturbed_unit_differs_and_validates() {
        let u = perturbed_unit(3, 1.0);
        assert!(u.validate().is_ok());
        assert_ne!(u, UnitCalibration::appendix_b());
        assert_eq!(perturbed_unit(3, 1.0), u, "deterministic");
        assert_eq!(perturbed_unit(3, 0.0), UnitCalibration::appendix_b());
    }

    /// Mean rows carry 100-sample statistics whose spread matches eq 5.6 / 5.7.
    #[test]
    fn simulated_noise_matches_eq_5_6() {
        let mut app = Apparatus::subsampled(4, 6);
        app.levels = vec![SensitivityLevel::L3];
        app.power_cycle_shifts = false;
        let unit = UnitCalibration::appendix_b();
        let sim = simulate(&unit, &app, 11, false);
        assert!(!sim.rows.is_empty());
        let mut ratio_sum = 0.0;
        for r in &sim.rows {
            let sd = r.std_raw.unwrap();
            let mean = RawXyi {
                x: r.xyi_raw[0],
                y: r.xyi_raw[1],
                i: r.xyi_raw[2],
            };
            let cov = noise::xy_covariance_raw(SensitivityLevel::L3, &mean);
            ratio_sum += sd[0] / cov[(0, 0)].sqrt();
            assert_eq!(r.count, 100);
        }
        let ratio = ratio_sum / sim.rows.len() as f64;
        assert!(
            (ratio - 1.0).abs() < 0.05,
            "sample/model X sigma ratio {ratio}"
        );
    }
}
