//! SIL speed (issue 8): the case study in multiples of real time on one core, and a
//! 200-run docking campaign on the machine's cores with rayon.
//!
//! A `harness = false` bench that prints its figures (a criterion sample of a 0.2 s run
//! tells less than the min and median of a few whole runs):
//!
//! ```sh
//! cargo bench -p sil --bench sil_speed                     # both
//! cargo bench -p sil --bench sil_speed -- case-study       # case study only
//! cargo bench -p sil --bench sil_speed -- campaign --runs 200 --threads 2
//! ```
//!
//! It also prints an FNV-1a fingerprint of the case study's telemetry bytes, and
//! `-- hashes` prints those of every shipped scenario, so a performance change can be
//! checked for byte-identical output (same seed, same bytes).

use sil::backend::FswBackend;
use sil::{run_campaign, run_scenario_with, shard_seeds, Framing, Scenario};
use std::path::PathBuf;
use std::time::Instant;

fn scenario(name: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios")
        .join(format!("{name}.toml"));
    Scenario::from_file(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// FNV-1a, 64 bit: a fingerprint of the telemetry bytes (not a security hash).
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

struct Args {
    filters: Vec<String>,
    reps: usize,
    runs: u64,
    threads: usize,
}

fn parse_args() -> Args {
    let mut a = Args {
        filters: Vec::new(),
        reps: 7,
        runs: 200,
        threads: 2,
    };
    let mut it = std::env::args().skip(1);
    while let Some(s) = it.next() {
        let mut num = |what: &str| -> u64 {
            it.next()
                .and_then(|v| v.parse().ok())
                .unwrap_or_else(|| panic!("{what} needs a number"))
        };
        match s.as_str() {
            "--reps" => a.reps = num("--reps").max(1) as usize,
            "--runs" => a.runs = num("--runs").max(1),
            "--threads" => a.threads = num("--threads").max(1) as usize,
            // cargo bench passes --bench; criterion-style flags are ignored here.
            x if x.starts_with("--") => {}
            x => a.filters.push(x.to_string()),
        }
    }
    a
}

fn wanted(a: &Args, name: &str) -> bool {
    a.filters.is_empty() || a.filters.iter().any(|f| name.contains(f.as_str()))
}

fn case_study(a: &Args) {
    let s = scenario("case-study");
    let backend = FswBackend::default();
    let mut walls = Vec::with_capacity(a.reps);
    let mut hash = None;
    for _ in 0..a.reps {
        let t0 = Instant::now();
        let out = run_scenario_with(&backend, &s, s.seed, Framing::Ccsds).expect("case study");
        walls.push(t0.elapsed().as_secs_f64());
        let h = fnv1a(&out.telemetry);
        assert!(
            hash.is_none_or(|p| p == h),
            "telemetry differs between runs"
        );
        hash = Some(h);
        std::hint::black_box(&out);
    }
    walls.sort_by(f64::total_cmp);
    let min = walls[0];
    let median = walls[walls.len() / 2];
    println!(
        "sil/case-study: {:.0} s simulated, {} runs on one core: min {:.1} ms ({:.0}x real \
         time), median {:.1} ms ({:.0}x); telemetry fnv1a {:016x}",
        s.duration_s,
        walls.len(),
        min * 1e3,
        s.duration_s / min,
        median * 1e3,
        s.duration_s / median,
        hash.unwrap_or(0)
    );
}

fn campaign(a: &Args) {
    let s = scenario("docking");
    let backend = FswBackend::default();
    let seeds = shard_seeds(s.seed, a.runs, 0, 1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.threads)
        .build()
        .expect("thread pool");
    let t0 = Instant::now();
    let report = pool
        .install(|| run_campaign(&backend, &s, &seeds, Framing::Ccsds, &|_, _| {}))
        .expect("campaign");
    let wall = t0.elapsed().as_secs_f64();
    println!(
        "sil/docking-campaign: {} runs x {:.0} s on {} threads in {:.1} s ({:.2} s per run \
         per thread, {:.0}x real time per thread); {} passed ({:.1} %)",
        seeds.len(),
        s.duration_s,
        a.threads,
        wall,
        wall * a.threads as f64 / seeds.len() as f64,
        s.duration_s * seeds.len() as f64 / (wall * a.threads as f64),
        report.passed,
        100.0 * report.pass_fraction
    );
}

/// `-- hashes`: the telemetry fingerprint of every shipped scenario at its own seed, both
/// framings (run it before and after a performance change: the lines must not change).
fn hashes() {
    let backend = FswBackend::default();
    for name in [
        "case-study",
        "docking",
        "power-cycles",
        "dropouts",
        "tumbling",
    ] {
        let s = scenario(name);
        for framing in [Framing::Ccsds, Framing::Mavlink] {
            let out = run_scenario_with(&backend, &s, s.seed, framing).expect(name);
            println!(
                "sil/hash {name} seed {} {framing:?}: {} bytes, fnv1a {:016x}",
                s.seed,
                out.telemetry.len(),
                fnv1a(&out.telemetry)
            );
        }
    }
}

fn main() {
    let a = parse_args();
    if a.filters.iter().any(|f| f == "hashes") {
        hashes();
        return;
    }
    if wanted(&a, "case-study") {
        case_study(&a);
    }
    if wanted(&a, "docking-campaign") {
        campaign(&a);
    }
}
