//! `fsw-app sil merge`'s input, shard `campaign.json` files: any bytes through serde_json
//! into `CampaignReport` and the merge never panic, and a merge is a set union: merging a
//! report with itself changes nothing, merging twice is merging once, runs come out sorted
//! by seed without duplicates, and the pass count and fraction agree with the runs.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sil::CampaignReport;
use std::sync::atomic::AtomicBool;

static MERGED: AtomicBool = AtomicBool::new(false);

fuzz_target!(|data: &[u8]| {
    relnav_fuzz::exec();
    let Ok(part) = serde_json::from_slice::<CampaignReport>(data) else {
        return;
    };
    let Ok(once) = CampaignReport::merge(std::slice::from_ref(&part)) else {
        return;
    };
    relnav_fuzz::milestone("campaign merged", &MERGED);
    let twice = CampaignReport::merge(&[part.clone(), part]).expect("same scenario");
    assert_eq!(
        twice.runs, once.runs,
        "a report merged with itself gained runs"
    );
    let again = CampaignReport::merge(std::slice::from_ref(&once)).expect("merges");
    assert_eq!(again.runs, once.runs);
    assert!(
        once.runs.windows(2).all(|w| w[0].seed < w[1].seed),
        "runs not sorted and unique"
    );
    let passed = once.runs.iter().filter(|r| r.pass).count() as u64;
    assert_eq!(once.passed, passed);
    if once.runs.is_empty() {
        assert!(once.pass_fraction.is_nan());
    } else {
        assert_eq!(once.pass_fraction, passed as f64 / once.runs.len() as f64);
    }
});
