"""Message age from the vehicle's stamps: link delay beyond the quickest datagram included."""

from __future__ import annotations

import pytest

from offboard.daemon.stamp_age import StampAge


def test_age_includes_the_time_on_the_link() -> None:
    ages = StampAge(resync_s=0.1)
    # vehicle clock 100 s behind ours; the quickest datagram takes 1 ms
    ages.observe(0.0, 100.001)
    ages.observe(0.02, 100.041)  # this one spent 20 ms more on the link
    assert ages.age_s(0.02, 100.051, 100.041) == pytest.approx(0.010 + 0.020)
    assert ages.age_s(0.0, 100.001, 100.001) == pytest.approx(0.0)


def test_no_observation_gives_the_age_from_arrival() -> None:
    assert StampAge().age_s(5.0, 10.0, 9.98) == pytest.approx(0.02)


def test_clock_step_restarts_the_window_and_old_minima_expire() -> None:
    ages = StampAge(window_s=1.0, resync_s=0.1)
    ages.observe(0.0, 100.0)
    ages.observe(0.5, 101.0)  # 0.5 s above the minimum: the vehicle clock stepped
    assert ages.resyncs == 1
    assert ages.age_s(0.5, 101.0, 101.0) == pytest.approx(0.0)
    # the minimum follows a drift once the old one leaves the window
    ages.observe(1.0, 101.52)  # 20 ms slower
    assert ages.age_s(1.0, 101.52, 101.52) == pytest.approx(0.02)
    ages.observe(1.9, 102.43)  # the 101.0 minimum has left the 1 s window, 101.52 has not
    assert ages.age_s(1.9, 102.43, 102.43) == pytest.approx(0.01)


def test_extra_age_is_capped_at_the_resync_bound() -> None:
    ages = StampAge(resync_s=0.1)
    ages.observe(0.0, 100.0)
    assert ages.age_s(-0.5, 100.0, 100.0) == pytest.approx(0.1)
