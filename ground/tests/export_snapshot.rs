//! Snapshot tests of the generated packet definitions: the committed files in `ground/defs/`
//! must equal what the catalog generates. Regenerate with `UPDATE_SNAPSHOTS=1 cargo test -p ground`.

use ground::export::Format;
use std::path::PathBuf;

fn check(f: Format) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("defs")
        .join(f.file_name());
    let generated = f.generate();
    if std::env::var_os("UPDATE_SNAPSHOTS").is_some() {
        std::fs::write(&path, &generated).unwrap();
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "{} is out of date with the catalog: run UPDATE_SNAPSHOTS=1 cargo test -p ground",
        path.display()
    );
}

#[test]
fn mavlink_dialect_snapshot() {
    check(Format::MavlinkXml);
}

#[test]
fn xtce_snapshot() {
    check(Format::Xtce);
}

#[test]
fn ccsdspy_snapshot() {
    check(Format::Ccsdspy);
}

#[test]
fn exports_cover_every_message_and_field() {
    let xml = Format::MavlinkXml.generate();
    let xtce = Format::Xtce.generate();
    let py = Format::Ccsdspy.generate();
    for d in telemetry::CATALOG {
        assert!(xml.contains(&format!(
            "<message id=\"{}\" name=\"{}\">",
            d.msg_id, d.mavlink_name
        )));
        assert!(xtce.contains(&format!("value=\"{}\"", d.apid)));
        assert!(py.contains(&format!("0x{:03X}:", d.apid)));
        for f in d.fields {
            assert!(xml.contains(&format!("name=\"{}\"", f.name)));
            assert!(xtce.contains(&format!("parameterRef=\"{}_{}\"", d.name, f.name)));
        }
    }
    // Balanced tags (a cheap well-formedness check; the Python test parses them fully).
    assert_eq!(
        xml.matches("<message ").count(),
        xml.matches("</message>").count()
    );
    assert_eq!(
        xtce.matches("<xtce:SequenceContainer").count(),
        xtce.matches("</xtce:SequenceContainer>").count()
    );
}

#[test]
fn docs_catalog_section_is_generated() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../docs/telemetry.md");
    let doc = std::fs::read_to_string(&path).unwrap();
    let (begin, end) = ("<!-- catalog:begin -->\n", "<!-- catalog:end -->");
    let (head, rest) = doc.split_once(begin).expect("begin marker");
    let (_, tail) = rest.split_once(end).expect("end marker");
    let generated = ground::export::catalog_markdown();
    let want = format!("{head}{begin}{generated}{end}{tail}");
    if std::env::var_os("UPDATE_SNAPSHOTS").is_some() {
        std::fs::write(&path, &want).unwrap();
    }
    assert!(
        std::fs::read_to_string(&path).unwrap() == want,
        "docs/telemetry.md catalog is out of date: run UPDATE_SNAPSHOTS=1 cargo test -p ground"
    );
}
