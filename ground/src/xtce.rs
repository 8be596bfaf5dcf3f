//! The XTCE 1.2 space system (OMG SpaceSystem schema, namespace
//! `http://www.omg.org/spec/XTCE/20180204`) generated from the catalog: what Yamcs or OpenC3
//! load to decode the telemetry and build the telecommands.
//!
//! - Names follow the schema's NameType (no `.`): a parameter is `Message_field`, its type
//!   `Message_field_t` (one type per field, so each carries its own unit and, for a code
//!   field, its enumeration from [`crate::names`]).
//! - Telemetry: an abstract `CCSDSPacket` container (primary header and CUC, big-endian),
//!   then one container per message restricted on `ccsds_apid` and `ccsds_type = 0`,
//!   payload little-endian, ending with the packet's CRC-16.
//! - Telecommands: one `MetaCommand` per command whose container holds the whole packet:
//!   the fixed header values (version 0, TC, secondary header, APID 0x080, unsegmented, the
//!   command's packet data length), the sequence count as an argument, the command code and
//!   spare byte, the typed and ranged arguments, and a 16-bit CRC slot. The ground system
//!   fills the CRC-16/CCITT-FALSE over the packet (a Yamcs or OpenC3 post-processor); XTCE
//!   1.2 has no entry that computes it.

use std::fmt::Write as _;

use telemetry::ccsds::PRIMARY_HEADER_LEN;
use telemetry::tc::{CommandDef, COMMANDS, TC_OVERHEAD};
use telemetry::wire::{Field, WireType};
use telemetry::{CATALOG, DEFAULT_TC_APID};

use crate::names::{enumeration, field_codes};

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The data encoding of a wire type (little-endian payload).
fn encoding(ty: WireType) -> String {
    let bits = ty.size() * 8;
    let order = if ty.size() > 1 {
        " byteOrder=\"leastSignificantByteFirst\""
    } else {
        ""
    };
    match ty.kind() {
        "float" => {
            format!("<FloatDataEncoding sizeInBits=\"{bits}\" encoding=\"IEEE754_1985\"{order}/>")
        }
        "int" => format!(
            "<IntegerDataEncoding sizeInBits=\"{bits}\" encoding=\"twosComplement\"{order}/>"
        ),
        _ => format!("<IntegerDataEncoding sizeInBits=\"{bits}\" encoding=\"unsigned\"{order}/>"),
    }
}

fn unit_set(unit: &str) -> String {
    if unit.is_empty() {
        String::new()
    } else {
        format!("<UnitSet><Unit>{}</Unit></UnitSet>", esc(unit))
    }
}

/// The element type of a field: `Parameter` or `Argument` flavour, with its unit, its
/// enumeration for a code field, and (arguments) its valid range.
fn scalar_type(kind: &str, owner: &str, f: &Field, range: Option<(i64, i64)>) -> String {
    let name = format!("{owner}_{}_t", f.name);
    let desc = esc(f.description);
    let (units, enc) = (unit_set(f.unit), encoding(f.ty));
    let bits = f.ty.size() * 8;
    if let Some(list) = field_codes(owner, f.name).filter(|_| !f.is_array) {
        let items: String = enumeration(list)
            .into_iter()
            .map(|(v, l)| format!("<Enumeration value=\"{v}\" label=\"{}\"/>", esc(&l)))
            .collect();
        return format!(
            "<Enumerated{kind}Type name=\"{name}\" shortDescription=\"{desc}\">{units}{enc}<EnumerationList>{items}</EnumerationList></Enumerated{kind}Type>"
        );
    }
    if f.ty.kind() == "float" {
        return format!(
            "<Float{kind}Type name=\"{name}\" shortDescription=\"{desc}\" sizeInBits=\"{bits}\">{units}{enc}</Float{kind}Type>"
        );
    }
    let signed = f.ty.kind() == "int";
    let valid = match (kind, range) {
        ("Argument", Some((lo, hi))) => format!(
            "<ValidRangeSet><ValidRange minInclusive=\"{lo}\" maxInclusive=\"{hi}\"/></ValidRangeSet>"
        ),
        _ => String::new(),
    };
    format!(
        "<Integer{kind}Type name=\"{name}\" shortDescription=\"{desc}\" signed=\"{signed}\" sizeInBits=\"{bits}\">{units}{enc}{valid}</Integer{kind}Type>"
    )
}

/// The array type of an array field, over its element type.
fn array_type(kind: &str, owner: &str, f: &Field) -> String {
    format!(
        "<Array{kind}Type name=\"{owner}_{n}_a\" arrayTypeRef=\"{owner}_{n}_t\"><DimensionList><Dimension><StartingIndex><FixedValue>0</FixedValue></StartingIndex><EndingIndex><FixedValue>{e}</FixedValue></EndingIndex></Dimension></DimensionList></Array{kind}Type>",
        n = f.name,
        e = f.count - 1
    )
}

/// The type reference of a field (its array type for an array).
fn type_ref(owner: &str, f: &Field) -> String {
    let suffix = if f.is_array { "a" } else { "t" };
    format!("{owner}_{}_{suffix}", f.name)
}

/// The header parameters: (name, bits); big-endian unsigned.
const TM_HEADER: [(&str, u32); 9] = [
    ("ccsds_version", 3),
    ("ccsds_type", 1),
    ("ccsds_sec_hdr_flag", 1),
    ("ccsds_apid", 11),
    ("ccsds_seq_flags", 2),
    ("ccsds_seq_count", 14),
    ("ccsds_length", 16),
    ("cuc_coarse", 32),
    ("cuc_fine", 16),
];

fn header_type(bits: u32) -> String {
    format!(
        "<IntegerParameterType name=\"be_u{bits}\" signed=\"false\" sizeInBits=\"{bits}\"><IntegerDataEncoding sizeInBits=\"{bits}\" encoding=\"unsigned\"/></IntegerParameterType>"
    )
}

fn telemetry_metadata(s: &mut String) {
    s.push_str("  <TelemetryMetaData>\n    <ParameterTypeSet>\n");
    for bits in [1u32, 2, 3, 11, 14, 16, 32] {
        let _ = writeln!(s, "      {}", header_type(bits));
    }
    for d in CATALOG {
        for f in d.fields {
            let _ = writeln!(s, "      {}", scalar_type("Parameter", d.name, f, None));
            if f.is_array {
                let _ = writeln!(s, "      {}", array_type("Parameter", d.name, f));
            }
        }
    }
    s.push_str("    </ParameterTypeSet>\n    <ParameterSet>\n");
    for (name, bits) in TM_HEADER {
        let _ = writeln!(
            s,
            "      <Parameter name=\"{name}\" parameterTypeRef=\"be_u{bits}\"/>"
        );
    }
    s.push_str("      <Parameter name=\"crc\" parameterTypeRef=\"be_u16\" shortDescription=\"CRC-16/CCITT-FALSE of the packet\"/>\n");
    for d in CATALOG {
        for f in d.fields {
            let _ = writeln!(
                s,
                "      <Parameter name=\"{}_{}\" parameterTypeRef=\"{}\" shortDescription=\"{}\"/>",
                d.name,
                f.name,
                type_ref(d.name, f),
                esc(f.description)
            );
        }
    }
    s.push_str("    </ParameterSet>\n    <ContainerSet>\n");
    s.push_str(
        "      <SequenceContainer name=\"CCSDSPacket\" abstract=\"true\">\n        <EntryList>\n",
    );
    for (name, _) in TM_HEADER {
        let _ = writeln!(s, "          <ParameterRefEntry parameterRef=\"{name}\"/>");
    }
    s.push_str("        </EntryList>\n      </SequenceContainer>\n");
    for d in CATALOG {
        let _ = writeln!(
            s,
            "      <SequenceContainer name=\"{}\" shortDescription=\"{}\">\n        <EntryList>",
            d.name,
            esc(d.description.trim())
        );
        for f in d.fields {
            let _ = writeln!(
                s,
                "          <ParameterRefEntry parameterRef=\"{}_{}\"/>",
                d.name, f.name
            );
        }
        s.push_str("          <ParameterRefEntry parameterRef=\"crc\"/>\n        </EntryList>\n");
        let _ = writeln!(
            s,
            "        <BaseContainer containerRef=\"CCSDSPacket\"><RestrictionCriteria><ComparisonList><Comparison parameterRef=\"ccsds_apid\" value=\"{}\"/><Comparison parameterRef=\"ccsds_type\" value=\"0\"/></ComparisonList></RestrictionCriteria></BaseContainer>\n      </SequenceContainer>",
            d.apid
        );
    }
    s.push_str("    </ContainerSet>\n  </TelemetryMetaData>\n");
}

/// The valid range of a telecommand argument where the flight side allows less than its
/// wire type (`Telecommand::validate`, docs/telemetry.md argument rules).
fn argument_range(command: &str, f: &Field) -> Option<(i64, i64)> {
    let max_sensor = telemetry::MAX_SENSORS as i64 - 1;
    Some(match (command, f.name) {
        ("SetSensitivity", "sensor") => (0, max_sensor),
        ("SetSensitivity", "level") => (0, 4),
        ("SetBeaconSchedule", "division") => (0, 1),
        ("SetBeaconSchedule", "count") => (2, telemetry::MAX_BEACONS as i64),
        ("SetBeaconSchedule", "frequency_id") => (0, 255),
        ("CalUploadChunk", "chunk_len") => (1, telemetry::CAL_CHUNK_LEN as i64),
        ("CalUploadBegin", "table_len") => (1, i64::from(u32::MAX)),
        _ => {
            let bits = f.ty.size() as u32 * 8;
            match f.ty.kind() {
                "int" => (-(1i64 << (bits - 1)), (1i64 << (bits - 1)) - 1),
                "uint" if bits < 64 => (0, (1i64 << bits) - 1),
                _ => return None,
            }
        }
    })
}

/// Bits of `value` as the schema's hexBinary (whole bytes, zero-padded on the left).
fn hex(value: u64, bits: u32) -> String {
    let digits = bits.div_ceil(8) as usize * 2;
    format!("{value:0digits$X}")
}

fn meta_command(s: &mut String, c: &CommandDef) {
    let packet_len = TC_OVERHEAD + c.wire_len;
    let _ = writeln!(
        s,
        "      <MetaCommand name=\"{}\" shortDescription=\"{}\">\n        <ArgumentList>\n          <Argument name=\"ccsds_seq_count\" argumentTypeRef=\"tc_seq_count_t\" initialValue=\"0\"/>",
        c.name,
        esc(c.description.trim())
    );
    for f in c.fields {
        let _ = writeln!(
            s,
            "          <Argument name=\"{}\" argumentTypeRef=\"{}\"/>",
            f.name,
            type_ref(c.name, f)
        );
    }
    let _ = writeln!(
        s,
        "        </ArgumentList>\n        <CommandContainer name=\"{}_packet\">\n          <EntryList>",
        c.name
    );
    // Version 0, type TC, secondary header, APID: 16 bits; unsegmented flags then the
    // sequence count; the data length is the packet length minus 7 (CCSDS 133.0-B-2).
    let first = 1u64 << 12 | 1 << 11 | u64::from(DEFAULT_TC_APID);
    let fixed = |s: &mut String, name: &str, v: u64, bits: u32| {
        let _ = writeln!(
            s,
            "            <FixedValueEntry name=\"{name}\" binaryValue=\"{}\" sizeInBits=\"{bits}\"/>",
            hex(v, bits)
        );
    };
    fixed(s, "ccsds_id", first, 16);
    fixed(s, "ccsds_seq_flags", 3, 2);
    s.push_str("            <ArgumentRefEntry argumentRef=\"ccsds_seq_count\"/>\n");
    fixed(
        s,
        "ccsds_length",
        (packet_len - PRIMARY_HEADER_LEN - 1) as u64,
        16,
    );
    fixed(s, "command_code", u64::from(c.code), 8);
    fixed(s, "spare", 0, 8);
    for f in c.fields {
        let _ = writeln!(
            s,
            "            <ArgumentRefEntry argumentRef=\"{}\"/>",
            f.name
        );
    }
    fixed(s, "crc", 0, 16);
    s.push_str("          </EntryList>\n        </CommandContainer>\n      </MetaCommand>\n");
}

fn command_metadata(s: &mut String) {
    s.push_str("  <CommandMetaData>\n    <ArgumentTypeSet>\n");
    let _ = writeln!(
        s,
        "      <IntegerArgumentType name=\"tc_seq_count_t\" signed=\"false\" sizeInBits=\"14\"><IntegerDataEncoding sizeInBits=\"14\" encoding=\"unsigned\"/><ValidRangeSet><ValidRange minInclusive=\"0\" maxInclusive=\"{}\"/></ValidRangeSet></IntegerArgumentType>",
        telemetry::ccsds::SEQ_COUNT_MASK
    );
    for c in COMMANDS {
        for f in c.fields {
            let range = argument_range(c.name, f);
            let _ = writeln!(s, "      {}", scalar_type("Argument", c.name, f, range));
            if f.is_array {
                let _ = writeln!(s, "      {}", array_type("Argument", c.name, f));
            }
        }
    }
    s.push_str("    </ArgumentTypeSet>\n    <MetaCommandSet>\n");
    for c in COMMANDS {
        meta_command(s, c);
    }
    s.push_str("    </MetaCommandSet>\n  </CommandMetaData>\n");
}

/// The XTCE document.
pub fn xtce() -> String {
    let mut s = String::new();
    s.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    s.push_str("<!-- Generated by `ground export` (format xtce) from the telemetry crate's catalog. Do not edit. -->\n");
    s.push_str("<!-- Telecommand packets end with a CRC-16/CCITT-FALSE over the rest: the ground system fills the crc entry. -->\n");
    s.push_str("<SpaceSystem xmlns=\"http://www.omg.org/spec/XTCE/20180204\" name=\"RelNav\">\n");
    telemetry_metadata(&mut s);
    command_metadata(&mut s);
    s.push_str("</SpaceSystem>\n");
    s
}
