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


# The fixtures that start processes or a router: a test using any of them is end-to-end.
E2E_FIXTURES = {"procs", "cstack"}


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark `e2e` every test that starts processes through the shared fixtures (others mark their module)."""
    for item in items:
        if E2E_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.e2e)
