"""The simulated half-duplex radio (:mod:`gcs_tau.sim.radio`): airtime, queueing, drops."""

from __future__ import annotations

import pytest

from gcs_tau.sim.radio import Radio


def test_a_packet_takes_its_airtime_plus_the_latency_and_waits_for_the_one_before():
    r = Radio(57600, latency=0.02)  # 5760 B/s
    first = r.offer(576, 10.0)
    assert first == pytest.approx(10.0 + 0.1 + 0.02)
    # offered at once by the other side: half duplex, it goes after the first
    second = r.offer(288, 10.0)
    assert second == pytest.approx(10.0 + 0.15 + 0.02)
    # offered once the channel is idle: no wait
    assert r.offer(57, 11.0) == pytest.approx(11.0 + 57 / 5760 + 0.02)


def test_a_full_buffer_drops_whole_packets_until_the_channel_drains():
    r = Radio(57600, buffer_bytes=1000)
    times = [r.offer(100, 0.0) for _ in range(12)]
    assert all(t is not None for t in times[:10]) and times[10] is None and times[11] is None
    assert (r.sent, r.dropped, r.dropped_bytes) == (10, 2, 200)
    assert r.waiting(0.0) == pytest.approx(1000.0)
    # 0.1 s later 576 bytes have gone out: room again
    assert r.offer(500, 0.1) is not None and r.offer(200, 0.1) is None


def test_more_offered_than_the_rate_carries_is_capped_at_the_rate():
    r = Radio(57600, buffer_bytes=4000)
    delivered = [t for k in range(1000) if (t := r.offer(65, k * 0.005)) is not None]  # 13 kB/s offered for 5 s
    carried = 65 * len(delivered) / (max(delivered) - 0.0)
    assert carried == pytest.approx(5760.0, rel=0.02) and r.dropped > 0


def test_a_packet_without_bytes_is_refused():
    with pytest.raises(ValueError):
        Radio(57600).offer(0, 0.0)
