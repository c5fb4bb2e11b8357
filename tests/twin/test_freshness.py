from common.models import FlightState
from services.twin.config import TwinConfig
from services.twin.freshness import Change, Freshness
from services.twin.twin import DroneTwin
from tests.twin.frames import T0, Clock, frame


def test_goes_stale_once_after_the_threshold_and_fresh_when_frames_return():
    f = Freshness(0.5)
    assert f.stale  # nothing yet is not fresh
    assert f.on_frame(10.0) is None  # the first frame is not a recovery
    assert f.check(10.5) is None
    assert f.check(10.51) is Change.STALE
    assert f.check(11.0) is None  # said once
    assert f.stale and f.times_stale == 1
    assert f.on_frame(11.2) is Change.FRESH
    assert not f.stale
    assert f.on_frame(11.3) is None


def test_age_counts_from_the_last_frame():
    f = Freshness(0.5)
    assert f.age(5.0) is None
    f.on_frame(5.0)
    assert f.age(5.25) == 0.25


def test_a_stale_twin_says_so_in_its_pose_and_flight_state_and_recovers():
    clock = Clock()
    twin = DroneTwin("1", TwinConfig(stale_after_s=0.5), None, wall=clock, mono=clock)
    for k in range(5):
        clock.now = T0 + k / 10
        twin.on_frame(frame(k / 10, k))
    assert twin.pose().flight_state is FlightState.STANDBY and not twin.pose().stale
    clock.now += 0.4
    assert twin.check() is None
    clock.now += 0.2
    checked = twin.check()
    assert checked is not None
    pose, event = checked
    assert pose.stale and pose.flight_state is FlightState.UNKNOWN
    assert event.type == "stale" and event.id == "1"
    assert twin.pose().stale and twin.state().freshness.stale
    pose, events = twin.on_frame(frame(1.2, 5))
    assert not pose.stale and pose.flight_state is FlightState.STANDBY
    assert [e.type for e in events] == ["fresh"]
