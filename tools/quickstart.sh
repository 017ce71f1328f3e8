#!/usr/bin/env bash
# The two commands of the README:
#   bash tools/quickstart.sh demo   install into .venv, fly the default demo (both processes)
#   bash tools/quickstart.sh test   install into .venv with the test extras, run the test suite
# Needs Python 3.11 or newer as python3 (or set PYTHON=/path/to/python3.11).
set -euo pipefail
cd "$(dirname "$0")/.."
what="${1:-}"
case "$what" in demo|test) ;; *) echo "usage: bash tools/quickstart.sh demo|test" >&2; exit 2 ;; esac

PY="${PYTHON:-python3}"
if ! "$PY" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else 1)' 2>/dev/null; then
  echo "quickstart: $PY is not Python 3.11 or newer (set PYTHON=...)" >&2
  exit 2
fi
VENV="${QUADFL_VENV:-.venv}"
if [ ! -x "$VENV/bin/python" ]; then
  "$PY" -m venv "$VENV"
fi
# Every install is held to the versions in constraints.txt (the ones the suite
# was last run green with): a new release upstream cannot change a run.
pip_q() { "$VENV/bin/python" -m pip install --disable-pip-version-check -q -c constraints.txt "$@"; }

if [ "$what" = demo ]; then
  pip_q .
  "$VENV/bin/python" -m vehicle_sil.kernels      # compile the vehicle's kernels once, into their cache
  mkdir -p runs
  "$VENV/bin/quadfl" demo --out runs/demo --overwrite
  echo
  echo "quickstart: installed into $VENV; to use quadfl, vehicle-sil and offboard in this shell: . $VENV/bin/activate"
  exit 0
fi

# tests: the package editable (the SIL tests start its console modules), pytest,
# and MAVProxy for the interop test. MAVProxy's full dependency set pulls in vtk
# and opencv (~220 MB); what the test needs is MAVProxy itself plus the three
# below. MAVProxy goes in last, --no-deps: pip's check after an install runs
# only when it resolves dependencies, over what depends on the packages it
# installed, so pyserial installed after MAVProxy made it print MAVProxy's
# left-out requirements as an ERROR that looked like a failed install.
pip_q -e '.[test]' pyserial pynmeagps defusedxml
pip_q --no-deps MAVProxy
"$VENV/bin/python" -m vehicle_sil.kernels
echo "quickstart: MAVProxy is installed without its map and GUI dependencies (opencv, vtk, wxPython): the interop test does not use them"
exec "$VENV/bin/python" -m pytest -q
