"""The deployment files agree with each other and with the service.

Ports, paths, probe endpoints, datasource uid, metric names and IONET_* settings are checked
across the Dockerfile, docker-compose.yml, prometheus.yml, the alert rules, Grafana's
provisioning and dashboard, and the Kubernetes manifests. promtool (installed with Debian's
`prometheus`, which CI installs) validates the Prometheus files the way Prometheus will.
"""

from __future__ import annotations

import fnmatch
import json
import re
import shlex
import shutil
import subprocess
from functools import cache
from pathlib import Path, PurePosixPath

import pytest
import yaml
from ionet_stack import DASHBOARD, DEPLOY, ROOT

from ionet.api.settings import Settings
from metric_contract import HISTOGRAMS, METRIC_NAMES

K8S = DEPLOY / "k8s"
COMPOSE = DEPLOY / "docker-compose.yml"
PROM = DEPLOY / "prometheus.yml"
ALERTS = DEPLOY / "alerts.yml"
GRAFANA = DEPLOY / "grafana"
DOCKERFILE = ROOT / "Dockerfile"
DOCKERIGNORE = ROOT / ".dockerignore"
PER_CORE = Settings.model_fields["sessions_per_core"].default
DATASOURCE_UID = "ionet-prometheus"
HEALTH, READY, METRICS = "/healthz", "/readyz", "/metrics"


# --------------------------------------------------------------------------- YAML


def load_yaml(path: Path) -> list:
    return [d for d in yaml.safe_load_all(path.read_text()) if d is not None]


def load_one(path: Path) -> dict:
    (doc,) = load_yaml(path)
    return doc


@cache
def k8s() -> dict[str, dict]:
    """Kind -> the one manifest of that kind under deploy/k8s (Kustomization included)."""
    out: dict[str, dict] = {}
    for path in sorted(K8S.glob("*.yaml")):
        for doc in load_yaml(path):
            assert doc["kind"] not in out, f"two {doc['kind']} manifests"
            out[doc["kind"]] = doc | {"__file__": path.name}
    return out


def container() -> dict:
    (c,) = k8s()["Deployment"]["spec"]["template"]["spec"]["containers"]
    return c


def settings_fields() -> set[str]:
    from ionet.api.settings import Settings

    return set(Settings.model_fields)


def check_ionet_env(env: dict[str, str], where: str) -> None:
    """Every IONET_* variable names a real setting and parses as that setting."""
    from ionet.api.settings import Settings

    fields = settings_fields()
    values = {}
    for key, value in env.items():
        if not key.startswith("IONET_"):
            continue
        name = key.removeprefix("IONET_").lower()
        assert name in fields, f"{where}: {key} is not a setting (known: {sorted(fields)})"
        values[name] = str(value)
    Settings(**values)  # raises on a value the service would refuse


# --------------------------------------------------------------------------- Dockerfile


def dockerfile() -> list[tuple[str, str]]:
    """(INSTRUCTION, arguments) with continuation lines joined and comments dropped."""
    text = re.sub(r"\\\n", " ", DOCKERFILE.read_text())
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            word, _, rest = line.partition(" ")
            out.append((word.upper(), rest.strip()))
    return out


def docker_env() -> dict[str, str]:
    """ENV of the final stage."""
    stages = [i for i, (w, _) in enumerate(dockerfile()) if w == "FROM"]
    env: dict[str, str] = {}
    for word, rest in dockerfile()[stages[-1] :]:
        if word == "ENV":
            for part in shlex.split(rest):
                key, _, value = part.partition("=")
                env[key] = value
    return env


def image_uid() -> int:
    """The numeric user the image runs as (USER, with ARG defaults substituted)."""
    args: dict[str, str] = {}
    user = None
    for word, rest in dockerfile():
        if word == "ARG" and "=" in rest:
            key, _, value = rest.partition("=")
            args[key] = value
        elif word == "USER":
            user = re.sub(r"\$\{(\w+)\}|\$(\w+)", lambda m: args[m[1] or m[2]], rest)
    assert user is not None, "the image must drop root"
    return int(user.split(":")[0])


def exposed_port() -> int:
    ports = [rest for word, rest in dockerfile() if word == "EXPOSE"]
    assert len(ports) == 1, ports
    return int(ports[0].split("/")[0])


def test_dockerfile_runtime_image() -> None:
    instr = dockerfile()
    froms = [rest for word, rest in instr if word == "FROM"]
    assert froms and all("-slim" in f for f in froms), froms
    assert image_uid() >= 1000, "the image must run as an unprivileged numeric user"
    health = [rest for word, rest in instr if word == "HEALTHCHECK"]
    assert len(health) == 1 and HEALTH in health[0], health
    assert len(froms) == 2 and froms[0].endswith(" AS build"), "multi-stage: build, runtime"
    runs = " ".join(rest for word, rest in instr if word == "RUN")
    assert "torch" not in runs and "[train" not in runs and ".[" not in runs, runs
    # Dependencies only from the lock, hash-checked; the ionet wheel (models inside) alone.
    assert "--require-hashes --no-deps -r requirements.lock" in runs, runs
    assert "--require-hashes --no-deps -r requirements-build.lock" in runs, runs
    assert "pip install --no-deps /wheels/ionet-" in runs, runs
    copies = [rest.split() for word, rest in instr if word == "COPY"]
    assert any(c[-2] == "models" for c in copies), "the wheel is built with models/ inside"
    runtime = instr[[i for i, (w, _) in enumerate(instr) if w == "FROM"][-1] :]
    assert [c for w, c in runtime if w == "COPY"] == ["--from=build /opt/venv /opt/venv"]
    assert "IONET_MODELS" not in docker_env(), "the shipped models are package data"
    for c in copies:
        if any(a.startswith("--from") for a in c):
            continue
        for src in [a for a in c[:-1] if not a.startswith("--")]:
            assert (ROOT / src).exists(), f"COPY source {src} missing"
    env = docker_env()
    assert int(env["IONET_PORT"]) == exposed_port()
    assert env["IONET_HOST"] == "0.0.0.0"
    check_ionet_env(env, "Dockerfile")
    (cmd,) = [rest for word, rest in instr if word == "CMD"]
    assert json.loads(cmd)[0] == "serve"


def test_dockerignore_keeps_what_the_build_needs() -> None:
    patterns = [
        p.strip()
        for p in DOCKERIGNORE.read_text().splitlines()
        if p.strip() and not p.startswith("#")
    ]

    def ignored(path: str) -> bool:
        hit = False
        for pat in patterns:
            neg = pat.startswith("!")
            pat = pat.lstrip("!").rstrip("/")
            pure = PurePosixPath(path)
            candidates = [path, *(str(p) for p in pure.parents if str(p) != ".")]
            if any(
                fnmatch.fnmatch(c, pat) or fnmatch.fnmatch(c, pat.replace("**/", ""))
                for c in candidates
            ):
                hit = not neg
        return hit

    for needed in [
        "pyproject.toml",
        "setup.py",
        "README.md",
        "LICENSE",
        "requirements.lock",
        "requirements-build.lock",
        "service/ionet/__init__.py",
        "service/ionet/api/app.py",
        "models/manifest.json",
        "clients/web/index.html",
        "clients/web/app.js",
    ]:
        assert not ignored(needed), f".dockerignore excludes {needed}"
    for heavy in [
        ".venv/bin/python",
        ".git/HEAD",
        "tests/conftest.py",
        "out/x",
        "runs/x",
        "clients/python/pyproject.toml",
    ]:
        assert ignored(heavy), f".dockerignore lets {heavy} into the build context"


# --------------------------------------------------------------------------- compose


def compose() -> dict:
    return load_one(COMPOSE)


def mounts(service: dict) -> dict[str, str]:
    """Container path -> host path (relative to deploy/) of bind mounts."""
    out = {}
    for vol in service.get("volumes", []):
        src, dst, *_ = vol.split(":")
        if src.startswith("."):
            out[dst] = src
    return out


def test_compose_services_and_ports() -> None:
    services = compose()["services"]
    assert {"ionet", "prometheus", "grafana"} <= set(services)
    ionet = services["ionet"]
    context = (DEPLOY / ionet["build"]["context"]).resolve()
    assert (context / ionet["build"].get("dockerfile", "Dockerfile")) == DOCKERFILE
    port = exposed_port()
    assert f"{port}:{port}" in [
        str(p).rsplit(":", 2)[-2] + ":" + str(p).rsplit(":", 1)[-1] for p in ionet["ports"]
    ]
    env = {k: str(v) for k, v in ionet.get("environment", {}).items()}
    check_ionet_env(env, "docker-compose.yml")
    assert int(env.get("IONET_PORT", port)) == port
    health = " ".join(ionet["healthcheck"]["test"])
    assert f"127.0.0.1:{port}{HEALTH}" in health
    # Every service binds to loopback only on the host (ionet has no IONET_AUTH_SECRET here).
    assert "IONET_AUTH_SECRET" not in env
    for name in ("ionet", "prometheus", "grafana"):
        for p in services[name]["ports"]:
            assert str(p).startswith("127.0.0.1:"), (name, p)


def test_compose_prometheus_mounts_its_config_and_rules() -> None:
    prom = compose()["services"]["prometheus"]
    m = mounts(prom)
    flags = dict(a.removeprefix("--").split("=", 1) for a in prom["command"])
    config_in = flags["config.file"]
    assert m[config_in] == "./prometheus.yml"
    config_dir = PurePosixPath(config_in).parent
    for rule in load_one(PROM)["rule_files"]:
        # rule_files are relative to the config file, inside the container too.
        target = str(config_dir / rule)
        assert target in m, f"{rule} is not mounted at {target}"
        assert (DEPLOY / m[target]).is_file()
    for host in m.values():
        assert (DEPLOY / host).exists(), host


def test_compose_grafana_provisioning_paths() -> None:
    graf = compose()["services"]["grafana"]
    m = mounts(graf)
    assert m["/etc/grafana/provisioning"] == "./grafana/provisioning"
    providers = load_one(GRAFANA / "provisioning" / "dashboards" / "ionet.yml")["providers"]
    (provider,) = providers
    dash_dir = provider["options"]["path"]
    assert dash_dir in m, f"dashboards folder {dash_dir} not mounted"
    host_dir = DEPLOY / m[dash_dir]
    assert (host_dir / DASHBOARD.name).resolve() == DASHBOARD.resolve()
    home = graf["environment"]["GF_DASHBOARDS_DEFAULT_HOME_DASHBOARD_PATH"]
    assert home == f"{dash_dir}/{DASHBOARD.name}"


# --------------------------------------------------------------------------- Prometheus


def test_prometheus_scrapes_the_compose_service() -> None:
    config = load_one(PROM)
    (job,) = [j for j in config["scrape_configs"] if j["job_name"] == "ionet"]
    assert job.get("metrics_path", "/metrics") == METRICS
    (static,) = job["static_configs"]
    assert static["targets"] == [f"ionet:{exposed_port()}"]
    assert "ionet" in compose()["services"]


@pytest.mark.skipif(shutil.which("promtool") is None, reason="promtool not installed")
def test_promtool_accepts_config_and_rules() -> None:
    for args in (["check", "config", str(PROM)], ["check", "rules", str(ALERTS)]):
        done = subprocess.run(["promtool", *args], capture_output=True, text=True, timeout=60)
        assert done.returncode == 0, done.stdout + done.stderr


def test_alert_rules_use_contract_metrics() -> None:
    rules = [r for g in load_one(ALERTS)["groups"] for r in g["rules"]]
    assert {r["alert"] for r in rules} >= {"IonetDown", "IonetPoseLatencyHigh"}
    for r in rules:
        assert r["labels"]["severity"] in ("warning", "critical")
        assert metric_names(r["expr"]) <= METRIC_NAMES | {"up"}, r["expr"]


# --------------------------------------------------------------------------- Grafana


def dashboard() -> dict:
    return json.loads(DASHBOARD.read_text())


PROMQL_WORDS = {
    "sum",
    "by",
    "rate",
    "histogram_quantile",
    "or",
    "vector",
    "le",
    "model",
    "code",
    "reason",
    "job",
    "up",
    "and",
    "on",
    "without",
    "max",
    "min",
    "avg",
    "increase",
    "label_values",
    "bool",
    "result",
    "count",
    "route",
    "status",
    "version",
    "precision",
    "sha256",
}


def metric_names(expr: str) -> set[str]:
    """Identifiers in `expr` that name metrics (not functions, labels or label values)."""
    expr = re.sub(r'"[^"]*"', "", expr)  # label values
    expr = re.sub(r"\[[^\]]*\]", "", expr)  # range selectors
    words = set(re.findall(r"[a-zA-Z_:][a-zA-Z0-9_:]*", expr)) - PROMQL_WORDS
    out = set()
    for w in words:
        base = re.sub(r"_(bucket|sum|count)$", "", w)
        out.add(base if base in HISTOGRAMS else w)
    return out


def test_dashboard_datasource_is_the_provisioned_one() -> None:
    (ds,) = load_one(GRAFANA / "provisioning" / "datasources" / "prometheus.yml")["datasources"]
    assert ds["uid"] == DATASOURCE_UID and ds["type"] == "prometheus"
    services = compose()["services"]
    assert ds["url"] == "http://prometheus:9090" and "prometheus" in services
    listen = [a for a in services["prometheus"]["command"] if "web.listen-address" in a]
    assert listen == ["--web.listen-address=0.0.0.0:9090"]
    dash = dashboard()
    refs = [p["datasource"] for p in dash["panels"] if "datasource" in p]
    refs += [t["datasource"] for p in dash["panels"] for t in p.get("targets", [])]
    refs += [v["datasource"] for v in dash["templating"]["list"]]
    assert refs and all(r == {"type": "prometheus", "uid": DATASOURCE_UID} for r in refs), refs


def test_dashboard_panels_cover_the_metric_contract() -> None:
    dash = dashboard()
    panels = [p for p in dash["panels"] if p["type"] != "row"]
    ids = [p["id"] for p in dash["panels"]]
    assert len(ids) == len(set(ids)), "duplicate panel ids"
    used: set[str] = set()
    cells: set[tuple[int, int]] = set()
    for p in dash["panels"]:
        g = p["gridPos"]
        assert g["x"] >= 0 and g["x"] + g["w"] <= 24, p["title"]
        for x in range(g["x"], g["x"] + g["w"]):
            for y in range(g["y"], g["y"] + g["h"]):
                assert (x, y) not in cells, f"{p['title']} overlaps another panel"
                cells.add((x, y))
    for p in panels:
        assert p["targets"], p["title"]
        assert p["fieldConfig"]["defaults"].get("unit"), f"{p['title']} has no unit"
        for t in p["targets"]:
            names = metric_names(t["expr"])
            assert names <= METRIC_NAMES, f"{p['title']}: unknown metric in {t['expr']}"
            used |= names
            for window in re.findall(r"\[([^\]]+)\]", t["expr"]):
                assert window == "1m", t["expr"]
            for hist in HISTOGRAMS:
                assert not re.search(rf"\b{hist}\b(?!_)", t["expr"]), t["expr"]
    assert used == METRIC_NAMES, f"no panel for {sorted(METRIC_NAMES - used)}"
    titles = " ".join(p["title"].lower() for p in panels)
    for word in (
        "latency",
        "queue",
        "inference",
        "batch",
        "sessions",
        "errors",
        "dropped",
        "switches",
        "windows",
        "poses",
    ):
        assert word in titles, word
    latency = next(p for p in panels if p["title"].startswith("Pose latency ("))
    exprs = [t["expr"] for t in latency["targets"]]
    for q in ("0.5", "0.95", "0.99"):
        assert any(e.startswith(f"histogram_quantile({q},") for e in exprs), exprs


# --------------------------------------------------------------------------- Kubernetes


def test_kustomization_lists_every_manifest() -> None:
    kust = k8s()["Kustomization"]
    files = {p.name for p in K8S.glob("*.yaml")} - {"kustomization.yaml"}
    folders = {r for r in kust["resources"] if not r.endswith(".yaml")}
    assert set(kust["resources"]) - folders == files
    for folder in folders:  # a component of its own (Redis), with its own kustomization
        (sub,) = load_yaml(K8S / folder / "kustomization.yaml")
        assert set(sub["resources"]) == {p.name for p in (K8S / folder).glob("*.yaml")} - {
            "kustomization.yaml"
        }
    (image,) = kust["images"]
    assert container()["image"].split(":")[0] == image["name"]


def test_deployment_probes_ports_and_security() -> None:
    c = container()
    port = exposed_port()
    (http,) = [p for p in c["ports"] if p["name"] == "http"]
    assert http["containerPort"] == port
    assert c["readinessProbe"]["httpGet"] == {"path": READY, "port": "http"}
    assert c["livenessProbe"]["httpGet"] == {"path": HEALTH, "port": "http"}
    assert c["startupProbe"]["httpGet"]["path"] == HEALTH
    pod = k8s()["Deployment"]["spec"]["template"]
    ann = pod["metadata"]["annotations"]
    assert ann["prometheus.io/port"] == str(port) and ann["prometheus.io/path"] == METRICS
    sec = pod["spec"]["securityContext"]
    assert sec["runAsNonRoot"] is True and sec["runAsUser"] == image_uid()
    assert c["securityContext"]["readOnlyRootFilesystem"] is True
    # A read-only root needs a writable /tmp (temporary files of the libraries).
    assert any(m["mountPath"] == "/tmp" for m in c["volumeMounts"])
    assert c["resources"]["requests"]["cpu"] == c["resources"]["limits"]["cpu"]


def test_configmap_settings_are_real_and_match_the_port() -> None:
    data = k8s()["ConfigMap"]["data"]
    check_ionet_env(data, "configmap.yaml")
    assert int(data["IONET_PORT"]) == exposed_port()
    assert data["IONET_HOST"] == "0.0.0.0"
    (ref,) = container()["envFrom"]
    assert ref["configMapRef"]["name"] == k8s()["ConfigMap"]["metadata"]["name"]


def test_sessions_survive_on_kubernetes() -> None:
    """Auth from a Secret, checkpoints in the Redis the manifests run, a drain that fits the
    grace period, and an ingress hashing on the device id."""
    c = container()
    env = {e["name"]: e for e in c["env"]}
    ref = env["IONET_AUTH_SECRET"]["valueFrom"]["secretKeyRef"]
    assert ref == {"name": "ionet-auth", "key": "IONET_AUTH_SECRET"}
    data = k8s()["ConfigMap"]["data"]
    # At most what the pod's CPUs serve: the measured capacity per core (benchmarks.md).
    cpus = int(c["resources"]["limits"]["cpu"])
    assert int(data["IONET_MAX_SESSIONS"]) <= cpus * PER_CORE
    redis = {
        d["kind"]: d
        for d in load_yaml(K8S / "redis" / "deployment.yaml")
        + load_yaml(K8S / "redis" / "service.yaml")
    }
    svc = redis["Service"]
    host, port = data["IONET_STATE_URL"].removeprefix("redis://").split("/")[0].split(":")
    assert (host, int(port)) == (svc["metadata"]["name"], svc["spec"]["ports"][0]["port"])
    pod = redis["Deployment"]["spec"]["template"]["metadata"]["labels"]
    assert svc["spec"]["selector"].items() <= pod.items()
    assert not k8s()["Service"]["spec"]["selector"].items() <= pod.items()  # not an ionet pod
    spec = k8s()["Deployment"]["spec"]["template"]["spec"]
    (_, pause) = c["lifecycle"]["preStop"]["exec"]["command"]
    assert int(pause) + float(data["IONET_DRAIN_TIMEOUT_S"]) < spec["terminationGracePeriodSeconds"]
    ann = k8s()["Ingress"]["metadata"]["annotations"]
    assert ann["nginx.ingress.kubernetes.io/upstream-hash-by"] == "$arg_device_id"
    (rule,) = k8s()["Ingress"]["spec"]["rules"]
    (path,) = rule["http"]["paths"]
    assert path["backend"]["service"]["name"] == k8s()["Service"]["metadata"]["name"]


def test_service_hpa_and_pdb_select_the_deployment() -> None:
    dep = k8s()["Deployment"]
    labels = dep["spec"]["template"]["metadata"]["labels"]
    assert dep["spec"]["selector"]["matchLabels"].items() <= labels.items()
    svc = k8s()["Service"]
    assert svc["spec"]["selector"].items() <= labels.items()
    (port,) = svc["spec"]["ports"]
    assert port["targetPort"] in [p["name"] for p in container()["ports"]]
    hpa = k8s()["HorizontalPodAutoscaler"]
    ref = hpa["spec"]["scaleTargetRef"]
    assert (ref["kind"], ref["name"]) == ("Deployment", dep["metadata"]["name"])
    assert 1 <= hpa["spec"]["minReplicas"] <= hpa["spec"]["maxReplicas"]
    pdb = k8s()["PodDisruptionBudget"]
    assert pdb["spec"]["selector"]["matchLabels"].items() <= labels.items()
    assert pdb["spec"]["minAvailable"] < hpa["spec"]["minReplicas"]
    namespaces = {
        d["metadata"].get("namespace")
        for k, d in k8s().items()
        if k not in ("Namespace", "Kustomization")
    }
    assert namespaces == {k8s()["Namespace"]["metadata"]["name"]}
