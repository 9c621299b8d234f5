#!/usr/bin/env bash
# The trainer on a GPU in under 10 minutes (docs/gpu.md): the device (nvidia-smi, jax.devices()),
# then P-DGN on spread's paper config with 1, 5, 20 and 50 seeds in one program (seed_axis auto)
# and 5 seeds under seed_axis map: episodes/s, peak GPU memory, compile time. Installs nothing:
# run `make install-cuda` first. Each step has its own timeout and the cases stop at a time
# budget, so the whole stays under 10 minutes; a case that times out is reported as such.
#
#   benchmarks/device_check.sh [OUT_DIR] [--quick]     # results in OUT_DIR (./device-check)
#
# --quick (or DEVICE_CHECK_QUICK=1): spread's smoke preset and one 2-seed case, seconds on a
# CPU, to test the script itself. PYTHON picks the interpreter (default .venv/bin/python);
# DEVICE_CHECK_CASES (SEEDS[:auto|map|vmap], space-separated) replaces the cases.
# Output: OUT_DIR/results.md and results.json, devices.json, nvidia-smi.txt, one log per step.
set -u

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
out=./device-check
quick=${DEVICE_CHECK_QUICK:-0}
for arg in "$@"; do
	case $arg in
	--quick) quick=1 ;;
	-*) echo "device_check: unknown option $arg (usage: device_check.sh [OUT_DIR] [--quick])" >&2
		exit 2 ;;
	*) out=$arg ;;
	esac
done
py=${PYTHON:-$root/.venv/bin/python}
if [ ! -x "$py" ] && ! command -v "$py" >/dev/null; then
	echo "device_check: no Python at $py: run \`make install\` (and \`make install-cuda\`) first" >&2
	exit 2
fi
export PYTHONPATH="$root${PYTHONPATH:+:$PYTHONPATH}" # this checkout's pdgn_jax
check=$root/benchmarks/device_check.py

if [ "$quick" = 1 ]; then
	flags=(--quick) cases=${DEVICE_CHECK_CASES:-2} case_timeout=60 budget=120
else
	flags=() cases=${DEVICE_CHECK_CASES:-1 5 20 50 5:map} case_timeout=100 budget=540
fi
mkdir -p "$out" || exit 2

if command -v nvidia-smi >/dev/null; then
	timeout 20 nvidia-smi 2>&1 | tee "$out/nvidia-smi.txt"
else
	echo "no nvidia-smi on this machine" | tee "$out/nvidia-smi.txt"
fi
timeout 90 "$py" "$check" devices --out "$out" "${flags[@]}" 2>&1 | tee "$out/devices.log"
rc=${PIPESTATUS[0]}
if [ "$rc" != 0 ]; then
	echo "device_check: stopped: the devices step exited $rc (see $out/devices.log)" >&2
	exit "$rc"
fi

for case in $cases; do
	name=case-${case/:/-} # 5:map -> case-5-map.{json,log,rc}
	if [ $((SECONDS + case_timeout)) -gt "$budget" ]; then
		echo "skipped" >"$out/$name.rc"
		echo "device_check: case $case skipped: it could end past the ${budget}s budget"
		continue
	fi
	timeout "$case_timeout" "$py" "$check" case "$case" --out "$out" "${flags[@]}" 2>&1 |
		tee "$out/$name.log"
	echo "${PIPESTATUS[0]}" >"$out/$name.rc"
done

# shellcheck disable=SC2086  # the cases are words
timeout 60 "$py" "$check" report --out "$out" $cases
rc=$?
echo "device_check: results in $out/results.md (${SECONDS}s)"
exit "$rc"
