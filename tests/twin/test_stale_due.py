"""When a twin can next go stale: the moment the twin's process waits for instead of polling."""

from services.twin.config import TwinConfig
from services.twin.freshness import Change, Freshness
from services.twin.twin import DroneTwin
from tests.twin.frames import T0, Clock, frame


def test_the_stale_moment_follows_the_last_frame_and_vanishes_once_stale():
    f = Freshness(0.5)
    assert f.due() is None  # no frame yet: nothing can go stale
    f.on_frame(10.0)
    f.on_frame(10.1)
    assert f.due() == 10.6
    assert f.check(10.6 + 1e-6) is Change.STALE
    assert f.due() is None  # already stale: the next frame sets a new moment
    f.on_frame(11.0)
    assert f.due() == 11.5


def test_a_twin_is_found_stale_when_checked_at_its_stale_moment():
    clock = Clock()
    twin = DroneTwin("1", TwinConfig(stale_after_s=0.5), None, wall=clock, mono=clock)
    assert twin.stale_due() is None
    twin.on_frame(frame(0.0))
    due = twin.stale_due()
    assert due == T0 + 0.5
    clock.now = due + 1e-6
    assert twin.check() is not None
    assert twin.stale_due() is None
