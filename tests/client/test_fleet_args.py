"""A Fleet given a string where it takes ids says so, before it connects anywhere."""

from __future__ import annotations

import pytest

from tello_twin import Fleet


@pytest.mark.parametrize("ids", ["tcp/127.0.0.1:7447", "123"])
def test_a_string_for_the_ids_is_refused_with_what_to_write_instead(ids: str) -> None:
    with pytest.raises(TypeError, match=r"give the ids as a list .*Fleet\(zenoh=\.\.\.\)"):
        Fleet(ids)
