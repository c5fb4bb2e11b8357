from __future__ import annotations

from collections.abc import Iterator

import pytest
import zenoh

from tests.support import Processes, client_config, start_router


@pytest.fixture
def procs(tmp_path, request) -> Iterator[Processes]:
    group = Processes(tmp_path)
    try:
        yield group
    finally:
        group.stop_all()
        rep = getattr(request.node, "rep_call", None)
        if rep is not None and rep.failed:
            print(group.dump_logs())


@pytest.hookimpl(hookwrapper=True, tryfirst=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    setattr(item, "rep_" + rep.when, rep)


@pytest.fixture
def router(procs: Processes) -> str:
    """A fresh tello-router on a free port; the endpoint string."""
    return start_router(procs)


@pytest.fixture
def zsession(router: str) -> Iterator[zenoh.Session]:
    with zenoh.open(client_config(router)) as session:
        yield session


# A test is end-to-end (marked `e2e`) when it starts processes or a router: through the
# shared fixtures, or in a module that starts its own (its globals hold a process helper).
E2E_FIXTURES = {"procs", "cstack"}
E2E_MODULE_NAMES = {"Processes", "subprocess", "start_router", "run_module", "PtyTeleop", "RunningSim"}


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        module = getattr(item, "module", None)
        names = set(vars(module)) if module is not None else set()
        if E2E_FIXTURES & set(getattr(item, "fixturenames", ())) or E2E_MODULE_NAMES & names:
            item.add_marker(pytest.mark.e2e)
