"""PVT record packing: golden bytes, round trip, ranges."""

import numpy as np
import pytest
from hypothesis import given, strategies as st

from snakecli.errors import LimitViolation
from snakecli.hardware.epos2.records import check_records, pack_record, pack_records, unpack_record


def test_golden_record_negative_position_and_velocity():
    # -1000 qc = 0xFFFFFC18 LE, -25 rpm = 0xFFFFE7 (INT24) LE, 10 ms
    assert pack_record(-1000, -25, 10) == bytes([0x18, 0xFC, 0xFF, 0xFF, 0xE7, 0xFF, 0xFF, 0x0A])


def test_golden_record_positive_extremes():
    assert pack_record(0x12345678, 0x7FFFFF, 255) == bytes.fromhex("78563412ffff7fff")
    assert pack_record(-(2**31), -(2**23), 0) == bytes.fromhex("00000080000080" "00")


@given(st.integers(-(2**31), 2**31 - 1), st.integers(-(2**23), 2**23 - 1), st.integers(0, 255))
def test_round_trip(p, v, t):
    r = unpack_record(pack_record(p, v, t))
    assert (r.position, r.velocity, r.time_ms) == (p, v, t)


@pytest.mark.parametrize("p,v,t", [(2**31, 0, 10), (0, 2**23, 10), (0, -(2**23) - 1, 10), (0, 0, 256)])
def test_out_of_range_refused(p, v, t):
    with pytest.raises(LimitViolation):
        pack_record(p, v, t)


def test_pack_records_matches_single_packing():
    rng = np.random.default_rng(1)
    pos = rng.integers(-(2**31), 2**31 - 1, size=(5, 3))
    vel = rng.integers(-(2**23), 2**23 - 1, size=(5, 3))
    vel[-1] = 0
    seg = np.array([1, 20, 255, 7, 0])
    packed = pack_records(pos, vel, seg)
    for j in range(3):
        for k in range(5):
            assert packed[j, k].tobytes() == pack_record(int(pos[k, j]), int(vel[k, j]), int(seg[k]))


def test_check_records_names_sample_and_node():
    pos = np.zeros((3, 2), dtype=np.int64)
    vel = np.zeros((3, 2), dtype=np.int64)
    with pytest.raises(LimitViolation, match="sample 1: segment time 0 ms"):
        check_records(pos, vel, np.array([10, 0, 0]))
    with pytest.raises(LimitViolation, match="last sample's segment time must be 0"):
        check_records(pos, vel, np.array([10, 10, 5]))
    vel[1, 1] = 2**23
    with pytest.raises(LimitViolation, match="sample 1, node 12"):
        check_records(pos, vel, np.array([10, 10, 0]), np.array([11, 12]))
