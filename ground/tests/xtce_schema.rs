//! The XTCE export against OMG's XTCE 1.2 schema (`SpaceSystemV1.2.xsd`, as the Yamcs
//! repository ships it, with a local `xml.xsd` beside it so no network is needed), checked
//! with xmllint; and what a ground system needs from it: telecommands with typed, ranged
//! arguments, enumerations and units.
//!
//! The schema lives in `shared/xtce/` beside the repository (`../shared` from its root).
//! When xmllint (Debian: libxml2-utils) or the schema is missing the schema check says so
//! on stderr and passes; CI has both.

use std::path::PathBuf;
use std::process::Command;

use ground::export::Format;

fn schema() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/xtce/SpaceSystemV1.2.xsd")
}

#[test]
fn xtce_export_is_valid_against_the_xtce_1_2_schema() {
    let xsd = schema();
    let have_xmllint = Command::new("xmllint").arg("--version").output().is_ok();
    if !have_xmllint || !xsd.exists() {
        eprintln!("skipped: xmllint or {} missing", xsd.display());
        return;
    }
    let path = std::env::temp_dir().join(format!("relnav_xtce_{}.xml", std::process::id()));
    std::fs::write(&path, Format::Xtce.generate()).unwrap();
    let out = Command::new("xmllint")
        .args(["--nonet", "--noout", "--schema"])
        .arg(&xsd)
        .arg(&path)
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "xmllint: {e}");
    assert!(e.contains("validates"), "{e}");
    std::fs::remove_file(&path).ok();
}

#[test]
fn xtce_has_commands_enumerations_and_units() {
    let x = Format::Xtce.generate();
    assert_eq!(
        x.matches("<MetaCommand ").count(),
        telemetry::tc::COMMANDS.len()
    );
    // Names follow the schema's NameType: no dots in names or references.
    for attr in ["name=\"", "parameterRef=\"", "argumentRef=\"", "TypeRef=\""] {
        for piece in x.split(attr).skip(1) {
            let value = &piece[..piece.find('"').unwrap()];
            assert!(!value.contains('.'), "{attr}{value}");
        }
    }
    assert!(x.contains("<EnumeratedArgumentType name=\"SetMode_mode_t\""));
    assert!(x.contains("<Enumeration value=\"5\" label=\"Fault\"/>"));
    assert!(x.contains("<Enumeration value=\"261\" label=\"health.SensorSilent\"/>"));
    assert!(x.contains("<Enumeration value=\"12\" label=\"TableRejected\"/>"));
    assert!(x.contains("<UnitSet><Unit>m</Unit></UnitSet>"));
    assert!(x.contains("<ValidRange minInclusive=\"2\" maxInclusive=\"5\"/>"));
    // SetMode: APID 0x080 TC header, code 0x06 after the header.
    assert!(
        x.contains("<FixedValueEntry name=\"ccsds_id\" binaryValue=\"1880\" sizeInBits=\"16\"/>")
    );
    assert!(
        x.contains("<FixedValueEntry name=\"command_code\" binaryValue=\"06\" sizeInBits=\"8\"/>")
    );
    let mav = Format::MavlinkXml.generate();
    assert!(mav.contains("<enum name=\"RELNAV_EVENT\">"));
    assert!(mav.contains("name=\"RELNAV_EVENT_HEALTH_SENSOR_SILENT\""));
    assert!(mav.contains("name=\"mode\" enum=\"RELNAV_MODE\""));
}
