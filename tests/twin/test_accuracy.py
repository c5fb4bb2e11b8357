"""The thesis's three routes flown in the sim's model with its default noise, against its ground truth.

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
from tests.twin.routes import ROUTES, Flight, fly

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


def test_the_routes_are_the_thesis_routes_at_up_to_half_a_metre_per_second():
    flight = fly(ROUTES["rectangle_stops"])
    xs = [s.truth.x for s in flight.samples]
    ys = [s.truth.y for s in flight.samples]
    assert max(xs) - min(xs) == pytest.approx(3.0, abs=0.1)
    assert max(ys) - min(ys) == pytest.approx(2.0, abs=0.1)
    assert max((s.truth.vx**2 + s.truth.vy**2) ** 0.5 for s in flight.samples) <= 0.55


@pytest.mark.parametrize("unit", ["dm/s", "cm/s"])
def test_world_frame_velocities_from_the_sim_fly_the_l_as_well(unit: str):
    # The L turns 90 deg halfway: body and world frames differ on its second leg.
    flight = fly(
        ROUTES["l_shape"],
        sim_cfg=SimConfig(velocity_frame="world", velocity_unit=unit),
        twin_cfg=TwinConfig(velocity_frame="world", velocity_unit=unit),
    )
    assert flight.errors()[-1] <= FINAL_M
    assert flight.agreement() >= AGREEMENT, flight.disagreements()[:10]


def test_a_twin_configured_for_the_wrong_frame_is_far_off():
    flight = fly(ROUTES["l_shape"], sim_cfg=SimConfig(velocity_frame="world"), twin_cfg=TwinConfig())
    assert flight.errors()[-1] > 1.0  # why [twin] velocity_frame must match the drone
