"""The thesis's three routes (and the project's own) flown in the sim's model with its default noise, against its truth.

Bounds (issue 4): final position error <= 10 cm, error along the route <= 5 %
of the distance flown so far (counted from 1 m, so that take-off jitter over
the first centimetres is not a percentage of nothing), and flight-state
agreement >= 95 % of frames outside 0.3 s around each truth transition.

With the default dm/s velocities, a slow drift below the 0.1 m/s resolution
is invisible in the state stream, so the final error depends on how far the
sim's seeded drift wanders: seed 0 (the sim's default) is held to 10 cm; the
other seeds are held to the 5 % bound, and to 10 cm when the stream is in
cm/s (sim and twin configured alike).
"""

import pytest

from services.sim.config import SimConfig
from services.twin.config import TwinConfig
from tests.twin.routes import ROUTES, THESIS_L, THESIS_ROUTES, Flight, Hold, fly

FINAL_M = 0.10
ALONG = 0.05
AGREEMENT = 0.95


def assert_along_route(flight: Flight) -> None:
    for err, flown, s in zip(flight.errors(), flight.flown(), flight.samples):
        assert err <= ALONG * max(flown, 1.0), (
            f"error {err:.3f} m after {flown:.2f} m flown (t={s.truth.t:.1f})"
        )


@pytest.mark.parametrize("route", sorted(ROUTES))
def test_route_with_default_noise_ends_within_10_cm_and_agrees_on_flight_state(route: str):
    flight = fly(ROUTES[route])
    assert flight.errors()[-1] <= FINAL_M
    assert_along_route(flight)
    assert flight.agreement() >= AGREEMENT, flight.disagreements()[:10]


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
@pytest.mark.parametrize("route", sorted(ROUTES))
def test_other_seeds_stay_within_5_percent_of_the_distance_flown(route: str, seed: int):
    flight = fly(ROUTES[route], seed=seed)
    assert_along_route(flight)
    assert flight.agreement() >= AGREEMENT, flight.disagreements()[:10]


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
@pytest.mark.parametrize("route", sorted(ROUTES))
def test_with_cm_per_s_velocities_every_seed_ends_within_10_cm(route: str, seed: int):
    flight = fly(
        ROUTES[route],
        sim_cfg=SimConfig(seed=seed, velocity_unit="cm/s"),
        twin_cfg=TwinConfig(velocity_unit="cm/s"),
    )
    assert flight.errors()[-1] <= FINAL_M
    assert_along_route(flight)


def extent(flight: Flight) -> tuple[float, float]:
    """How far the truth went forward (x, the thesis's north) and right (-y, its east) of the start."""
    return max(s.truth.x for s in flight.samples), max(-s.truth.y for s in flight.samples)


@pytest.mark.parametrize("route", sorted(THESIS_ROUTES))
def test_the_thesis_routes_fly_sideways_and_backwards_at_up_to_half_a_metre_per_second(route: str):
    flight = fly(THESIS_ROUTES[route])
    assert max((s.truth.vx**2 + s.truth.vy**2) ** 0.5 for s in flight.samples) <= 0.55
    assert max(abs(s.truth.yaw) for s in flight.samples) < 1.0  # no turns
    end = flight.samples[-1].truth
    assert abs(end.x) <= 0.1  # landed at the takeoff's north coordinate


@pytest.mark.parametrize("route", ["thesis_rectangle_stops", "thesis_rectangle_no_stops"])
def test_the_thesis_rectangle_is_2_m_north_and_1_m_east(route: str):
    north, east = extent(fly(THESIS_ROUTES[route]))
    assert north == pytest.approx(2.0, abs=0.1)
    assert east == pytest.approx(1.0, abs=0.1)


TABLE_7_1 = "Takeoff MoveForward Stop MoveRight Stop MoveBackward Stop MoveRight Stop MoveBackward Stop MoveLeft Stop Land"
KEYS = {
    "rc 0 50 0 0": "MoveForward",
    "rc 0 -50 0 0": "MoveBackward",
    "rc 50 0 0 0": "MoveRight",
    "rc -50 0 0 0": "MoveLeft",
}


def test_the_thesis_l_is_table_7_1_with_a_forward_leg_of_1_8_m():
    keys = [KEYS[s.text] if isinstance(s, Hold) else s.text.capitalize() for s in THESIS_L]
    assert keys == TABLE_7_1.split()
    north, _ = extent(fly(THESIS_L))
    assert north == pytest.approx(1.8, abs=0.1)


@pytest.mark.parametrize("unit", ["dm/s", "cm/s"])
def test_world_frame_velocities_from_the_sim_fly_the_turning_l_as_well(unit: str):
    # The project's L turns 90 deg halfway: body and world frames differ on its second leg.
    flight = fly(
        ROUTES["project_turn_l"],
        sim_cfg=SimConfig(velocity_frame="world", velocity_unit=unit),
        twin_cfg=TwinConfig(velocity_frame="world", velocity_unit=unit),
    )
    assert flight.errors()[-1] <= FINAL_M
    assert flight.agreement() >= AGREEMENT, flight.disagreements()[:10]


def test_a_twin_configured_for_the_wrong_frame_is_far_off():
    flight = fly(ROUTES["project_turn_l"], sim_cfg=SimConfig(velocity_frame="world"), twin_cfg=TwinConfig())
    assert flight.errors()[-1] > 1.0  # why [twin] velocity_frame must match the drone
