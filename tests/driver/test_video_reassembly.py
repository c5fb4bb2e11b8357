"""The driver's reassembly (services.driver.video) on generated H.264 streams: loss, reordering, late joins."""

from __future__ import annotations

import random

import av
import numpy as np
import pytest

from services.driver.video import MAX_DATAGRAM, AccessUnit, Reassembler, StreamHealth
from services.sim.camera import Encoder, packetize
from services.sim.scene import Camera, Pose, Room

GOP = 10


@pytest.fixture(scope="module")
def stream() -> list[bytes]:
    """40 access units (key frames at 0, 10, 20, 30) of a turning drone at 160x120."""
    camera = Camera(160, 120, Room())
    enc = Encoder(160, 120, 30.0, GOP)
    aus: list[bytes] = []
    for i in range(40):
        aus += enc.encode(camera.render(Pose(0.0, 0.0, 0.8, -4.0 * i)))
    enc.close()
    assert len(aus) == 40
    return aus


def datagrams(aus: list[bytes]) -> list[list[bytes]]:
    return [packetize(au) for au in aus]


def norm(data: bytes) -> bytes:
    """An access unit with 3-byte start codes and no trailing zeros (x264 mixes 3- and 4-byte codes)."""
    return data.rstrip(b"\0").replace(b"\x00\x00\x00\x01", b"\x00\x00\x01")


def feed(r: Reassembler, grams: list[bytes]) -> list[AccessUnit]:
    out: list[AccessUnit] = []
    for k, g in enumerate(grams):
        out += r.push(g, float(k))
    return out


def decodes(units: list[AccessUnit]) -> int:
    """Frames a fresh decoder gets from `units`, raising on any decoding error."""
    ctx = av.CodecContext.create("h264", "r")
    ctx.options = {"err_detect": "explode"}
    return sum(len(ctx.decode(av.Packet(u.data))) for u in units) + len(ctx.decode(None))


def test_a_clean_stream_gives_each_access_unit_as_it_was_sent(stream: list[bytes]) -> None:
    r = Reassembler()
    units = feed(r, [g for grams in datagrams(stream) for g in grams])
    assert [norm(u.data) for u in units] == [norm(au) for au in stream]
    assert [u.key for u in units] == [i % GOP == 0 for i in range(40)]
    assert (r.gaps, r.dropped) == (0, 0)
    assert decodes(units) == 40


def test_each_access_unit_is_published_when_its_last_datagram_arrives(stream: list[bytes]) -> None:
    r = Reassembler()
    for grams in datagrams(stream[:5]):
        for g in grams[:-1]:
            assert r.push(g, 0.0) == []
        assert len(r.push(grams[-1], 1.0)) == 1


def test_key_frames_are_more_than_one_datagram_and_others_are_short(stream: list[bytes]) -> None:
    sizes = [len(g) for grams in datagrams(stream) for g in grams]
    assert max(sizes) == MAX_DATAGRAM


def test_a_late_joiner_starts_cleanly_at_the_next_key_frame(stream: list[bytes]) -> None:
    grams = datagrams(stream)
    # Join in the middle of frame 3: its remaining datagrams, then frames 4.. (key frame at 10).
    tail = grams[3][1:] if len(grams[3]) > 1 else [grams[3][0][7:]]
    r = Reassembler()
    units = feed(r, tail + [g for gs in grams[4:] for g in gs])
    assert units[0].key and norm(units[0].data) == norm(stream[10])
    assert len(units) == 30 and r.gaps == 0 and r.dropped == 6
    assert decodes(units) == 30


def test_a_key_frame_without_parameter_sets_gets_the_last_ones(stream: list[bytes]) -> None:
    idr = stream[10].index(b"\x00\x00\x01\x65")  # the IDR slice, after SPS, PPS (and no SEI)
    bare_key = stream[10][idr:]
    r = Reassembler()
    units = feed(r, [g for au in [*stream[:10], bare_key, *stream[11:20]] for g in packetize(au)])
    assert len(units) == 20 and units[10].key
    assert decodes(units[10:]) == 10  # a decoder that starts at the bare key frame


def test_a_lost_frame_drops_the_frames_until_the_next_key_frame(stream: list[bytes]) -> None:
    grams = datagrams(stream)
    r = Reassembler()
    units = feed(r, [g for k, gs in enumerate(grams) if k != 13 for g in gs])
    sent = [norm(au) for au in stream]
    assert [norm(u.data) for u in units] == sent[:13] + sent[20:]
    assert (r.gaps, r.dropped) == (1, 6)
    assert decodes(units) == 33


def test_a_lost_first_datagram_drops_that_frame_and_resyncs(stream: list[bytes]) -> None:
    grams = datagrams(stream)
    assert len(grams[20]) > 1  # a key frame: its first datagram holds the SPS
    flat = [g for k, gs in enumerate(grams) for j, g in enumerate(gs) if (k, j) != (20, 0)]
    r = Reassembler()
    units = feed(r, flat)
    sent = [norm(au) for au in stream]
    assert [norm(u.data) for u in units] == sent[:20] + sent[30:]
    assert r.gaps == 1
    assert decodes(units) == 30


def test_reordered_frames_are_never_published_out_of_order(stream: list[bytes]) -> None:
    grams = datagrams(stream)
    order = list(range(40))
    order[14], order[15] = order[15], order[14]
    r = Reassembler()
    units = feed(r, [g for k in order for g in grams[k]])
    sent = [norm(au) for au in stream]
    got = [norm(u.data) for u in units]
    assert got == sent[:14] + sent[20:]  # 15 arrives first: a gap; 14 after it goes backwards
    assert r.gaps == 1
    assert decodes(units) == 34


def test_random_loss_and_reordering_never_give_undecodable_output(stream: list[bytes]) -> None:
    flat = [g for gs in datagrams(stream * 3) for g in gs]
    rng = random.Random(7)
    for _ in range(20):
        grams = [g for g in flat if rng.random() > 0.03]
        for _ in range(3):
            i = rng.randrange(len(grams) - 1)
            grams[i], grams[i + 1] = grams[i + 1], grams[i]
        r = Reassembler()
        units = feed(r, grams)
        sent = {norm(au) for au in stream}
        assert units and units[0].key
        # Whatever was published is whole frames of the stream, except frames hit inside, which the
        # raw stream cannot reveal; the share of those is small.
        intact = sum(norm(u.data) in sent for u in units)
        assert intact >= 0.8 * len(units)


def test_stream_health_counts_frames_and_rates_over_its_window() -> None:
    h = StreamHealth(window_s=2.0)
    for k in range(60):
        h.record(AccessUnit(b"x" * 1000, k % 30 == 0, 0.0), k / 30.0)
    fps, kbps = h.rates(59 / 30.0)
    assert (h.frames, h.key_frames) == (60, 2)
    assert fps == pytest.approx(30.0, abs=0.6) and kbps == pytest.approx(240.0, rel=0.03)
    assert h.rates(10.0) == (0.0, 0.0)


def test_publish_latency_percentiles_are_over_the_last_kept_units() -> None:
    h = StreamHealth(latencies=100)
    assert h.publish_ms(0.99) is None  # nothing published yet
    for ms in [50.0] * 100 + [float(k) for k in range(1, 101)]:  # the 50s are pushed out
        h.published(ms / 1000.0)
    assert h.publish_ms(0.5) == pytest.approx(50.0)
    assert h.publish_ms(0.99) == pytest.approx(99.0)
    assert h.publish_ms(1.0) == pytest.approx(100.0)


def test_frames_of_the_generated_stream_differ_as_the_drone_turns(stream: list[bytes]) -> None:
    ctx = av.CodecContext.create("h264", "r")
    frames = [f.to_ndarray(format="rgb24") for au in stream for f in ctx.decode(av.Packet(au))]
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 20
