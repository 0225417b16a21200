"""The container files against the project: Dockerfile, docker-compose.yml, .dockerignore.

No Docker engine runs here, so nothing is built: the files are parsed and checked against what
they name (the settings, the ``vergecal`` command, the files they copy, the versions the
project pins, the Makefile's dashboard build, the run-time Debian packages).
"""

from __future__ import annotations

import fnmatch
import json
import re
import shlex
import subprocess
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import yaml

from backend.cli.main import build_parser
from backend.cli.serve import run_serve
from backend.config import Settings
from backend.hardware_checks import check_camera_url, check_serial_url

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class Stage:
    """One ``FROM`` stage of the Dockerfile: its base image, name and instructions."""

    image: str
    name: str | None
    instructions: list[tuple[str, str]] = field(default_factory=list)

    def all(self, keyword: str) -> list[str]:
        """The arguments of every ``keyword`` instruction of the stage, in order."""
        return [rest for key, rest in self.instructions if key == keyword]


def dockerfile_stages(text: str) -> list[Stage]:
    """Parse a Dockerfile into stages (comments dropped, ``\\`` continuations joined)."""
    logical: list[str] = []
    pending = ""
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if line.endswith("\\"):
            pending += line[:-1] + " "
            continue
        logical.append(pending + line)
        pending = ""
    assert not pending, "the Dockerfile ends inside a continued line"
    stages: list[Stage] = []
    for line in logical:
        keyword, _, rest = line.partition(" ")
        keyword, rest = keyword.upper(), rest.strip()
        if keyword == "FROM":
            parts = rest.split()
            name = parts[2] if len(parts) == 3 and parts[1].upper() == "AS" else None
            stages.append(Stage(parts[0], name))
        else:
            assert stages, f"{keyword} before FROM"
            stages[-1].instructions.append((keyword, rest))
    return stages


def exec_form(rest: str) -> list[str]:
    """A CMD/HEALTHCHECK argument in exec (JSON) form."""
    value = json.loads(rest)
    assert isinstance(value, list) and all(isinstance(v, str) for v in value), rest
    return value


def env_pairs(rest: str) -> dict[str, str]:
    """``ENV A=1 B=2`` as a dict."""
    return dict(item.split("=", 1) for item in shlex.split(rest))


def copy_sources(rest: str) -> tuple[list[str], str, dict[str, str]]:
    """A COPY's sources, destination and ``--flags``."""
    words = shlex.split(rest)
    flags = dict(w[2:].split("=", 1) for w in words if w.startswith("--"))
    paths = [w for w in words if not w.startswith("--")]
    return paths[:-1], paths[-1], flags


@pytest.fixture(scope="module")
def stages() -> list[Stage]:
    return dockerfile_stages((ROOT / "Dockerfile").read_text())


@pytest.fixture(scope="module")
def compose() -> dict[str, Any]:
    return yaml.safe_load((ROOT / "docker-compose.yml").read_text())


@pytest.fixture(scope="module")
def service(compose: dict[str, Any]) -> dict[str, Any]:
    assert list(compose["services"]) == ["vergecal"], "one service, vergecal (db is commented)"
    return compose["services"]["vergecal"]


def default(name: str) -> Any:
    """A setting's default (not the environment's value)."""
    return Settings.model_fields[name].default


def test_ports_are_the_settings_defaults(stages: list[Stage], service: dict[str, Any]) -> None:
    wanted = {default("port"), default("viewer_port")}
    exposed = {int(p) for rest in stages[-1].all("EXPOSE") for p in rest.split()}
    assert exposed == wanted
    published = {}
    for mapping in service["ports"]:
        *host, container = str(mapping).split(":")
        published[int(container)] = host
    assert set(published) == wanted
    for port, host in published.items():
        assert host[-1] == str(port), f"container port {port} published as {host}"


def test_the_command_is_vergecal_serve_on_every_address(
    stages: list[Stage], service: dict[str, Any]
) -> None:
    (cmd,) = stages[-1].all("CMD")
    command = exec_form(cmd)
    assert service["command"] == command, "compose runs the image's own command"
    assert command[0] == "vergecal"
    scripts = re.search(r'^vergecal = "([\w.:]+)"', (ROOT / "pyproject.toml").read_text(), re.M)
    assert scripts and scripts.group(1) == "backend.cli.main:main"
    args = build_parser().parse_args(command[1:])  # a real command line of `vergecal`
    assert args.run is run_serve
    assert args.host == "0.0.0.0"  # reachable from outside the container
    assert args.port in (None, default("port")) and not args.check


def test_every_copy_source_exists_and_is_sent_to_the_build(stages: list[Stage]) -> None:
    patterns = [
        line.strip()
        for line in (ROOT / ".dockerignore").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    ]
    assert not [p for p in patterns if p.startswith("!")], "no exceptions: keep it plain"

    def ignored(path: str) -> bool:
        parts = Path(path).parts
        prefixes = ["/".join(parts[: i + 1]) for i in range(len(parts))]
        for pattern in patterns:
            bare = pattern.removeprefix("**/")
            for prefix in prefixes:
                if fnmatch.fnmatch(prefix, pattern) or (
                    pattern.startswith("**/") and fnmatch.fnmatch(Path(prefix).name, bare)
                ):
                    return True
        return False

    tracked = subprocess.run(
        ["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=False
    ).stdout.split()
    copied = 0
    names = {s.name for s in stages if s.name}
    for stage in stages:
        workdir = ""
        for keyword, rest in stage.instructions:
            if keyword == "WORKDIR":
                workdir = rest
            if keyword != "COPY":
                continue
            sources, _, flags = copy_sources(rest)
            if "from" in flags:
                assert flags["from"] in names, f"COPY --from={flags['from']}: no such stage"
                continue
            for source in sources:
                assert (ROOT / source).exists(), f"COPY {source}: not in the repository"
                assert not ignored(source), f"COPY {source}: excluded by .dockerignore"
                under = [f for f in tracked if f == source or f.startswith(source + "/")]
                assert not [f for f in under if ignored(f)], f"{source}: files .dockerignored"
                copied += 1
        assert workdir, f"stage {stage.image}: no WORKDIR"
    assert copied >= 8
    for needed in ("frontend/src/main.ts", "hw/protocol", "calib_store/migrations"):
        assert not ignored(needed), needed


def test_the_dashboard_is_built_as_the_makefile_does(stages: list[Stage]) -> None:
    (node,) = [s for s in stages if s.image.startswith("node:")]
    runs = " && ".join(node.all("RUN"))
    makefile = (ROOT / "Makefile").read_text()
    recipe = re.search(r"^frontend/dist/index.html:.*\n\t(.+)$", makefile, re.M)
    assert recipe, "the Makefile's dashboard rule"
    for step in recipe.group(1).removeprefix("cd frontend && ").split(" && "):
        assert step in runs, f"the Makefile's {step!r} is not in the node stage"
    assert "npm ci" in runs
    final = stages[-1]
    dist = [copy_sources(r) for r in final.all("COPY") if "--from=" + str(node.name) in r]
    assert dist, "the built dashboard is copied into the service image"
    (_, destination, _) = dist[0]
    env = {k: v for rest in final.all("ENV") for k, v in env_pairs(rest).items()}
    assert env["VERGECAL_FRONTEND_DIR"] == destination


def test_versions_agree_with_the_project(stages: list[Stage]) -> None:
    python = re.fullmatch(r"python:(\d+)\.(\d+)-slim-(bookworm|trixie)", stages[-1].image)
    assert python, stages[-1].image
    pyproject = (ROOT / "pyproject.toml").read_text()
    requires = re.search(r'requires-python = ">=(\d+)\.(\d+),<', pyproject)
    assert requires and python.groups()[:2] == requires.groups()
    assert f"PYTHON ?= python{python[1]}.{python[2]}" in (ROOT / "Makefile").read_text()
    (node,) = [s for s in stages if s.image.startswith("node:")]
    version = re.fullmatch(r"node:(\d+)\.(\d+)-(bookworm|trixie)-slim", node.image)
    assert version, node.image
    engines = json.loads((ROOT / "frontend" / "package.json").read_text())["engines"]["node"]
    low = re.fullmatch(r">=(\d+)\.(\d+)", engines)
    assert low and tuple(map(int, version.groups()[:2])) >= tuple(map(int, low.groups()))


def test_run_time_packages_and_install(stages: list[Stage]) -> None:
    final = stages[-1]
    runs = " ".join(final.all("RUN"))
    deps = (ROOT / "scripts" / "system-deps.sh").read_text()
    line = re.search(r"^# ([\w.+\- ]+) : open3d", deps, re.M)
    assert line, "system-deps.sh names open3d's libraries"
    for package in line.group(1).split():
        assert re.search(rf"\b{re.escape(package)}\b", runs), f"{package} not installed"
    for unwanted in ("arduino", "simavr", "gcc-avr", "chromium", "nodejs"):
        assert unwanted not in runs, f"{unwanted}: not needed to serve"
    assert "pip install --no-cache-dir -c constraints.txt ." in runs
    assert final.all("USER") and final.all("USER")[-1] not in ("root", "0")
    (check,) = final.all("HEALTHCHECK")
    assert "/api/health" in check
    paths = json.loads((ROOT / "frontend" / "src" / "api" / "openapi.json").read_text())["paths"]
    assert "/api/health" in paths


def test_environment_names_real_settings(stages: list[Stage], service: dict[str, Any]) -> None:
    known = {f"VERGECAL_{name.upper()}" for name in Settings.model_fields}
    environment = service["environment"]
    text = (ROOT / "docker-compose.yml").read_text()
    commented = dict(re.findall(r'^\s*#\s*(VERGECAL_\w+):\s*"?([^"\n]*)"?$', text, re.M))
    dockerfile_env = {
        k for rest in stages[-1].all("ENV") for k in env_pairs(rest) if k.startswith("VERGECAL_")
    }
    for name in {*environment, *commented, *dockerfile_env}:
        assert name in known, f"{name} is not a setting"
    # the values are good ones: the simulated rig by default, the real rig's commented URLs
    settings = Settings(**{k.removeprefix("VERGECAL_").lower(): v for k, v in environment.items()})
    assert settings.serial == "sim" and settings.cameras.startswith("sim://")
    for url in (settings.cameras, commented["VERGECAL_CAMERAS"]):
        check_camera_url(url)
    check_serial_url(commented["VERGECAL_SERIAL"])
    assert "/dev/ttyUSB0" in commented["VERGECAL_SERIAL"]
    for device in ("/dev/ttyUSB0", "/dev/video0", "/dev/video1"):
        assert re.search(rf"^\s*#\s*- {device}:{device}$", text, re.M), device
    for group in ("dialout", "video"):
        assert re.search(rf"^\s*#\s*- {group}$", text, re.M), group
    assert re.search(r"^\s*#\s*db:$", text, re.M), "the PostgreSQL service, commented"


def test_the_data_directory_is_the_named_volume(
    stages: list[Stage], compose: dict[str, Any], service: dict[str, Any]
) -> None:
    data_dir = service["environment"]["VERGECAL_DATA_DIR"]
    mounts = dict(str(v).split(":", 1)[::-1] for v in service["volumes"])
    volume = mounts[data_dir]
    assert volume in compose["volumes"], "a named volume, not a host folder"
    env = {k: v for rest in stages[-1].all("ENV") for k, v in env_pairs(rest).items()}
    assert env["VERGECAL_DATA_DIR"] == data_dir
    assert data_dir in " ".join(stages[-1].all("VOLUME"))
