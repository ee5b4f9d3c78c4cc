#!/usr/bin/env bash
# A long-lived farm, by hand: one service and one worker on loopback; a low-priority job, then a
# high-priority one while it runs; the service killed -9 in the middle of the low job and
# started again on the same port; both jobs fetched and compared with `tessera render`.
#
#   scripts/service_demo.sh [TESSERA_BINARY] [LOW_SPP] [HIGH_SPP]
#
# Prints the job list as it goes, the order the jobs finished in, and whether each image is
# byte-identical to `tessera render` of the same settings. Leaves nothing behind.
set -euo pipefail
T=${1:-target/release/tessera}
T=$(realpath "$T")
LOW_SPP=${2:-384}
HIGH_SPP=${3:-192}
ROOT=$(cd "$(dirname "$0")/.." && pwd)
DIR=$(mktemp -d)
trap 'kill $(jobs -p) 2>/dev/null || true; wait 2>/dev/null || true; rm -rf "$DIR"' EXIT
cd "$DIR"
PORT=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
URL=http://127.0.0.1:$PORT
export TESSERA_COORDINATOR=$URL
stamp() { date +%H:%M:%S.%N | cut -c1-12; }
state_of() { "$T" jobs --json | python3 -c "import json,sys; print({j['id']: j['state'] for j in json.load(sys.stdin)['jobs']}.get('$1'))"; }
done_of() { "$T" jobs --json | python3 -c "import json,sys; j=[j for j in json.load(sys.stdin)['jobs'] if j['id']=='$1'][0]; print(j['samples_done']/j['samples_total'])"; }

"$T" coordinator --listen 127.0.0.1:$PORT --state state 2> service1.log &
SERVICE=$!
sleep 0.5
"$T" worker --coordinator "$URL" --threads 2 --no-cache --name demo-worker 2> worker.log &
WORKER=$!
LOW=$("$T" submit --spp "$LOW_SPP" --name low --priority 0 2>/dev/null)
echo "$(stamp) submitted low  $LOW (priority 0, Cornell box, $LOW_SPP spp)"
sleep 1.5
HIGH=$("$T" submit "$ROOT/scenes/three-lights/scene.toml" --spp "$HIGH_SPP" --name high --priority 5 2>/dev/null)
echo "$(stamp) submitted high $HIGH (priority 5, three-lights, $HIGH_SPP spp)"
"$T" jobs
while [ "$(state_of "$HIGH")" != done ]; do sleep 0.2; done
echo "$(stamp) high is done; low is $(state_of "$LOW") at $(done_of "$LOW")"
"$T" jobs
while python3 -c "import sys; sys.exit(0 if $(done_of "$LOW") < 0.4 else 1)"; do sleep 0.2; done
echo "$(stamp) kill -9 the service with low at $(done_of "$LOW")"
kill -9 $SERVICE
wait $SERVICE 2>/dev/null || true
sleep 1
"$T" coordinator --listen 127.0.0.1:$PORT --state state 2> service2.log &
sleep 1
echo "$(stamp) restarted: low at $(done_of "$LOW")"
while [ "$(state_of "$LOW")" != done ]; do sleep 0.2; done
echo "$(stamp) low is done"
"$T" jobs
kill -0 $WORKER && echo "the worker (pid $WORKER) ran through both jobs and the restart: $(grep -c 'joined' worker.log) join(s), $(grep -c 'lost the coordinator' worker.log) loss(es) of the coordinator"
grep -h "done:" service1.log service2.log | sed 's/^/  /'
"$T" fetch "$LOW" -o low.exr 2>/dev/null
"$T" fetch "$HIGH" -o high.exr 2>/dev/null
"$T" render --spp "$LOW_SPP" --no-journal -o low-render.exr 2>/dev/null
"$T" render "$ROOT/scenes/three-lights/scene.toml" --spp "$HIGH_SPP" --no-journal -o high-render.exr 2>/dev/null
for j in low high; do
    if cmp -s $j.exr $j-render.exr; then echo "$j: byte-identical to tessera render ($(stat -c %s $j.exr) bytes)"; else echo "$j: DIFFERS from tessera render"; exit 1; fi
done
