"""Pure: the Tello's H.264 datagrams -> access units (one coded frame each), without decoding.

Theory of operation. A Tello sends its camera as a raw Annex-B byte stream
(NAL units behind 00 00 01 / 00 00 00 01 start codes), cut into datagrams of
at most 1460 bytes with no header and no sequence number; the last datagram
of a frame is shorter than 1460 bytes. The rules, applied per datagram:

1. NAL units are split at start codes. The tail after the last start code
   is complete when the next start code arrives or when a short datagram
   (< MAX_DATAGRAM) ends it.
2. An access unit ends before a NAL unit that starts the next one (access
   unit delimiter, SPS, PPS, SEI, or a slice with first_mb_in_slice == 0),
   once it holds a slice; and at the end of a short datagram, once it holds
   a slice. The second rule publishes a frame the moment its last datagram
   arrives instead of one frame later.
3. Loss is detected two ways: a datagram that follows a frame's end but
   does not begin with a start code (the frame's first datagrams were lost,
   or datagrams were reordered), and a reference frame whose frame_num does
   not follow the previous one (whole frames lost or reordered). After a
   loss, and at the start, nothing is published until the next key frame
   (IDR), so that no subscriber ever decodes a frame whose references are
   missing. A datagram lost inside a frame cannot be seen without decoding
   (the stream carries no check): the decoder conceals it.
4. The latest SPS and PPS are kept and put in front of every key frame that
   lacks them, so that a subscriber that joins late starts cleanly with the
   next key frame alone.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

MAX_DATAGRAM = 1460
START_CODE = b"\x00\x00\x00\x01"

NAL_SLICE = 1
NAL_IDR = 5
NAL_SEI = 6
NAL_SPS = 7
NAL_PPS = 8
NAL_AUD = 9
_VCL = {NAL_SLICE, NAL_IDR}
_STARTS_AU = {NAL_SEI, NAL_SPS, NAL_PPS, NAL_AUD, 14, 15, 16, 17, 18}
_HIGH_PROFILES = {100, 110, 122, 244, 44, 83, 86, 118, 128, 138, 139, 134, 135}


@dataclass(frozen=True)
class AccessUnit:
    """One coded frame in Annex-B form (4-byte start codes), ready to feed a decoder or a muxer."""

    data: bytes
    key: bool  # holds an IDR slice (and, in front of it, the SPS and PPS)
    t: float  # arrival time of the datagram that completed it


class BitReader:
    """Big-endian bits of an RBSP (emulation prevention bytes already removed), with Exp-Golomb."""

    def __init__(self, data: bytes):
        self.data = data
        self.pos = 0

    def bit(self) -> int:
        byte = self.pos >> 3
        if byte >= len(self.data):
            raise ValueError("read past the end of the NAL unit")
        self.pos += 1
        return (self.data[byte] >> (7 - ((self.pos - 1) & 7))) & 1

    def bits(self, n: int) -> int:
        v = 0
        for _ in range(n):
            v = (v << 1) | self.bit()
        return v

    def ue(self) -> int:
        zeros = 0
        while self.bit() == 0:
            zeros += 1
            if zeros > 31:
                raise ValueError("bad Exp-Golomb code")
        return (1 << zeros) - 1 + self.bits(zeros)

    def se(self) -> int:
        k = self.ue()
        return (k + 1) // 2 if k & 1 else -(k // 2)


def rbsp(nal: bytes) -> bytes:
    """The NAL payload without its header byte and without emulation prevention bytes (00 00 03)."""
    return nal[1:].replace(b"\x00\x00\x03", b"\x00\x00")


@dataclass(frozen=True)
class Sps:
    log2_max_frame_num: int
    separate_colour_plane: bool


def parse_sps(nal: bytes) -> Sps:
    """The SPS fields the slice header needs to reach frame_num (H.264 7.3.2.1.1)."""
    r = BitReader(rbsp(nal))
    profile = r.bits(8)
    r.bits(16)  # constraint flags, level_idc
    r.ue()  # seq_parameter_set_id
    separate = False
    if profile in _HIGH_PROFILES:
        chroma = r.ue()
        if chroma == 3:
            separate = bool(r.bit())
        r.ue()  # bit_depth_luma_minus8
        r.ue()  # bit_depth_chroma_minus8
        r.bit()  # qpprime_y_zero_transform_bypass_flag
        if r.bit():  # seq_scaling_matrix_present_flag
            for i in range(8 if chroma != 3 else 12):
                if r.bit():
                    _skip_scaling_list(r, 16 if i < 6 else 64)
    return Sps(log2_max_frame_num=r.ue() + 4, separate_colour_plane=separate)


def _skip_scaling_list(r: BitReader, size: int) -> None:
    last, nxt = 8, 8
    for _ in range(size):
        if nxt != 0:
            nxt = (last + r.se() + 256) % 256
        last = nxt if nxt != 0 else last


def first_mb_is_zero(nal: bytes) -> bool:
    """first_mb_in_slice == 0: ue(v) 0 is the single bit 1, the first bit after the header."""
    return len(nal) > 1 and bool(nal[1] & 0x80)


def frame_num(nal: bytes, sps: Sps) -> int:
    r = BitReader(rbsp(nal[:64]))  # frame_num lies in the first few bytes of the slice header
    r.ue()  # first_mb_in_slice
    r.ue()  # slice_type
    r.ue()  # pic_parameter_set_id
    if sps.separate_colour_plane:
        r.bits(2)
    return r.bits(sps.log2_max_frame_num)


def split_nals(buf: bytes) -> tuple[list[bytes], bytes]:
    """Complete NAL units of `buf` (it begins at a start code) and the unfinished tail after the last."""
    starts: list[tuple[int, int]] = []  # (start code offset, payload offset)
    i = buf.find(b"\x00\x00\x01")
    while i >= 0:
        code = i - 1 if i > 0 and buf[i - 1] == 0 else i
        starts.append((code, i + 3))
        i = buf.find(b"\x00\x00\x01", i + 3)
    if not starts:
        return [], buf
    nals = [buf[p : starts[k + 1][0]].rstrip(b"\x00") for k, (_, p) in enumerate(starts[:-1])]
    return [n for n in nals if n], buf[starts[-1][0] :]


@dataclass
class Reassembler:
    """One drone's stream: `push` each datagram in arrival order, get the access units it completes."""

    max_datagram: int = MAX_DATAGRAM
    synced: bool = False  # False until a key frame, and again after a loss
    gaps: int = 0  # losses detected
    dropped: int = 0  # access units not published (waiting for a key frame)
    _tail: bytes = b""  # bytes since the last start code, NAL not yet complete
    _nals: list[bytes] = field(default_factory=list)  # NAL units of the access unit being built
    _orphan: bool = False  # dropping datagrams until one begins with a start code
    _at_boundary: bool = True  # the previous datagram ended a frame
    _sps_nal: bytes | None = None
    _pps_nal: bytes | None = None
    _sps: Sps | None = None
    _prev_ref_frame_num: int | None = None

    def push(self, datagram: bytes, t: float) -> list[AccessUnit]:
        out: list[AccessUnit] = []
        starts_nal = datagram.startswith((b"\x00\x00\x01", START_CODE))
        if self._at_boundary and not starts_nal and datagram:
            self._lose()  # the beginning of this frame never arrived
            self._orphan = True
            self._nals = []
            self._tail = b""
        if self._orphan:
            if not starts_nal:
                self._at_boundary = len(datagram) < self.max_datagram
                return out
            self._orphan = False
        nals, self._tail = split_nals(self._tail + datagram)
        short = len(datagram) < self.max_datagram
        if short and self._tail:
            last, _ = split_nals(self._tail + START_CODE)
            nals += last
            self._tail = b""
        for nal in nals:
            self._nal(nal, t, out)
        if short and self._has_slice():
            self._close(t, out)
        self._at_boundary = short
        return out

    def _nal(self, nal: bytes, t: float, out: list[AccessUnit]) -> None:
        kind = nal[0] & 0x1F
        begins = kind in _STARTS_AU or (kind in _VCL and first_mb_is_zero(nal))
        if begins and self._has_slice():
            self._close(t, out)
        if kind == NAL_SPS:
            try:
                self._sps = parse_sps(nal)
                self._sps_nal = nal
            except ValueError:
                pass
        elif kind == NAL_PPS:
            self._pps_nal = nal
        self._nals.append(nal)

    def _has_slice(self) -> bool:
        return any(n[0] & 0x1F in _VCL for n in self._nals)

    def _close(self, t: float, out: list[AccessUnit]) -> None:
        nals, self._nals = self._nals, []
        slices = [n for n in nals if n[0] & 0x1F in _VCL]
        key = any(n[0] & 0x1F == NAL_IDR for n in slices)
        if not self._continues(slices[0], key):
            self._lose()
        if key and self._sps_nal is not None and self._pps_nal is not None:
            self.synced = True
        if not self.synced:
            self.dropped += 1
            return
        if key:
            kinds = {n[0] & 0x1F for n in nals}
            head = [n for n, k in ((self._sps_nal, NAL_SPS), (self._pps_nal, NAL_PPS)) if k not in kinds]
            nals = [n for n in head if n is not None] + nals
        out.append(AccessUnit(b"".join(START_CODE + n for n in nals), key, t))

    def _continues(self, first_slice: bytes, key: bool) -> bool:
        """frame_num follows the previous reference frame (H.264 7.4.3); updates the reference."""
        if self._sps is None:
            return True  # nothing to compare with before the first SPS (and nothing published)
        try:
            num = frame_num(first_slice, self._sps)
        except ValueError:
            return False
        prev = self._prev_ref_frame_num
        is_ref = first_slice[0] & 0x60 != 0
        if is_ref:
            self._prev_ref_frame_num = num
        if key or prev is None:
            return True
        return num in (prev, (prev + 1) % (1 << self._sps.log2_max_frame_num))

    def _lose(self) -> None:
        if self.synced:
            self.gaps += 1
        self.synced = False


@dataclass
class StreamHealth:
    """Frame rate, bitrate and counts of one stream over a sliding window (clock injected)."""

    window_s: float = 2.0
    frames: int = 0
    key_frames: int = 0
    bytes: int = 0
    last: float | None = None
    latencies: int = 300  # publish latencies kept for the percentiles (10 s at 30 fps)
    _recent: deque[tuple[float, int]] = field(default_factory=deque)
    _publish_s: deque[float] = field(default_factory=deque)

    def published(self, seconds: float) -> None:
        """One access unit's arrival -> published, s."""
        self._publish_s.append(seconds)
        while len(self._publish_s) > self.latencies:
            self._publish_s.popleft()

    def publish_ms(self, quantile: float) -> float | None:
        """The quantile (nearest rank) of the kept publish latencies, ms; None before any."""
        if not self._publish_s:
            return None
        ordered = sorted(self._publish_s)
        return 1000.0 * ordered[min(len(ordered) - 1, max(0, math.ceil(quantile * len(ordered)) - 1))]

    def record(self, au: AccessUnit, now: float) -> None:
        self.frames += 1
        self.key_frames += au.key
        self.bytes += len(au.data)
        self.last = now
        self._recent.append((now, len(au.data)))
        self._trim(now)

    def rates(self, now: float) -> tuple[float, float]:
        """(frames per second, kbit/s) over the last `window_s`."""
        self._trim(now)
        size = sum(n for _, n in self._recent)
        return len(self._recent) / self.window_s, size * 8 / 1000.0 / self.window_s

    def _trim(self, now: float) -> None:
        while self._recent and self._recent[0][0] <= now - self.window_s:
            self._recent.popleft()
