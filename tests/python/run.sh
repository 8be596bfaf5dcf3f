#!/usr/bin/env bash
# ccsdspy cross-check: the ccsdspy definitions exported from the Rust catalog decode a
# telemetry file to the same values as `ground decode`. Installs the pinned ccsdspy into a
# venv under target/ if it is missing, builds what it needs with cargo, exits non-zero on any
# mismatch. Run from anywhere: `bash tests/python/run.sh`.
set -euo pipefail
cd "$(dirname "$0")/../.."

CCSDSPY_VERSION=2.0.1
NUMPY_VERSION=2.4.6
PYARROW_VERSION=26.0.1
VENV=${CCSDSPY_VENV:-target/py-ccsdspy}
PY="$VENV/bin/python"

if ! "$PY" -c "import ccsdspy, pyarrow, sys; sys.exit(ccsdspy.__version__ != '$CCSDSPY_VERSION' or pyarrow.__version__ != '$PYARROW_VERSION')" 2>/dev/null; then
    echo "== installing ccsdspy $CCSDSPY_VERSION and pyarrow $PYARROW_VERSION into $VENV"
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install --quiet --disable-pip-version-check \
        "ccsdspy==$CCSDSPY_VERSION" "numpy==$NUMPY_VERSION" "pyarrow==$PYARROW_VERSION"
fi

WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT

echo "== building ground and the sample telemetry"
cargo build --quiet -p ground --bin ground --example sample_telemetry
BIN=$(cargo metadata --format-version 1 --no-deps | "$PY" -c "import json,sys; print(json.load(sys.stdin)['target_directory'])")/debug

"$BIN/examples/sample_telemetry" "$WORK/tm.bin" 20
"$BIN/ground" export --format ccsdspy --out "$WORK/relnav_ccsdspy.py"
"$BIN/ground" export --format mavlink-xml --out "$WORK/relnav.xml"
"$BIN/ground" export --format xtce --out "$WORK/relnav_xtce.xml"
"$BIN/ground" decode "$WORK/tm.bin" --format jsonl --strict --out "$WORK/tm.jsonl"
"$BIN/ground" decode "$WORK/tm.bin" --format parquet --out "$WORK/pq" 2> /dev/null

echo "== ccsdspy cross-check"
"$PY" tests/python/check_ccsdspy.py "$WORK/relnav_ccsdspy.py" "$WORK/tm.bin" "$WORK/tm.jsonl" \
    "$WORK/relnav.xml" "$WORK/relnav_xtce.xml"

echo "== Parquet read-back (pyarrow)"
"$PY" tests/python/check_parquet.py "$WORK/pq" "$WORK/tm.jsonl"
