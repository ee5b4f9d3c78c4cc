#!/usr/bin/env python3
"""Run tessera.yaml's pods on one machine with `podman kube play` (no Kubernetes cluster).

podman 4.3 plays Pods, Deployments and PersistentVolumeClaims, not StatefulSets, Services,
Secrets or autoscalers. So this script plays what the manifests' pods are, changed only where
podman lacks the piece:
  - the StatefulSet's pod template becomes a Deployment of one, its volume claim template a
    host folder (the state survives the pod, as a persistent volume does);
  - the Secret's token becomes a literal value of the env var (as the kubelet would set it);
  - the Service's name becomes 127.0.0.1 (host networking: no cluster DNS);
  - no port mappings (host networking has none to map), probes by port number;
  - rlimits of 4096 in a containers.conf of its own (the runtime here refuses the defaults).
Then it submits a scene to the coordinator with this repository's `tessera submit --wait`,
checks /healthz, and checks the EXR against `tessera render`.

    deploy/kubernetes/podman-play.py [--spp 16] [--workers 2]

Needs: podman (with runc), the image from deploy/container/build.sh, PyYAML.
"""
import argparse
import os
import subprocess
import sys
import tempfile
import time
import urllib.request

import yaml

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", ".."))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--spp", default="16")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scene", default="three-lights/scene.toml")
    a = ap.parse_args()
    docs = [d for d in yaml.safe_load_all(open(os.path.join(HERE, "tessera.yaml"))) if d]
    by_kind = {(d["kind"], d["metadata"]["name"]): d for d in docs}
    state = tempfile.mkdtemp(prefix="tessera-kube-state-")
    token = "kube-play-token"
    played = []

    def literal_token(container):
        for e in container.get("env", []):
            if e["name"] == "TESSERA_TOKEN":
                e.pop("valueFrom")
                e["value"] = token

    coordinator = by_kind[("StatefulSet", "tessera-coordinator")]
    pod = coordinator["spec"]["template"]
    c = pod["spec"]["containers"][0]
    literal_token(c)
    # Host networking: no port mappings; probes by number.
    ports = {p["name"]: p["containerPort"] for p in c.pop("ports", [])}
    for probe in ("readinessProbe", "livenessProbe"):
        get = c[probe]["httpGet"]
        get["port"] = ports.get(get["port"], get["port"])
    pod["spec"]["volumes"] = [
        {"name": "state", "hostPath": {"path": state, "type": "Directory"}},
    ]
    played.append({"apiVersion": "apps/v1", "kind": "Deployment",
                   "metadata": {"name": "tessera-coordinator"},
                   "spec": {"replicas": 1, "selector": coordinator["spec"]["selector"], "template": pod}})

    workers = by_kind[("Deployment", "tessera-worker")]
    workers["spec"]["replicas"] = a.workers
    w = workers["spec"]["template"]["spec"]["containers"][0]
    literal_token(w)
    w["args"] = [x.replace("tessera-coordinator", "127.0.0.1") for x in w["args"]]
    # Two cores on this machine: ask for what it has.
    w["resources"] = {"requests": {"cpu": "1"}}
    played.append(workers)

    kube = os.path.join(state, "play.yaml")
    with open(kube, "w") as f:
        yaml.safe_dump_all(played, f)
    podman = ["podman", "--runtime", "runc"]
    # These machines refuse the default rlimits (kube play has no --ulimit): set them in a
    # containers.conf of our own.
    conf = os.path.join(state, "containers.conf")
    with open(conf, "w") as f:
        f.write('[containers]\ndefault_ulimits = ["nofile=4096:4096", "nproc=4096:4096"]\n')
    os.environ["CONTAINERS_CONF"] = conf
    subprocess.run(podman + ["kube", "play", "--network", "host", kube], check=True)
    tessera = os.path.join(ROOT, "target", "release", "tessera")
    out = os.path.join(state, "farm.exr")
    try:
        deadline = time.time() + 60
        while True:
            try:
                health = urllib.request.urlopen("http://127.0.0.1:8080/healthz", timeout=2).read()
                print("healthz:", health.decode().strip())
                break
            except OSError:
                if time.time() > deadline:
                    sys.exit("the coordinator's /healthz did not answer in 60 s")
                time.sleep(1)
        env = dict(os.environ, TESSERA_TOKEN=token)
        subprocess.run([tessera, "submit", os.path.join(ROOT, "scenes", a.scene), "--spp", a.spp,
                        "--coordinator", "http://127.0.0.1:7878", "--wait", "-o", out],
                       check=True, env=env, timeout=300)
        subprocess.run([tessera, "jobs", "--coordinator", "http://127.0.0.1:7878"], env=env)
    finally:
        subprocess.run(podman + ["kube", "down", kube])
    reference = os.path.join(state, "reference.exr")
    subprocess.run([os.path.join(ROOT, "target", "release", "tessera"), "render",
                    os.path.join(ROOT, "scenes", a.scene), "--spp", a.spp, "-o", reference],
                   check=True, stderr=subprocess.DEVNULL)
    same = open(out, "rb").read() == open(reference, "rb").read()
    print(f"kube play farm image {'==' if same else '!='} tessera render ({out})")
    sys.exit(0 if same else 1)


if __name__ == "__main__":
    main()
