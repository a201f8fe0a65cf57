"""config/ethercat.yaml loading and validation, and the exact joint rad <-> counts conversion."""
import copy
import math
import os
import struct
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from industrial_motion.ethercat import cia402
from industrial_motion.ethercat.config import (EthercatConfigError, config_from_dict, interpolation_time_period,
                                               load_config, pdo_mapping_sdos)
from industrial_motion.ethercat.counts import PositionUnwrapper, wrap_int32

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

BASE = {
    "interface": "ecat_test0",
    "cycle_period": 0.001,
    "drive_defaults": {"encoder_counts_per_rev": 131072, "gear_ratio": "121/3", "direction": -1,
                       "home_offset_counts": 12345},
    "slaves": [{"name": "a_drive", "vendor_id": 0x10, "product_code": 0x20, "joint": "joint_a"},
               {"name": "b_drive", "vendor_id": 0x10, "product_code": 0x20, "joint": "joint_b",
                "direction": 1, "gear_ratio": 100, "encoder_counts_per_rev": 1 << 24,
                "home_offset_counts": -(1 << 30)}],
}


def make(**changes):
    raw = copy.deepcopy(BASE)
    raw.update(changes)
    return config_from_dict(raw)


def oracle_counts(q, cpr, ratio, direction, offset):
    """Nearest count computed in exact rational arithmetic (same pi constant, no float products)."""
    x = Fraction(q) * cpr * Fraction(ratio) / (2 * Fraction(math.pi))
    return offset + direction * round(x)


# ---------------------------------------------------------------- conversions
def test_full_joint_revolution_is_exactly_counts_per_rev_times_gear_ratio():
    scaling = make().scaling()
    counts = scaling.to_counts(np.array([2 * math.pi, -2 * math.pi]))
    # joint a: 131072 * 121/3 = 5286570.67 counts/rev, direction -1, offset 12345
    assert counts[0] == 12345 - round(131072 * Fraction(121, 3))
    assert counts[1] == -(1 << 30) - (1 << 24) * 100


def test_zero_rad_is_home_offset():
    scaling = make().scaling()
    assert scaling.to_counts(np.zeros(2)).tolist() == [12345, -(1 << 30)]
    assert np.all(scaling.to_radians(np.array([12345, -(1 << 30)])) == 0.0)


@settings(max_examples=300, deadline=None)
@given(st.floats(-40.0, 40.0, allow_nan=False), st.floats(-40.0, 40.0, allow_nan=False))
def test_radians_to_counts_matches_exact_rational_oracle(qa, qb):
    scaling = make().scaling()
    counts = scaling.to_counts(np.array([qa, qb]))
    assert counts[0] == oracle_counts(qa, 131072, Fraction(121, 3), -1, 12345), (qa, qb)
    assert counts[1] == oracle_counts(qb, 1 << 24, 100, 1, -(1 << 30)), (qa, qb)


@settings(max_examples=300, deadline=None)
@given(st.integers(-(1 << 40), 1 << 40), st.integers(-(1 << 40), 1 << 40))
def test_counts_to_radians_to_counts_is_the_identity(ca, cb):
    scaling = make().scaling()
    counts = np.array([ca, cb], dtype=np.int64)
    assert scaling.to_counts(scaling.to_radians(counts)).tolist() == [ca, cb]


@settings(max_examples=300, deadline=None)
@given(st.floats(-40.0, 40.0, allow_nan=False), st.floats(-40.0, 40.0, allow_nan=False))
def test_radians_round_trip_within_half_a_count(qa, qb):
    scaling = make().scaling()
    q = np.array([qa, qb])
    back = scaling.to_radians(scaling.to_counts(q))
    half_count = math.pi / scaling.counts_per_joint_rev  # rad
    assert np.all(np.abs(back - q) <= half_count * (1 + 1e-9) + 1e-15), (q, back)


def test_velocity_conversion_uses_direction_and_scale():
    scaling = make().scaling()
    v = np.array([1.0, -2.0])
    counts = scaling.velocity_to_counts(v)
    assert counts[0] == pytest.approx(-131072 * 121 / 3 / (2 * math.pi))
    assert counts[1] == pytest.approx(-2.0 * (1 << 24) * 100 / (2 * math.pi))
    np.testing.assert_allclose(scaling.velocity_to_radians(counts), v, rtol=1e-15)


# ---------------------------------------------------------------- 32-bit wrap
def test_wrap_int32_is_twos_complement():
    assert wrap_int32(0) == 0
    assert wrap_int32((1 << 31) - 1) == (1 << 31) - 1
    assert wrap_int32(1 << 31) == -(1 << 31)
    assert wrap_int32(-(1 << 31) - 1) == (1 << 31) - 1
    assert wrap_int32(5 * (1 << 32) + 7) == 7
    values = np.array([(1 << 31) + 5, -(1 << 33) - 3], dtype=np.int64)
    for v, w in zip(values, wrap_int32(values)):
        assert struct.unpack("<i", struct.pack("<Q", int(v) & 0xFFFFFFFFFFFFFFFF)[:4])[0] == w


@pytest.mark.parametrize("start,step", [((1 << 31) - 10_000, 777), (-(1 << 31) + 10_000, -777),
                                        (3 * (1 << 32), 123_456_789)])
def test_unwrapper_recovers_a_ramp_across_the_int32_boundary(start, step):
    truth = start + step * np.arange(200, dtype=np.int64)
    unwrapper = PositionUnwrapper(1)
    first = wrap_int32(truth[0])
    got = [int(unwrapper.update(np.array([wrap_int32(t)]))[0]) - first for t in truth]
    assert got == (truth - truth[0]).tolist()


def test_unwrapper_does_not_alias_the_callers_array():
    unwrapper = PositionUnwrapper(2)
    raw = np.array([10, 20], dtype=np.int64)
    unwrapper.update(raw)
    raw[:] = [15, 18]  # caller reuses its buffer
    assert unwrapper.update(raw).tolist() == [15, 18]


def test_target_beyond_int32_round_trips_through_the_wire():
    scaling = make().scaling()
    q = np.array([0.0, 13.0])  # joint b: 13 rad * 2^24 * 100 / 2pi = 3.47e9 counts - 2^30 > 2^31
    counts = scaling.to_counts(q)
    assert counts[1] > (1 << 31)
    unwrapper = PositionUnwrapper(2)
    for qb in np.linspace(7.0, 13.0, 601):  # the drive reports a ramp from inside the int32 range
        measured = scaling.to_radians(unwrapper.update(wrap_int32(scaling.to_counts(np.array([0.0, qb])))))
    np.testing.assert_allclose(measured, q, atol=1e-9)


# ---------------------------------------------------------------- start-up SDOs and PDO layout
@pytest.mark.parametrize("period,expected", [(0.001, (1, -3)), (0.002, (2, -3)), (0.00025, (25, -5)),
                                             (0.0005, (5, -4)), (0.004, (4, -3))])
def test_interpolation_time_period_encodes_the_cycle(period, expected):
    value, index = interpolation_time_period(period)
    assert (value, index) == expected
    assert value * 10.0 ** index == pytest.approx(period, rel=1e-12)


def test_interpolation_time_period_rejects_unrepresentable_cycle():
    with pytest.raises(EthercatConfigError, match="cycle_period"):
        interpolation_time_period(1.0 / 3000.0)


def test_startup_sdos_set_csp_interpolation_period_and_window():
    cfg = make(cycle_period=0.002)
    sdos = {(s.index, s.subindex): s.data for s in cfg.startup_sdos(cfg.slaves[0])}
    assert sdos[(0x6060, 0)] == bytes([8])
    assert sdos[(0x60C2, 1)] == bytes([2])
    assert sdos[(0x60C2, 2)] == struct.pack("<b", -3)
    assert sdos[(0x6065, 0)] == struct.pack("<I", 0xFFFFFFFF)


def test_pdo_remap_sequence_follows_etg_order():
    cfg = make()
    seq = [(s.index, s.subindex, s.data) for s in pdo_mapping_sdos(cfg.slaves[0])]
    u8, u16, u32 = (lambda v: struct.pack("<B", v)), (lambda v: struct.pack("<H", v)), (lambda v: struct.pack("<I", v))
    assert seq[:6] == [(0x1C12, 0, u8(0)), (0x1600, 0, u8(0)), (0x1600, 1, u32(0x60400010)),
                       (0x1600, 2, u32(0x607A0020)), (0x1600, 0, u8(2)), (0x1C12, 1, u16(0x1600))]
    assert seq[6] == (0x1C12, 0, u8(1))
    assert seq[7:9] == [(0x1C13, 0, u8(0)), (0x1A00, 0, u8(0))]
    assert (0x1A00, 4, u32(0x603F0010)) in seq
    assert seq[-1] == (0x1C13, 0, u8(1))


def test_default_process_image_layout_is_packed_little_endian():
    cfg = make()
    tx = cfg.slaves[0].tx_pdo.layout()
    assert tx.struct_format == "<HiiH" and tx.byte_size == 12
    assert tx.position_of(cia402.POSITION_ACTUAL_VALUE) == 1
    values = struct.unpack(tx.struct_format, struct.pack("<HiiH", 0x1237, -5, 99, 0x8611))
    assert values[tx.position_of(cia402.STATUSWORD)] == 0x1237 and values[1] == -5
    rx = cfg.slaves[0].rx_pdo.layout()
    assert rx.struct_format == "<Hi" and rx.byte_size == 6


def test_padding_entries_take_space_but_no_field():
    pdo = {"index": 0x1A00, "entries": [[0x6041, 0, 16], [0, 0, 16], [0x6064, 0, 32]]}
    cfg = make(drive_defaults=dict(BASE["drive_defaults"], tx_pdo=pdo))
    layout = cfg.slaves[0].tx_pdo.layout()
    assert layout.byte_size == 8 and layout.position_of(cia402.POSITION_ACTUAL_VALUE) == 1


# ---------------------------------------------------------------- validation
@pytest.mark.parametrize("change,pattern", [
    ({"slaves": [{"name": "a", "product_code": 1, "joint": "j", "encoder_counts_per_rev": 10}]},
     r"slaves\[0\]\.vendor_id is missing"),
    ({"drive_defaults": {"encoder_counts_per_rev": 10, "gear_ratio": 0}}, r"slaves\[0\]\.gear_ratio = 0 must be > 0"),
    ({"drive_defaults": {"encoder_counts_per_rev": 10, "direction": 2}}, r"slaves\[0\]\.direction = 2 must be \+1 or -1"),
    ({"drive_defaults": {"encoder_counts_per_rev": 0}}, r"slaves\[0\]\.encoder_counts_per_rev = 0 must be >= 1"),
    ({"cycle_period": -0.001}, r"cycle_period = -0.001 must be >= 1e-05"),
    ({"distributed_clocks": {"enabled": True, "sync0_shift": 0.002}}, r"sync0_shift = 0.002 s must be < cycle_period"),
    ({"receive_timeout": 0.0015}, r"receive_timeout = 0.0015 s must be < cycle_period"),
    ({"bus_timeout": 0.0015}, r"bus_timeout = 0.0015 s must be > 2 cycle_period"),
    ({"bus_timeout": 0.3, "sm_watchdog": 0.25}, r"sm_watchdog = 0.25 s must be > bus_timeout = 0.3 s"),
    ({"sm_watchdog": 7.0}, r"sm_watchdog = 7.0 must be <= 6.5535"),
    ({"interface": ""}, r"interface = '' must be a network interface name"),
    ({"slaves": []}, r"slaves = \[\] must be a non-empty list"),
    ({"bogus": 1}, r"unknown keys \['bogus'\]"),
])
def test_invalid_configuration_is_refused_naming_the_field(change, pattern):
    with pytest.raises(EthercatConfigError, match=pattern):
        make(**change)


def test_duplicate_joint_is_refused_naming_both_slaves():
    slaves = copy.deepcopy(BASE["slaves"])
    slaves[1]["joint"] = "joint_a"
    with pytest.raises(EthercatConfigError, match=r"slaves\[1\]\.joint = 'joint_a' repeats slaves\[0\]\.joint"):
        make(slaves=slaves)


def test_pdo_without_target_position_is_refused():
    pdo = {"index": 0x1600, "entries": [[0x6040, 0, 16]]}
    with pytest.raises(EthercatConfigError, match=r"slaves\[0\]\.rx_pdo\.entries must map 0x607A:00"):
        make(drive_defaults=dict(BASE["drive_defaults"], rx_pdo=pdo))


def test_unaligned_pdo_entry_is_refused():
    pdo = {"index": 0x1A00, "entries": [[0x6041, 0, 12], [0x6064, 0, 32]]}
    with pytest.raises(EthercatConfigError, match=r"tx_pdo\.entries\[0\]\.bit_length = 12"):
        make(drive_defaults=dict(BASE["drive_defaults"], tx_pdo=pdo))


def test_startup_sdo_value_out_of_type_range_is_refused():
    extra = [{"index": 0x6091, "subindex": 1, "type": "u8", "value": 300}]
    with pytest.raises(EthercatConfigError, match=r"0x6091:01 value 300 does not fit type u8"):
        make(drive_defaults=dict(BASE["drive_defaults"], startup_sdos=extra))


def test_repository_config_loads_six_drives_for_the_irb120_joints():
    cfg = load_config(os.path.join(REPO, "config", "ethercat.yaml"), interface="ecat_x")
    assert cfg.interface == "ecat_x"
    assert cfg.joint_names == tuple(f"joint_{k}" for k in range(1, 7))
    assert cfg.cycle_period == 0.001 and cfg.dc_enabled
    assert [s.position for s in cfg.slaves] == list(range(6))
