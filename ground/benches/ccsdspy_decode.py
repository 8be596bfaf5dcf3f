"""Times ccsdspy decoding a whole CCSDS telemetry file with the exported definitions (the
comparison of ground/benches/parquet_vs_ccsdspy.sh): split by APID, then load every APID
with its FixedLength definition. Prints `ccsdspy_s PACKETS` on one line.

usage: ccsdspy_decode.py DEFS_PY TELEMETRY_BIN
"""

import importlib.util
import sys
import time

from ccsdspy.utils import split_by_apid


def main(defs_path, tm_path):
    spec = importlib.util.spec_from_file_location("relnav_ccsdspy", defs_path)
    defs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(defs)
    t0 = time.perf_counter()
    packets = 0
    with open(tm_path, "rb") as f:
        streams = split_by_apid(f)
    for apid, stream in streams.items():
        cols = defs.PACKETS[apid].load(stream, include_primary_header=True)
        packets += len(cols["CCSDS_APID"])
    print(f"{time.perf_counter() - t0:.3f} {packets}")


if __name__ == "__main__":
    main(*sys.argv[1:])
