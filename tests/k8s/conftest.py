"""Shared fixtures for the Kubernetes manifest checks: render each overlay once with kubectl."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
K8S = ROOT / "deploy" / "k8s"
OVERLAYS = ["dev", "fleet", "vllm"]


def kubectl() -> str:
    path = shutil.which("kubectl")
    if path is None:
        pytest.skip("kubectl is not installed (Debian: apt-get install kubectl); cannot render the kustomize overlays")
    return path


def render(overlay: str) -> list[dict]:
    """`kubectl kustomize` one overlay; a render error fails the test with kubectl's message."""
    proc = subprocess.run([kubectl(), "kustomize", str(K8S / "overlays" / overlay)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, f"kubectl kustomize {overlay} failed:\n{proc.stderr}"
    return [d for d in yaml.safe_load_all(proc.stdout) if d]


_CACHE: dict[str, list[dict]] = {}


@pytest.fixture(params=OVERLAYS)
def overlay(request: pytest.FixtureRequest) -> tuple[str, list[dict]]:
    name = request.param
    if name not in _CACHE:
        _CACHE[name] = render(name)
    return name, _CACHE[name]


@pytest.fixture
def rendered() -> dict[str, list[dict]]:
    for name in OVERLAYS:
        if name not in _CACHE:
            _CACHE[name] = render(name)
    return _CACHE


@pytest.fixture
def kubectl_bin() -> str:
    return kubectl()
