"""The benchmarks' plumbing works: a tiny twin-accuracy run writes a result file with the promised keys.

Figures themselves are never asserted here (bench/ prints them); only that
a run completes and its JSON has the shape docs/performance.md relies on.
"""

from __future__ import annotations

import json

import pytest

from bench import measurement, reporting, twin_accuracy

ROUTE_KEYS = {
    "path_m",
    "final_error_m",
    "mean_error_m",
    "max_error_m",
    "baseline_final_error_m",
    "flight_state_agreement",
}


@pytest.mark.timeout(60)
def test_twin_accuracy_writes_every_route_with_the_promised_keys(tmp_path, monkeypatch):
    monkeypatch.setattr(reporting, "RESULTS", tmp_path)
    result = twin_accuracy.run(seeds=1, plots=False)
    path = reporting.write_result("twin_accuracy", result)

    data = json.loads(path.read_text())
    assert set(data["routes"]) >= {"thesis_rectangle_stops", "thesis_rectangle_no_stops", "thesis_l"}
    for name, route in data["routes"].items():
        assert ROUTE_KEYS <= set(route), name
        assert route["path_m"] > 5.0, name
    assert data["machine"]["cores"] >= 1


def test_percentiles_of_known_values():
    p = measurement.percentiles([float(v) for v in range(1, 101)])
    assert p["max"] == 100.0
    assert 50.0 <= p["p50"] <= 51.0
    assert 99.0 <= p["p99"] <= 100.0


@pytest.mark.timeout(120)
def test_the_rrn_experiment_records_and_repeats_the_thesis_l_in_both_modes(tmp_path):
    from bench import rrn_experiment

    _, results = rrn_experiment.experiment(
        1, 7, rrn_experiment.SLOW_DRIFT_MPS, "dm/s", tmp_path / "route.csv"
    )
    for mode in ("open", "closed"):
        summary = results[mode].summary()
        assert summary["repeats"] == 1, mode
        assert len(summary["mean_twin_deviation_per_command"]) == len(rrn_experiment.TABLE_7_1), mode
