#!/bin/bash
# Busy share of one worker behind a slow link: a coordinator on loopback, the worker reaching it
# through scripts/slow_link.py (DELAY_MS each way), optionally with LOSS of the relay's packets
# dropped by iptables (root). Prints the worker's summary line (render threads busy %).
#
#   scripts/slow_link_bench.sh WORKER_BINARY [DELAY_MS=250] [LOSS=0] [SPP=512]
set -euo pipefail
worker=$(realpath "$1"); delay=${2:-250}; loss=${3:-0}; spp=${4:-512}
here=$(cd "$(dirname "$0")" && pwd)
coordinator_bin="$here/../target/release/tessera"
dir=$(mktemp -d)
cd "$dir"
"$coordinator_bin" coordinator --listen 127.0.0.1:7960 --spp "$spp" --no-journal -o out.exr > coordinator.log 2>&1 &
coordinator=$!
python3 "$here/slow_link.py" 7961 127.0.0.1:7960 --delay-ms "$delay" &
relay=$!
rules=()
if [ "$loss" != "0" ]; then
    rules=("--dport 7961" "--sport 7961")
    for r in "${rules[@]}"; do
        iptables -A INPUT -i lo -p tcp $r -m statistic --mode random --probability "$loss" -j DROP
    done
fi
cleanup() {
    for r in "${rules[@]}"; do
        iptables -D INPUT -i lo -p tcp $r -m statistic --mode random --probability "$loss" -j DROP || true
    done
    kill "$relay" "$coordinator" 2>/dev/null || true
    wait 2>/dev/null || true
    rm -rf "$dir"
}
trap cleanup EXIT
sleep 1
timeout 600 "$worker" worker --coordinator http://127.0.0.1:7961 --threads 2 --no-cache 2>&1 \
    | grep "worker done" | sed 's/.*worker done/worker done/'
