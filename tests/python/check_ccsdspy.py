"""Cross-check: the ccsdspy definitions exported from the catalog decode a telemetry file to
the same values as `ground decode --format jsonl`, and the XML exports are well-formed.

usage: check_ccsdspy.py DEFS_PY TELEMETRY_BIN DECODED_JSONL MAVLINK_XML XTCE_XML
"""

import importlib.util
import io
import json
import math
import sys
import xml.etree.ElementTree as ET

import numpy as np
from ccsdspy.utils import split_by_apid


def crc16_ccitt_false(data: bytes) -> int:
    crc = 0xFFFF
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


def same(expected, got) -> bool:
    """A JSON value from `ground decode` against a ccsdspy value of the same field."""
    if expected is None:  # non-finite float
        return not math.isfinite(float(got))
    if isinstance(got, (np.floating, float)):
        return np.float32(expected) == np.float32(got) if got.dtype == np.float32 else float(expected) == float(got)
    return int(expected) == int(got)


def main(defs_path, tm_path, jsonl_path, mav_xml, xtce_xml):
    spec = importlib.util.spec_from_file_location("relnav_ccsdspy", defs_path)
    defs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(defs)

    decoded = {}
    with open(jsonl_path) as f:
        for line in f:
            rec = json.loads(line)
            decoded.setdefault(rec["apid"], []).append(rec)

    with open(tm_path, "rb") as f:
        raw = f.read()
    streams = split_by_apid(io.BytesIO(raw))

    mismatches = 0
    checked = 0
    assert set(streams) == set(decoded), (sorted(streams), sorted(decoded))
    for apid, stream in sorted(streams.items()):
        pkt = defs.PACKETS[apid]
        data = stream.getvalue()
        cols = pkt.load(io.BytesIO(data), include_primary_header=True)
        recs = decoded[apid]
        n = len(cols["CCSDS_APID"])
        assert n == len(recs), f"APID {apid:#x}: ccsdspy {n} packets, ground {len(recs)}"
        size = len(data) // n
        for i, rec in enumerate(recs):
            packet = data[i * size:(i + 1) * size]
            if crc16_ccitt_false(packet[:-2]) != int(cols["crc"][i]):
                print(f"APID {apid:#x} packet {i}: CRC field does not match the bytes")
                mismatches += 1
            if int(cols["CCSDS_SEQUENCE_COUNT"][i]) != rec["seq"]:
                print(f"APID {apid:#x} packet {i}: seq {cols['CCSDS_SEQUENCE_COUNT'][i]} vs {rec['seq']}")
                mismatches += 1
            t = int(cols["cuc_coarse"][i]) + int(cols["cuc_fine"][i]) / 65536.0
            if t != rec["time_s"]:
                print(f"APID {apid:#x} packet {i}: time {t} vs {rec['time_s']}")
                mismatches += 1
            for name, value in rec["fields"].items():
                got = cols[name][i]
                exp = value if isinstance(value, list) else [value]
                got = list(np.atleast_1d(got))
                if len(exp) != len(got) or not all(same(e, g) for e, g in zip(exp, got)):
                    print(f"APID {apid:#x} packet {i} field {name}: ground {value} vs ccsdspy {got}")
                    mismatches += 1
                checked += len(exp)

    for path in (mav_xml, xtce_xml):
        root = ET.parse(path).getroot()
        assert root.tag in ("mavlink", "{http://www.omg.org/spec/XTCE/20180204}SpaceSystem"), root.tag
    msgs = ET.parse(mav_xml).getroot().findall("./messages/message")
    assert len(msgs) == len(defs.PACKETS), (len(msgs), len(defs.PACKETS))

    packets = sum(len(v) for v in decoded.values())
    print(f"ccsdspy cross-check: {packets} packets, {checked} values compared, {mismatches} mismatches")
    if mismatches:
        print("0 passed, 1 failed")
        return 1
    print("1 passed, 0 failed")
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
