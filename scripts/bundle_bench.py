#!/usr/bin/env python3
"""How long N worker processes take to get a job's scene bundle from one coordinator, and the
coordinator's peak memory meanwhile: `tessera worker --prefetch` (fetch into the disk cache,
then leave) started N times at once against `tessera coordinator SCENE`, each with a cache of
its own (cold), then again (warm: nothing travels).

    scripts/bundle_bench.py SCENE.toml [--workers 8] [--tessera target/release/tessera]

Prints per round: wall seconds from the workers' start to the last one's exit, each worker's
own fetch seconds (its bundle.fetched event), bytes fetched, and the coordinator's peak resident
memory (VmHWM) before and after the round.
"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))


def vm_hwm(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    return 0


def events(text):
    for line in text.splitlines():
        try:
            yield json.loads(line)
        except ValueError:
            pass


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scene")
    ap.add_argument("--workers", type=int, default=8)
    ap.add_argument("--tessera", default=os.path.join(HERE, "..", "target", "release", "tessera"))
    a = ap.parse_args()
    work = tempfile.mkdtemp(prefix="tessera-bundle-bench-")
    coordinator = subprocess.Popen(
        [a.tessera, "coordinator", a.scene, "--listen", "127.0.0.1:0", "--no-journal", "--spp", "1",
         "-o", os.path.join(work, "out.exr"), "--log-format", "json"],
        stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    try:
        address = None
        start = time.time()
        for line in coordinator.stderr:
            ev = next(events(line), None)
            if ev and ev.get("event") == "listening":
                address = ev["address"]
                break
        if address is None:
            sys.exit("the coordinator did not start")
        print(f"coordinator up in {time.time() - start:.2f} s, peak {vm_hwm(coordinator.pid) / 1e6:.0f} MB; "
              f"{a.workers} worker processes, caches in {work}")
        # Drain the coordinator's log so it never blocks on a full pipe.
        import threading
        threading.Thread(target=lambda: [None for _ in coordinator.stderr], daemon=True).start()
        for round_name in ["cold", "warm"]:
            before = vm_hwm(coordinator.pid)
            t0 = time.time()
            procs = [subprocess.Popen(
                [a.tessera, "worker", "--coordinator", f"http://{address}", "--prefetch", "--threads", "1",
                 "--cache", os.path.join(work, f"cache-{i}"), "--log-format", "json"],
                stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True) for i in range(a.workers)]
            outs = [p.communicate()[1] for p in procs]
            wall = time.time() - t0
            fetched = [next((e for e in events(o) if e.get("event") == "bundle.fetched"), None) for o in outs]
            if any(f is None for f in fetched) or any(p.returncode != 0 for p in procs):
                sys.exit("a worker failed:\n" + "\n".join(outs))
            secs = sorted(f["seconds"] for f in fetched)
            print(f"{round_name}: {a.workers} workers got {fetched[0]['bytes'] / 1e9:.3f} GB "
                  f"({fetched[0]['chunks']} chunks) in {wall:.2f} s wall; own fetch seconds "
                  f"{secs[0]:.2f}..{secs[-1]:.2f}; fetched {sum(f['fetched_bytes'] for f in fetched) / 1e9:.3f} GB "
                  f"in all; coordinator peak {before / 1e6:.0f} -> {vm_hwm(coordinator.pid) / 1e6:.0f} MB", flush=True)
    finally:
        coordinator.kill()
        coordinator.wait()
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
