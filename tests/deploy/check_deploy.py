#!/usr/bin/env python3
"""Structural check of what cannot run here (docker, a Kubernetes cluster, systemd as PID 1):
deploy/Dockerfile, deploy/k8s/*.yaml, deploy/systemd/ptsil-server.service and the balancer
configs. They must parse and must reference what exists: flags the binaries accept (their
--help), ports that match from container to probe to Service to balancer, labels that select the
pods, the metadata key the client library sends, the install script the test suite runs; the
balancer configs must pass `haproxy -c`, the unit `systemd-analyze verify` where systemd is
installed; the image's HEALTHCHECK command answers SERVING against a real ptsil-server.

usage: check_deploy.py SOURCE_DIR SERVER_BINARY CLIENT_BINARY
"""

import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import time

import yaml

failures = []


def check(condition, message):
    if not condition:
        failures.append(message)
    return condition


def read(path):
    with open(path, encoding="utf-8") as f:
        return f.read()


def flags_of(binary):
    """The --options a binary's --help names."""
    out = subprocess.run([binary, "--help"], capture_output=True, text=True, check=True).stdout
    return set(re.findall(r"(--[a-z][a-z0-9-]*)", out)), out


def check_server_args(args, server_flags, where):
    for a in args:
        if a.startswith("--"):
            check(a in server_flags, f"{where}: ptsil-server has no option {a}")


def haproxy_check(text, where):
    with tempfile.NamedTemporaryFile("w", suffix=".cfg", delete=False) as f:
        f.write(text)
        path = f.name
    try:
        r = subprocess.run(["haproxy", "-c", "-f", path], capture_output=True, text=True)
        check(r.returncode == 0, f"{where}: haproxy -c rejects it:\n{r.stdout}{r.stderr}")
    finally:
        os.unlink(path)


def check_routing(text, where, metadata_key):
    check(f"balance hdr({metadata_key})" in text,
          f"{where}: does not balance on the header {metadata_key}")
    check("hash-type consistent" in text, f"{where}: the hash is not consistent")
    check(re.search(r"proto h2", text) is not None, f"{where}: not HTTP/2 to the replicas")


def dockerfile(source, server_flags, client_help):
    text = read(os.path.join(source, "deploy/Dockerfile"))
    # Continuation lines joined: one instruction per entry.
    lines = re.sub(r"\\\n", " ", text).splitlines()
    instructions = [l.strip() for l in lines if l.strip() and not l.strip().startswith("#")]
    froms = [i for i in instructions if i.upper().startswith("FROM ")]
    check(len(froms) >= 2, "Dockerfile: not multi-stage")
    check(all(re.match(r"FROM debian:12(\S*)", f) for f in froms),
          f"Dockerfile: every stage must be on debian:12, got {froms}")
    runs = [i for i in instructions if i.upper().startswith("RUN ")]
    check(any("bash deploy/install-deps.sh" in r for r in runs),
          "Dockerfile: the build stage does not run deploy/install-deps.sh")
    run_tests = read(os.path.join(source, "deploy/run-tests.sh"))
    check('bash "$root/deploy/install-deps.sh"' in run_tests,
          "deploy/run-tests.sh does not run deploy/install-deps.sh: the Dockerfile's install "
          "step would not be the tests' one")
    for i in instructions:
        m = re.match(r"COPY (?!--from)(.*)", i)
        if m:
            for src in m.group(1).split()[:-1]:
                check(os.path.exists(os.path.join(source, src)),
                      f"Dockerfile: COPY of {src}, which does not exist")
    # The runtime stage: after the last FROM.
    last = max(idx for idx, i in enumerate(instructions) if i.upper().startswith("FROM "))
    runtime = instructions[last:]
    users = [i.split()[1] for i in runtime if i.upper().startswith("USER ")]
    check(users and users[-1].split(":")[0] not in ("0", "root"),
          f"Dockerfile: the runtime stage runs as root ({users})")
    check(any(i.startswith("COPY --from=build") for i in runtime),
          "Dockerfile: the runtime stage does not copy from the build stage")
    check(not any("apt-get" in i for i in runtime),
          "Dockerfile: the runtime stage installs packages (it should hold the binaries and "
          "their libraries only)")
    health = [i for i in runtime if i.upper().startswith("HEALTHCHECK")]
    if check(health, "Dockerfile: no HEALTHCHECK"):
        m = re.search(r"CMD (\[.*\])", health[0])
        cmd = yaml.safe_load(m.group(1)) if m else []
        check(cmd[:1] == ["ptsil-client"] and "health" in cmd,
              f"Dockerfile: HEALTHCHECK is not `ptsil-client ... health`: {cmd}")
        check(re.search(r"^\s+health ", client_help, re.M) is not None,
              "ptsil-client --help has no health command")
    entry = [i for i in runtime if i.upper().startswith("ENTRYPOINT")]
    check(entry and "ptsil-server" in entry[-1], "Dockerfile: the entry point is not ptsil-server")
    cmds = [i for i in runtime if i.upper().startswith("CMD ")]
    if check(cmds, "Dockerfile: no CMD"):
        args = yaml.safe_load(cmds[-1][4:])
        check_server_args(args, server_flags, "Dockerfile CMD")
        check("--store" in args, "Dockerfile CMD: the replicas' store (--store) is not used")
    exposed = [i.split()[1] for i in runtime if i.upper().startswith("EXPOSE ")]
    check(exposed == ["50051"], f"Dockerfile: EXPOSE {exposed}, expected 50051")
    return users


def manifests(source, server_flags, metadata_key):
    docs = []
    k8s = os.path.join(source, "deploy/k8s")
    for name in sorted(os.listdir(k8s)):
        if name.endswith(".yaml"):
            with open(os.path.join(k8s, name), encoding="utf-8") as f:
                try:
                    docs += [(name, d) for d in yaml.safe_load_all(f) if d]
                except yaml.YAMLError as e:
                    check(False, f"k8s/{name}: does not parse: {e}")
    by_kind = {}
    for name, d in docs:
        check("apiVersion" in d and "kind" in d and "name" in d.get("metadata", {}),
              f"k8s/{name}: a document without apiVersion, kind or metadata.name")
        by_kind.setdefault(d.get("kind"), []).append(d)
    for kind in ("StatefulSet", "Service", "PodDisruptionBudget", "Deployment", "ConfigMap",
                 "PersistentVolumeClaim"):
        check(kind in by_kind, f"k8s: no {kind}")
    if failures:
        return

    pvc = by_kind["PersistentVolumeClaim"][0]
    check(pvc["spec"]["accessModes"] == ["ReadWriteMany"], "k8s: the store is not ReadWriteMany")

    sts = by_kind["StatefulSet"][0]
    pod = sts["spec"]["template"]
    labels = pod["metadata"]["labels"]
    check(sts["spec"]["selector"]["matchLabels"].items() <= labels.items(),
          "k8s: the StatefulSet's selector does not select its pods")
    server = [c for c in pod["spec"]["containers"] if c["name"] == "ptsil-server"][0]
    args = server["args"]
    check_server_args(args, server_flags, "k8s StatefulSet")
    listen = args[args.index("--listen") + 1]
    grpc_port = int(listen.rsplit(":", 1)[1])
    ports = {p["name"]: p["containerPort"] for p in server["ports"]}
    check(ports.get("grpc") == grpc_port, f"k8s: container port {ports} is not --listen {listen}")
    metrics = args[args.index("--metrics-listen") + 1] if "--metrics-listen" in args else None
    if metrics:
        check(ports.get("metrics") == int(metrics.rsplit(":", 1)[1]),
              "k8s: the metrics port is not --metrics-listen's")
    for probe in ("readinessProbe", "livenessProbe"):
        p = server.get(probe, {}).get("grpc")
        check(p and p["port"] == grpc_port, f"k8s: {probe} is not a gRPC probe on {grpc_port}")
    check(server["readinessProbe"]["grpc"].get("service") == "ptsil.v1.Silhouettes",
          "k8s: readiness does not ask for the service ptsil.v1.Silhouettes")
    store_path = args[args.index("--store") + 1]
    mounts = {m["name"]: m["mountPath"] for m in server["volumeMounts"]}
    volumes = {v["name"]: v for v in pod["spec"]["volumes"]}
    store_volume = [n for n, p in mounts.items() if p == store_path]
    check(store_volume and volumes[store_volume[0]].get("persistentVolumeClaim", {})
          .get("claimName") == pvc["metadata"]["name"],
          "k8s: --store is not the ReadWriteMany claim's mount")
    if "--auth-tokens" in args:
        tokens = args[args.index("--auth-tokens") + 1]
        check(any(tokens.startswith(p + "/") for p in mounts.values()),
              f"k8s: --auth-tokens {tokens} is on no mounted volume")
    check(pod["spec"].get("securityContext", {}).get("runAsNonRoot") is True,
          "k8s: the replicas may run as root")

    # Memory: the request holds the budget (uploads are refused before the pod is killed).
    def bytes_of(q):
        units = {"Ki": 2**10, "Mi": 2**20, "Gi": 2**30, "K": 10**3, "M": 10**6, "G": 10**9}
        m = re.fullmatch(r"([0-9.]+)([A-Za-z]*)", str(q))
        return float(m.group(1)) * units.get(m.group(2), 1)
    res = server["resources"]
    budget = float(args[args.index("--memory-budget") + 1])
    check(bytes_of(res["requests"]["memory"]) >= budget,
          "k8s: the memory request is below --memory-budget")
    check(bytes_of(res["limits"]["memory"]) >= bytes_of(res["requests"]["memory"]),
          "k8s: the memory limit is below the request")

    services = {s["metadata"]["name"]: s for s in by_kind["Service"]}
    headless = services.get(sts["spec"]["serviceName"])
    if check(headless, f"k8s: no Service {sts['spec']['serviceName']} for the StatefulSet"):
        check(headless["spec"].get("clusterIP") == "None", "k8s: the replicas' Service is not "
              "headless")
        check(headless["spec"]["selector"].items() <= labels.items(),
              "k8s: the replicas' Service selects no replica")
        for p in headless["spec"]["ports"]:
            check(p["targetPort"] in ports, f"k8s: Service port {p} targets no container port")
    pdb = by_kind["PodDisruptionBudget"][0]
    check(pdb["spec"]["selector"]["matchLabels"].items() <= labels.items(),
          "k8s: the PodDisruptionBudget selects no replica")

    balancer = by_kind["Deployment"][0]
    config = by_kind["ConfigMap"][0]
    bpod = balancer["spec"]["template"]
    check(any(v.get("configMap", {}).get("name") == config["metadata"]["name"]
              for v in bpod["spec"]["volumes"]),
          "k8s: the balancer does not mount its ConfigMap")
    cfg = config["data"]["haproxy.cfg"]
    haproxy_check(cfg, "k8s balancer config")
    check_routing(cfg, "k8s balancer config", metadata_key)
    servers = re.findall(r"^\s*server (\S+) (\S+):(\d+)", cfg, re.M)
    check(len(servers) == sts["spec"]["replicas"],
          f"k8s: the balancer names {len(servers)} replicas, the StatefulSet has "
          f"{sts['spec']['replicas']}")
    for i, (name, host, port) in enumerate(servers):
        check(host.startswith(f"{sts['metadata']['name']}-{i}.{headless['metadata']['name']}."),
              f"k8s: balancer server {name} is not replica {i}'s DNS name ({host})")
        check(int(port) == grpc_port, f"k8s: balancer server {name} port {port}")
    front = [s for s in services.values()
             if s["spec"].get("selector", {}).items() <= bpod["metadata"]["labels"].items()]
    check(front, "k8s: no Service in front of the balancer")
    bind = re.search(r"bind :(\d+) proto h2", cfg)
    bports = {p["name"]: p["containerPort"] for p in bpod["spec"]["containers"][0]["ports"]}
    check(bind and bports.get("grpc") == int(bind.group(1)),
          "k8s: the balancer's container port is not the one it binds")


def systemd_unit(source, server_flags, server_binary):
    path = os.path.join(source, "deploy/systemd/ptsil-server.service")
    sections, current = {}, None
    for line in read(path).splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        if line.startswith("["):
            current = sections.setdefault(line.strip("[]"), {})
            continue
        key, _, value = line.partition("=")
        current.setdefault(key, []).append(value)
    for s in ("Unit", "Service", "Install"):
        check(s in sections, f"systemd unit: no [{s}]")
    service = sections.get("Service", {})
    exec_start = shlex.split(service["ExecStart"][0])
    check_server_args(exec_start[1:], server_flags, "systemd ExecStart")
    for key, value in (("NoNewPrivileges", "yes"), ("ProtectSystem", "strict"),
                       ("ProtectHome", "yes"), ("PrivateTmp", "yes"), ("DynamicUser", "yes"),
                       ("CapabilityBoundingSet", "")):
        check(service.get(key) == [value], f"systemd unit: {key}={value} missing")
    # Where systemd is installed, its own verifier reads the unit (the binary path pointed at
    # the build's, which it requires to exist).
    if shutil.which("systemd-analyze"):
        with tempfile.TemporaryDirectory() as tmp:
            copy = os.path.join(tmp, "ptsil-server.service")
            with open(copy, "w", encoding="utf-8") as f:
                f.write(read(path).replace("/usr/local/bin/ptsil-server",
                                           os.path.abspath(server_binary)))
            r = subprocess.run(["systemd-analyze", "verify", copy], capture_output=True,
                               text=True, timeout=60)
            check(r.returncode == 0 and not r.stderr.strip(),
                  f"systemd-analyze verify: {r.stdout}{r.stderr}")
    data_dir = exec_start[exec_start.index("--data-dir") + 1]
    check(data_dir.startswith("/var/lib/" + service["StateDirectory"][0]),
          "systemd unit: --data-dir is outside the StateDirectory (read-only under "
          "ProtectSystem=strict)")


def health_command(server_binary, client_binary):
    """The image's HEALTHCHECK command against a real server: SERVING, exit status 0."""
    with tempfile.TemporaryDirectory() as tmp:
        log = os.path.join(tmp, "server.log")
        with open(log, "w") as out:
            server = subprocess.Popen([server_binary, "--listen", "127.0.0.1:0", "--data-dir",
                                       os.path.join(tmp, "data"), "--no-demo", "--threads", "1"],
                                      stdout=out, stderr=subprocess.STDOUT)
        try:
            port = None
            for _ in range(300):
                m = re.search(r"\(port (\d+)\)", read(log))
                if m:
                    port = m.group(1)
                    break
                time.sleep(0.05)
            if not check(port, f"ptsil-server did not start: {read(log)}"):
                return
            r = subprocess.run([client_binary, "--server", f"127.0.0.1:{port}", "health",
                                "--timeout", "4"], capture_output=True, text=True, timeout=30)
            check(r.returncode == 0 and r.stdout.strip() == "SERVING",
                  f"the HEALTHCHECK command: status {r.returncode}, {r.stdout}{r.stderr}")
        finally:
            server.terminate()
            server.wait(timeout=30)
        # Nothing listening: the command fails.
        r = subprocess.run([client_binary, "--server", f"127.0.0.1:{port}", "health", "--timeout",
                            "1"], capture_output=True, text=True, timeout=30)
        check(r.returncode == 1, f"health against a stopped server exits {r.returncode}")


def main():
    source, server_binary, client_binary = sys.argv[1:4]
    server_flags, _ = flags_of(server_binary)
    _, client_help = flags_of(client_binary)
    header = read(os.path.join(source, "client/include/ptsil/client.h"))
    metadata_key = re.search(r'kDatasetMetadataKey\[\] = "([^"]+)"', header).group(1)
    dockerfile(source, server_flags, client_help)
    manifests(source, server_flags, metadata_key)
    systemd_unit(source, server_flags, server_binary)
    template = read(os.path.join(source, "deploy/cluster/haproxy.cfg.in"))
    check_routing(template, "deploy/cluster/haproxy.cfg.in", metadata_key)
    with tempfile.TemporaryDirectory() as tmp:
        local = template.replace("@FRONT@", "50050").replace("@DIR@", tmp).replace(
            "@SERVERS@", "    server replica-1 127.0.0.1:50061")
        haproxy_check(local, "deploy/cluster/haproxy.cfg.in")
    health_command(server_binary, client_binary)
    for f in failures:
        print("FAIL:", f)
    print(f"check_deploy: {len(failures)} failure(s)")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
