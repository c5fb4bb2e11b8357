"""Every results file names the machine and software it was measured with."""

from __future__ import annotations

import json

from bench import harness


def test_results_record_the_installed_zenoh_version(tmp_path, monkeypatch):
    monkeypatch.setattr(harness, "RESULTS", tmp_path)
    data = json.loads(harness.write_result("demo", {"figure": 1.0}).read_text())
    version = data["machine"]["zenoh"]
    major, minor = (int(part) for part in version.split(".")[:2])
    assert (1, 10) <= (major, minor) < (2, 0), version  # the range pyproject.toml requires
    assert data["figure"] == 1.0
