"""The stored pipeline results (docs/pipeline_results/) and the pip constraints that reproduce them agree; ``mrjax
--version`` prints the versions a results file records.

docs/reproduction.md quotes these files; requirements/pipeline-results.txt names the versions to install to
rerun them. A file regenerated under other versions, or a constraints line left behind, fails here.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RESULTS = sorted((ROOT / "docs" / "pipeline_results").glob("*/results.json"))


def _pins() -> dict:
    pins = {}
    for line in (ROOT / "requirements" / "pipeline-results.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, _, version = line.partition("==")
            assert version, f"not an exact pin: {line!r}"
            pins[name.strip().lower()] = version.strip()
    return pins


def test_constraints_pin_mujoco_and_jax():
    pins = _pins()
    assert {"mujoco", "mujoco-mjx", "jax", "jaxlib"} <= set(pins)
    assert pins["mujoco"] == pins["mujoco-mjx"]


@pytest.mark.parametrize("path", RESULTS, ids=[p.parent.name for p in RESULTS])
def test_stored_result_made_with_pinned_versions(path):
    text = path.read_text()
    result = json.loads(text)
    prov = result.get("provenance")
    assert prov is not None, f"{path.parent.name}: no provenance (regenerate it)"
    versions = {k.lower(): v for k, v in prov["versions"].items()}
    wrong = {k: (versions.get(k), v) for k, v in _pins().items() if versions.get(k) != v}
    assert not wrong, f"{path.parent.name}: (stored, pinned) versions differ: {wrong}"
    assert prov["backend"] == "cpu"
    assert "/tmp/" not in text, f"{path.parent.name}: a temporary path is stored"
    for m in result.get("maps", []):  # relative to the results' folder (a few are committed: docs/reproduction.md)
        assert not Path(m).is_absolute() and Path(m).parts[0] == "maps" and ".." not in Path(m).parts, m


def test_cli_version_prints_the_running_versions(capsys):
    import jax
    import mujoco

    from mrjax.cli import main

    assert main(["--version"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["versions"]["mujoco"] == mujoco.__version__ and out["versions"]["jax"] == jax.__version__
    assert out["backend"] == jax.default_backend()
