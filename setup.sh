#!/usr/bin/env bash
# Create the virtual environment .venv/ in this repository and install NEUSIS into it.
#   ./setup.sh          the toolkit (CPU build of torch)
#   ./setup.sh --dev    the toolkit plus the test tools (pytest, hypothesis; the airsim, distributed and rerun extras;
#                       Debian's minizinc when root)
# Set NEUSIS_TORCH to choose another torch requirement (default: torch==2.13.0, the CPU build that
# pip finds among this machine's local wheels; elsewhere point pip at PyTorch's CPU wheel index).
set -euo pipefail
cd "$(dirname "$0")"
extras=""
for arg in "$@"; do
  case "$arg" in
    --dev) extras="[dev]" ;;
    *) echo "setup.sh: unknown option '$arg' (expected --dev)" >&2; exit 2 ;;
  esac
done
python=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$python" -m venv .venv
pip=(.venv/bin/python -m pip install --quiet --disable-pip-version-check)
# torch first, so that the dependency resolver sees it satisfied and never pulls a CUDA build.
"${pip[@]}" "${NEUSIS_TORCH:-torch==2.13.0}"
"${pip[@]}" -e ".${extras}"
# The tests compare the AOI-selection model in CP-SAT and in MiniZinc: with --dev, install Debian's
# `minizinc` (Gecode) where this user may (root with apt-get); elsewhere say how, and those tests skip.
if [ -n "$extras" ] && ! command -v minizinc >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "setup.sh: installing minizinc (apt-get) for the selection-model tests"
    { apt-get install -y -q minizinc || { apt-get update -q && apt-get install -y -q minizinc; }; } >/dev/null 2>&1 \
      || echo "setup.sh: warning: could not install minizinc; the MiniZinc tests will skip" >&2
  else
    echo "setup.sh: note: no minizinc binary; install it (e.g. apt-get install minizinc) to run the MiniZinc tests" >&2
  fi
fi
echo "setup.sh: NEUSIS installed in .venv ($(.venv/bin/python -c 'import torch; print("torch", torch.__version__)'))"
