//! Writes the committed seed corpora (`fuzz/seeds/<target>/`) from real streams, so each
//! byte-level target starts from what its input surface really carries:
//!
//! - `decode_stream`: SIL telemetry of the case study (CCSDS and MAVLink) in 4 KiB pieces,
//!   and a whole calibration upload as telecommand packets;
//! - `parser`: the sensor-to-app and app-to-sensor bytes of the whole app configuring two
//!   emulated sensors and streaming (the `app` harness with a clean link);
//! - `table_file`: the Appendix B table file (and a truncated one);
//! - `scenario`: the shipped scenarios;
//! - `cta_csv`: a CTA CSV file written by `calibration_fit::csv::write_csv`;
//! - `campaign_json`: two shard reports of a short case-study campaign.
//!
//! The structure-aware targets (`telecommand`, `upload`, `driver`, `emulator`, `app`) take
//! `arbitrary` choices, not wire bytes: their seeds are a minimised corpus of a short run
//! (`cargo fuzz cmin`), see docs/fuzzing.md.
//!
//! Run from `fuzz/`: `cargo run --release --example gen_seeds` (deterministic: the same
//! seeds every time).

use relnav_fuzz::harness::{run, upload_packets, Script};
use std::fs;
use std::path::Path;

fn write(target: &str, name: &str, bytes: &[u8]) {
    let dir = Path::new("seeds").join(target);
    fs::create_dir_all(&dir).expect("seeds directory");
    fs::write(dir.join(name), bytes).expect("seed file");
}

fn telemetry() {
    let text = include_str!("../../scenarios/case-study.toml");
    let mut s = sil::Scenario::from_toml_str(text).expect("case study");
    s.duration_s = 30.0;
    for (framing, name) in [
        (sil::Framing::Ccsds, "ccsds"),
        (sil::Framing::Mavlink, "mavlink"),
    ] {
        let out = sil::run_scenario_with(&sil::backend::FswBackend::default(), &s, s.seed, framing)
            .expect("SIL run");
        // Pieces from the start (boot, configuration, acquisition) and from steady state.
        for (k, piece) in out
            .telemetry
            .chunks(4096)
            .enumerate()
            .filter(|(k, _)| k % 8 == 0)
            .take(6)
        {
            // The target's first four bytes are the ground decoder's chunk sizes.
            let mut seed = vec![61, 200, 7, 255];
            seed.extend_from_slice(piece);
            write("decode_stream", &format!("{name}-{k:03}"), &seed);
        }
    }
    let mut tcs = vec![13, 100, 1, 255];
    for p in upload_packets(0) {
        tcs.extend_from_slice(&p);
    }
    write("decode_stream", "ccsds-upload", &tcs);
}

fn sensor_links() {
    let script = Script {
        warmup: 255,
        actions: Vec::new(),
        seed: 1,
        mavlink: false,
    };
    let out = run(&script, true);
    assert!(out.tracked, "the clean case study reaches Track");
    for (i, bytes) in out.sensor_bytes.iter().enumerate() {
        for (k, piece) in bytes.chunks(1024).enumerate().take(4) {
            write("parser", &format!("sensor{i}-to-app-{k}"), piece);
        }
    }
    for (i, bytes) in out.command_bytes.iter().enumerate() {
        write(
            "parser",
            &format!("app-to-sensor{i}"),
            &bytes[..bytes.len().min(2048)],
        );
    }
}

fn tables() {
    use northstar_model::table_file::{encode, UnitTableFile, MAX_FILE_LEN};
    let file = UnitTableFile::unfitted(7, northstar_model::UnitCalibration::appendix_b());
    let mut bytes = [0u8; MAX_FILE_LEN];
    let n = encode(&file, &mut bytes).expect("encodes");
    // First byte below 0x80: the target reads the rest as a raw file.
    let mut seed = vec![0u8];
    seed.extend_from_slice(&bytes[..n]);
    write("table_file", "appendix-b", &seed);
    write("table_file", "appendix-b-truncated", &seed[..n / 2]);
}

fn scenarios() {
    for entry in fs::read_dir("../scenarios").expect("scenarios") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "toml") {
            let name = path
                .file_name()
                .expect("name")
                .to_string_lossy()
                .into_owned();
            write("scenario", &name, &fs::read(&path).expect("scenario file"));
        }
    }
}

fn cta_csv() {
    use calibration_fit::csv::{write_csv, CtaRow, LedPower};
    let rows: Vec<CtaRow> = (0..6u16)
        .map(|k| CtaRow {
            session: u32::from(k / 3),
            level: nav_types::SensitivityLevel::ALL[usize::from(k % 4)],
            height_in: 10.0 + f64::from(k),
            led_id: k * 37,
            led_n_in: [f64::from(k) - 2.5, 1.25, 10.0],
            power: if k % 2 == 0 {
                LedPower::High
            } else {
                LedPower::Low
            },
            led_p0: 6.5e5,
            frequency: nav_types::FrequencyId::new(k as u8).expect("id"),
            autocal: k == 1,
            count: if k < 3 { 1 } else { 50 },
            xyi_raw: [120.5 * f64::from(k), -40.25, 5000.0],
            std_raw: (k >= 3).then_some([46.5, 50.3, 12.0]),
            xy_corr: (k >= 4).then_some(0.1),
        })
        .collect();
    let mut out = Vec::new();
    write_csv(&mut out, &rows).expect("writes");
    write("cta_csv", "six-rows.csv", &out);
}

fn campaign_json() {
    let text = include_str!("../../scenarios/case-study.toml");
    let mut s = sil::Scenario::from_toml_str(text).expect("case study");
    s.duration_s = 20.0;
    let backend = sil::backend::FswBackend::default();
    for (name, seeds) in [("shard-0", vec![1, 3]), ("shard-1", vec![2])] {
        let c = sil::run_campaign(&backend, &s, &seeds, sil::Framing::Ccsds, &|_, _| {})
            .expect("campaign");
        let json = serde_json::to_string_pretty(&c).expect("serialises");
        write("campaign_json", &format!("{name}.json"), json.as_bytes());
    }
}

fn main() {
    cta_csv();
    campaign_json();
    telemetry();
    sensor_links();
    tables();
    scenarios();
    println!("seeds written under fuzz/seeds/");
}
