"""--ids: ranges and lists of numeric ids for one slice of a large fleet, with a clear error for a bad one."""

import pytest

from common.cli import parse_id_ranges
from common.config import Section
from common.service import ServiceSpec


class _Config(Section):
    pass


SPEC = ServiceSpec("tello-demo", "A demo service.", "demo", _Config)


def test_ranges_and_single_ids_expand_in_the_order_given():
    assert parse_id_ranges("1-3,7,10-12") == ["1", "2", "3", "7", "10", "11", "12"]
    assert parse_id_ranges(" 501-503 ") == ["501", "502", "503"]
    assert parse_id_ranges("4") == ["4"]


def test_a_service_serves_the_slice_its_ids_flag_names():
    assert SPEC.context(["--ids", "1-500"]).ids == [str(n) for n in range(1, 501)]
    assert SPEC.context(["--ids", "501-502,9"]).ids == ["501", "502", "9"]


@pytest.mark.parametrize(
    ("text", "why"),
    [
        ("5-3", "runs backwards"),
        ("0-4", "start at 1"),
        ("1-3,,5", "is not a number"),
        ("1-", "is not a number"),
        ("a-b", "is not a number"),
        ("-3", "is not a number"),
        ("1-3,2", "2 given twice"),
        ("1-5000000", "more than"),
    ],
)
def test_a_bad_range_is_refused_saying_what_is_wrong(text, why):
    with pytest.raises(ValueError, match=why):
        parse_id_ranges(text)


def test_a_bad_ids_flag_ends_the_service_with_one_line(capsys):
    with pytest.raises(SystemExit) as exc:
        SPEC.context(["--ids", "10-2"])
    assert exc.value.code == 2
    assert capsys.readouterr().err.strip() == "error: --ids '10-2': range '10-2' runs backwards (10 > 2)"


def test_ids_excludes_the_other_ways_of_naming_drones(capsys):
    with pytest.raises(SystemExit):
        SPEC.context(["--ids", "1-3", "--drones", "3"])
    assert "not allowed with argument" in capsys.readouterr().err
