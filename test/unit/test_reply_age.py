"""ReplyAgeFilter: a process-data reply is used only if its DC time is as fresh as the freshest."""
import pytest

from industrial_motion.ethercat.reply_age import ReplyAgeFilter

MS = 1_000_000  # ns


def _stream(f, start_dc, start_rx, n, period=MS, late=0, rx_delay=0):
    """n replies of a 1 ms cycle; ``late`` ns: the reply left the slaves that much earlier."""
    return [f.fresh(start_dc + k * period - late, start_rx + k * period + rx_delay) for k in range(n)]


def test_fresh_replies_with_jitter_are_all_used():
    f = ReplyAgeFilter(tolerance_ns=6 * MS)
    jitter = [0, 300_000, 50_000, 690_000, 10_000] * 40  # up to the 0.7 ms receive timeout
    assert all(f.fresh(10**12 + k * MS, 5 * 10**9 + k * MS + j) for k, j in enumerate(jitter))
    assert f.late == 0


def test_a_reply_16_cycles_late_under_a_reused_index_is_refused():
    f = ReplyAgeFilter(tolerance_ns=6 * MS)
    assert all(_stream(f, 10**12, 10**9, 100))
    # after a stall the master receives, as the answer to cycle 116, the reply that left the slaves
    # at cycle 100: 16 ms older than the master's clock says it should be
    assert not f.fresh(10**12 + 100 * MS, 10**9 + 116 * MS)
    assert f.late == 1
    assert f.fresh(10**12 + 117 * MS, 10**9 + 117 * MS)  # the next fresh one is used


def test_a_master_preempted_after_the_receive_is_lenient():
    f = ReplyAgeFilter(tolerance_ns=6 * MS)
    assert all(_stream(f, 10**12, 10**9, 50))
    # the reference stamped 20 ms late (the master thread lost the CPU): later replies still pass
    assert not f.fresh(10**12 + 50 * MS, 10**9 + 70 * MS)  # it looks old itself: one lost frame at worst
    assert all(_stream(f, 10**12 + 51 * MS, 10**9 + 51 * MS, 50))


def test_a_steady_clock_drift_is_followed():
    f = ReplyAgeFilter(tolerance_ns=6 * MS)
    # the DC clock runs 100 ppm slow against the master's: -0.1 us per cycle, 60 s of cycles
    assert all(f.fresh(10**12 + k * (MS - 100), 10**9 + k * MS) for k in range(60_000))


def test_lateness_cannot_ratchet_up_in_steps_below_the_tolerance():
    f = ReplyAgeFilter(tolerance_ns=6 * MS)
    assert all(_stream(f, 10**12, 10**9, 10))
    results = [f.fresh(10**12 + (10 + k) * MS - (k + 1) * 2 * MS, 10**9 + (10 + k) * MS) for k in range(8)]
    assert results[:3] == [True, True, True] and not any(results[3:])  # 2, 4, 6 ms used; 8 ms and later refused


def test_a_step_of_the_dc_time_is_learnt_again_after_relearn_after_late_replies():
    f = ReplyAgeFilter(tolerance_ns=6 * MS, relearn_after=32)
    assert all(_stream(f, 10**12, 10**9, 50))
    stepped = _stream(f, 10**12 + 50 * MS - 40 * MS, 10**9 + 50 * MS, 100)  # the DC time steps back 40 ms
    assert stepped[:31] == [False] * 31 and all(stepped[31:]) and f.relearned == 1 and f.late == 31


def test_invalid_parameters_are_refused():
    with pytest.raises(ValueError, match="tolerance_ns = 0"):
        ReplyAgeFilter(tolerance_ns=0)
