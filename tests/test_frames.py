"""Frame conversions at the MAVLink boundary: ENU/FLU inside, NED/FRD outside."""

import math

import numpy as np
import pytest

from vectorpilot.frames import (GeodeticOrigin, euler_ned_frd, enu_to_ned, flu_to_frd, ned_to_enu, quat_enu_flu_to_ned_frd,
                                quat_ned_frd_to_enu_flu)
from vectorpilot.rotations import (cross, euler_to_quat, matrix_to_euler, quat_multiply, quat_to_matrix, quat_to_rows,
                                   rows_to_euler, uniform_quaternion)


def test_world_vectors_swap_north_east_and_flip_up():
    np.testing.assert_array_equal(enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    np.testing.assert_array_equal(ned_to_enu(enu_to_ned([1.0, 2.0, 3.0])), [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(flu_to_frd([1.0, 2.0, 3.0]), [1.0, -2.0, -3.0])


def test_facing_east_level_is_heading_90_degrees_in_ned():
    q_ned = quat_enu_flu_to_ned_frd(np.array([1.0, 0.0, 0.0, 0.0]))
    roll, pitch, yaw = matrix_to_euler(quat_to_matrix(q_ned))
    assert (roll, pitch) == pytest.approx((0.0, 0.0), abs=1e-12)
    assert yaw == pytest.approx(math.pi / 2)


def test_attitude_conversion_maps_body_vectors_consistently():
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = uniform_quaternion(rng.random(3))
        v_body = rng.normal(size=3)
        world_enu = quat_to_matrix(q) @ v_body
        world_ned = quat_to_matrix(quat_enu_flu_to_ned_frd(q)) @ flu_to_frd(v_body)
        np.testing.assert_allclose(world_ned, enu_to_ned(world_enu), atol=1e-12)
        back = quat_ned_frd_to_enu_flu(quat_enu_flu_to_ned_frd(q))
        np.testing.assert_allclose(back * np.sign(back[0]), q * np.sign(q[0]), atol=1e-12)


def test_nose_up_pitch_keeps_its_sign():
    q = euler_to_quat([0.0, -0.3, 0.0])  # FLU: negative pitch about +y (left) raises the nose
    _, pitch_ned, _ = matrix_to_euler(quat_to_matrix(quat_enu_flu_to_ned_frd(q)))
    assert pitch_ned == pytest.approx(0.3)  # FRD: positive pitch is nose up


def test_geodetic_round_trip_within_a_millimetre():
    home = GeodeticOrigin()
    local = np.array([120.0, -45.0, 30.0])
    lat, lon, alt = home.to_geodetic(local)
    assert alt == pytest.approx(518.0)
    np.testing.assert_allclose(home.to_local(lat, lon, alt), local, atol=1e-3)
    lat_north, _, _ = home.to_geodetic([0.0, 111.32, 0.0])
    assert lat_north - home.latitude_deg == pytest.approx(0.001, rel=1e-3)


def test_single_vector_conversions_equal_the_batched_ones():
    from vectorpilot.frames import enu_to_ned, flu_to_frd, quat_enu_flu_to_ned_frd, quat_ned_frd_to_enu_flu
    from vectorpilot.rotations import uniform_quaternion

    rng = np.random.default_rng(3)
    quats = uniform_quaternion(rng.random((50, 3)))
    vectors = rng.normal(size=(50, 3))
    for convert, batch in ((quat_enu_flu_to_ned_frd, quats), (quat_ned_frd_to_enu_flu, quats),
                           (enu_to_ned, vectors), (flu_to_frd, vectors)):
        np.testing.assert_allclose(np.stack([convert(row) for row in batch]), convert(batch), atol=1e-12)


def test_one_quaternion_product_and_cross_product_are_the_batched_ones_to_the_bit():
    """The one-vector paths (Python floats) give the batch's bits: the PID, which takes
    them, flies as the vectorised code it shares them with computes."""
    rng = np.random.default_rng(4)
    a, b = uniform_quaternion(rng.random((200, 3))), uniform_quaternion(rng.random((200, 3)))
    u, v = rng.normal(size=(200, 3)), rng.normal(size=(200, 3))
    u[::7] = 0.0        # zero components: their signs too
    v[::5, 1] = -0.0
    assert np.stack([quat_multiply(x, y) for x, y in zip(a, b)]).tobytes() == quat_multiply(a, b).tobytes()
    assert np.stack([cross(x, y) for x, y in zip(u, v)]).tobytes() == cross(u, v).tobytes()


def test_one_attitudes_euler_angles_are_the_batched_ones_within_an_ulp():
    """Telemetry's ATTITUDE takes one attitude's angles in Python floats (`rows_to_euler`, libm's
    atan2 and asin); a batch takes numpy's (`matrix_to_euler`). The same formula: on an AVX2 CPU the
    same bits, but on AVX-512 numpy's SIMD arctan2 and arcsin differ from libm's by an ulp on about
    8% of inputs. MAVLink and the ULog carry the angles as float32, where that ulp is gone."""
    q = uniform_quaternion(np.random.default_rng(5).random((500, 3)))
    q[::50] = [math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)]   # level: the zeros, and the clip's edge
    one = np.array([rows_to_euler(*quat_to_rows(*x.tolist())) for x in q])
    batch = matrix_to_euler(quat_to_matrix(q))
    np.testing.assert_array_max_ulp(one, batch, maxulp=1)
    np.testing.assert_array_max_ulp(np.stack([euler_ned_frd(x) for x in q]),
                                    np.stack([matrix_to_euler(quat_to_matrix(quat_enu_flu_to_ned_frd(x))) for x in q]),
                                    maxulp=1)
    assert np.array_equal(one.astype(np.float32), batch.astype(np.float32))
