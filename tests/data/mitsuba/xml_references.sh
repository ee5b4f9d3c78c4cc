#!/usr/bin/env bash
# Render the reference EXRs of the shipped Mitsuba 3 scenes (scenes/mitsuba) with Mitsuba 3
# itself, at the film sizes tests/mitsuba_scenes.rs renders them at (tests/references.rs's
# format: NAME.exr and NAME.var.exr in tests/data/references).
# Needs: pip install mitsuba numpy.
set -euo pipefail
cd "$(dirname "$0")/../../.."
SPP=${SPP:-16384}
out=tests/data/references
while read -r scene width height; do
    python3 tests/data/mitsuba/xml_references.py "scenes/mitsuba/$scene/scene.xml" \
        "$out/mitsuba-$scene-mitsuba3.exr" --width "$width" --height "$height" --spp "$SPP" --passes 16
done <<'SCENES'
veach-mis 128 72
cornell-box 64 64
veach-bidir 64 64
staircase2 128 72
spaceship-cockpit 128 72
veach-ajar 128 72
SCENES
