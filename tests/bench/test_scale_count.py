"""bench/scale.py's frame accounting: a send whose truth the sim dropped is seen, not counted as a loss."""

from __future__ import annotations

from bench.scale import _count


def test_frames_and_poses_between_anchors_are_counted_against_their_sends() -> None:
    sends = [0.0, 0.1, 0.2, 0.3, 0.4]
    frames = {seq: (sends[seq] + 0.001, sends[seq] + 0.003) for seq in range(5)}
    poses = {seq: v for seq, v in frames.items() if seq != 2}  # one pose lost after the driver
    lags: list[float] = []
    count = _count(sends, (0.0, 1.0), frames, poses, lags, [])
    assert (count.sent, count.at_driver, count.poses, count.truths_missing) == (5, 5, 4, 0)
    assert len(lags) == 4 and all(abs(lag - 3.0) < 1e-6 for lag in lags)


def test_a_frame_whose_send_left_no_truth_makes_the_loss_unknown_not_negative() -> None:
    sends = [0.0, 0.1, 0.3, 0.4]  # the send at 0.2 was made, its truth dropped
    frames = {seq: (0.1 * seq + 0.001, 0.1 * seq + 0.003) for seq in range(5)}
    count = _count(sends, (0.0, 1.0), frames, dict(frames), [], [])
    assert count.at_driver == 5 and count.sent == 4
    assert count.truths_missing == 1
