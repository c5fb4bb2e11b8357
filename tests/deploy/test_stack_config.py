"""deploy/tello.toml configures the whole stack: every section is valid for its service."""

from __future__ import annotations

import importlib
import inspect
import tomllib
from pathlib import Path

import pytest

from common.config import Section, load_section
from common.pads import PadLayout
from deploy.run_all import parse_args
from tests.support import ROOT, run_module

STACK = ROOT / "deploy" / "tello.toml"
SERVICES = ("sim", "driver", "twin", "rrn", "mission", "teleop")


def section_model(service: str) -> type[Section]:
    module = importlib.import_module(f"services.{service}.config")
    models = [
        cls
        for _, cls in inspect.getmembers(module, inspect.isclass)
        if issubclass(cls, Section) and cls is not Section and cls.__module__ == module.__name__
    ]
    assert len(models) == 1, f"services.{service}.config: expected one Section, found {models}"
    return models[0]


@pytest.mark.parametrize("service", SERVICES)
def test_each_section_of_the_example_is_valid_for_its_service(service: str):
    if not (ROOT / "services" / service / "config.py").is_file():
        pytest.skip(f"services/{service} has no config yet")
    sections = tomllib.loads(STACK.read_text())
    assert service in sections, f"deploy/tello.toml has no [{service}] section"
    cfg = load_section(section_model(service), STACK, service)
    defaults = section_model(service)()
    # The example documents the defaults: every value it sets is the default.
    for name in sections[service]:
        assert getattr(cfg, name) == getattr(defaults, name), f"[{service}] {name} differs from the default"


def test_the_pad_layout_of_the_example_is_the_default():
    assert load_section(PadLayout, STACK, "pads") == PadLayout()


def test_run_all_reads_the_stack_section_and_flags_win(tmp_path: Path):
    opts = parse_args(["--config", str(STACK)])
    assert (opts.drones, opts.port, opts.sim_ip) == (1, 7447, "127.0.1.1")
    assert parse_args(["--config", str(STACK), "--drones", "4"]).drones == 4


def test_a_wrong_stack_value_names_the_field(tmp_path: Path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[stack]\ndrones = "many"\n')
    with pytest.raises(SystemExit):
        parse_args(["--config", str(bad)])
    assert "drones" in capsys.readouterr().err


@pytest.mark.timeout(60)
def test_a_wrong_service_value_stops_it_at_start_up_naming_the_field(tmp_path: Path):
    if not (ROOT / "services" / "twin" / "__main__.py").is_file():
        pytest.skip("needs services/twin")
    bad = tmp_path / "bad.toml"
    bad.write_text(STACK.read_text().replace("stale_after_s = 0.5", "stale_after_s = -1"))
    out = run_module("services.twin", "--config", str(bad), "--zenoh", "tcp/127.0.0.1:1")
    assert out.returncode == 2
    assert "stale_after_s" in out.stderr and len(out.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("name", ["router", "site-router", "client", "site-client"])
def test_the_zenoh_configs_in_deploy_load_and_stay_on_loopback_without_multicast(name: str):
    import json

    import zenoh

    conf = zenoh.Config.from_file(str(ROOT / "deploy" / f"{name}.json5"))
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    # An unset listen list reads back as zenoh's per-mode default map: only lists are ours.
    endpoints = [
        e
        for key in ("listen/endpoints", "connect/endpoints")
        if isinstance(value := json.loads(conf.get_json(key)), list)
        for e in value
    ]
    assert endpoints and all(e.startswith("tcp/127.0.0.1:") for e in endpoints)
    assert json.loads(conf.get_json("mode")) == ("router" if "router" in name else "client")
