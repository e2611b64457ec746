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


def test_each_end_has_its_own_buffer_but_both_share_the_airtime():
    r = Radio(57600, buffer_bytes=1000)
    assert all(r.offer(100, 0.0, "down") is not None for _ in range(10))
    assert r.offer(100, 0.0, "down") is None  # the air side's buffer is full
    up = r.offer(100, 0.0, "up")  # the ground radio's is not: it goes, after the downlink on the air
    assert up == pytest.approx(1100 / 5760)
    f = r.figures()
    assert f["down"]["dropped"] == 1 and f["up"]["dropped"] == 0 and (f["up"]["bytes"], f["down"]["bytes"]) == (100, 1000)
    assert f["peak_queue_s"] == pytest.approx(1000 / 5760, abs=1e-4)


def test_a_faster_simulation_runs_the_radio_as_much_faster_and_its_figures_stay_in_radio_time():
    slow, fast = Radio(57600, latency=0.05), Radio(57600, latency=0.05, speedup=4.0)
    assert fast.rate == pytest.approx(4 * slow.rate)
    t_slow, t_fast = slow.offer(576, 0.0), fast.offer(576, 0.0)
    assert t_slow == pytest.approx(0.15) and t_fast == pytest.approx(0.15 / 4)
    slow.offer(576, 0.0)
    fast.offer(576, 0.0)
    assert slow.figures()["peak_queue_s"] == pytest.approx(fast.figures()["peak_queue_s"]) == pytest.approx(0.1)
    assert fast.figures(now=1.0)["down"]["Bps"] == pytest.approx(1152 / 4.0, abs=0.1)  # per radio second
    # a queue not yet drained: the mean is over the time it takes, never above the rate
    assert slow.figures(now=0.01)["busy"] == pytest.approx(1.0) and slow.figures(now=0.4)["busy"] == pytest.approx(0.5)


def test_losses_on_the_air_are_seeded_and_use_their_airtime():
    def run(seed: int) -> list[bool]:
        r = Radio(57600, buffer_bytes=100_000, loss=0.3, seed=seed)
        return [r.offer(50, 0.0) is None for _ in range(200)]

    a = run(1)
    assert a == run(1) and a != run(2)
    assert 30 <= sum(a) <= 90
    r = Radio(57600, loss=0.999999, seed=0)
    assert r.offer(576, 0.0) is None and r.busy_until == pytest.approx(0.1) and r.figures()["down"]["lost"] == 1


@pytest.mark.parametrize("kw", [{"baud": 0}, {"buffer_bytes": 100}, {"latency": -1.0}, {"loss": 1.0}, {"speedup": 0.0}])
def test_a_radio_that_cannot_be_is_refused_naming_what(kw):
    with pytest.raises(ValueError, match="radio"):
        Radio(**kw)


def test_the_uplink_enters_at_the_serial_rate_and_overflows_only_while_the_downlink_holds_the_channel():
    r = Radio(57600, buffer_bytes=1000)
    times = [r.offer(100, 0.0, "up") for _ in range(30)]  # a burst of commands: paced, none lost
    assert None not in times and times[-1] == pytest.approx(3000 / 5760) and r.dropped == 0
    r = Radio(57600, buffer_bytes=1000)
    assert None not in [r.offer(100, 0.0, "down") for _ in range(10)]  # the air side holds the channel 0.17 s
    up = [r.offer(100, 0.0, "up") for _ in range(12)]
    assert [t is None for t in up] == [False] * 10 + [True, False]  # the ground radio's buffer filled meanwhile
    assert r.figures()["up"]["dropped"] == 1 and r.figures()["down"]["dropped"] == 0
