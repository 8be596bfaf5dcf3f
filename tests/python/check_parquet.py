"""Cross-check: the Parquet files of `ground decode --format parquet --out DIR` read back
with pyarrow to the same packets and values as `ground decode --format jsonl`.

usage: check_parquet.py PARQUET_DIR DECODED_JSONL
"""

import json
import math
import pathlib
import sys

import pyarrow.parquet as pq


def main(pq_dir, jsonl_path):
    decoded = {}
    with open(jsonl_path) as f:
        for line in f:
            rec = json.loads(line)
            if "fields" in rec:
                decoded.setdefault(rec["name"], []).append(rec)
    files = {p.stem: p for p in pathlib.Path(pq_dir).glob("*.parquet")}
    assert set(files) == set(decoded), (sorted(files), sorted(decoded))
    mismatches = 0
    checked = 0
    for name, path in sorted(files.items()):
        table = pq.read_table(path).to_pydict()
        recs = decoded[name]
        assert len(table["offset"]) == len(recs), (name, len(table["offset"]), len(recs))
        for i, rec in enumerate(recs):
            row = {"offset": rec["offset"], "seq": rec["seq"], "time_s": rec["time_s"]}
            for field, value in rec["fields"].items():
                if isinstance(value, list):
                    row.update({f"{field}[{k}]": v for k, v in enumerate(value)})
                else:
                    row[field] = value
            for col, want in row.items():
                got = table[col][i]
                same = (want is None and not math.isfinite(got)) or (
                    want is not None and (got == want or abs(got - want) <= 1e-6 * abs(want))
                )
                if not same:
                    if mismatches < 10:
                        print(f"{name} row {i} {col}: jsonl {want} vs parquet {got}")
                    mismatches += 1
                checked += 1
    print(f"parquet cross-check: {sum(map(len, decoded.values()))} packets, {checked} values, {mismatches} mismatches")
    if mismatches:
        print("0 passed, 1 failed")
        return 1
    print("1 passed, 0 failed")
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
