"""LIN / CIRC coarse interpolation (paper Eq. 1-7, corrected, see docs/paper.md)."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from industrial_motion.planning.cartesian import (
    CENTRE_DISTANCE_TOLERANCE, COLLINEAR_TOLERANCE, AmbiguousCircle, CentreNotEquidistant, CoincidentPoints,
    CollinearPoints, InvalidStep, arc_waypoints, line_waypoints, segment_count)
from industrial_motion.model.rotations import relative_angle as rotation_angle
from industrial_motion.errors import InvalidInput


def pose(p, rotvec=(0.0, 0.0, 0.0)):
    m = np.eye(4)
    m[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    m[:3, 3] = p
    return m


# ---------------------------------------------------------------- LIN


def test_segment_count_is_corrected_eq2_not_printed_form():
    # corrected: N = Ent(L / dL) + 1 ; printed Ent(L / (dL + 1)) would give 0 here
    assert segment_count(0.5, 0.001) == 501
    assert segment_count(0.5005, 0.001) == 501
    assert segment_count(0.0004, 0.001) == 1
    assert int(np.floor(0.5 / (0.001 + 1))) == 0


@pytest.mark.parametrize("length,step", [(0.5, 0.001), (0.1234, 0.003), (0.3, 0.07), (0.0009, 0.001)])
def test_lin_point_count_and_uniform_spacing_never_exceeding_step(length, step):
    d = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    p0 = np.array([0.3, 0.1, 0.4])
    path = line_waypoints(pose(p0), pose(p0 + length * d), max_step=step)
    assert abs(path.length - length) < 1e-15
    n = int(np.floor(path.length / step)) + 1  # L of Eq. 1 as computed from the two poses
    assert path.poses.shape == (n + 1, 4, 4)
    gaps = np.linalg.norm(np.diff(path.poses[:, :3, 3], axis=0), axis=1)
    assert np.all(gaps <= step + 1e-15)
    np.testing.assert_allclose(gaps, length / n, rtol=0, atol=1e-14)
    np.testing.assert_allclose(path.s, np.arange(n + 1) * length / n, atol=1e-14)


def test_lin_step_from_velocity_and_period():
    path = line_waypoints(pose([0, 0, 0]), pose([0.1, 0, 0]), velocity=0.25, period=0.004)  # dL = 1 mm
    assert len(path.u) == 101 + 1


def test_lin_end_points_exact_and_points_on_the_line():
    a, b = pose([0.4, -0.2, 0.3], [0.1, 0.2, 0.3]), pose([0.1, 0.25, 0.6], [-0.5, 0.1, 1.0])
    path = line_waypoints(a, b, max_step=0.002)
    np.testing.assert_array_equal(path.poses[0], a)
    np.testing.assert_array_equal(path.poses[-1], b)
    p = path.poses[:, :3, 3]
    d = (b[:3, 3] - a[:3, 3]) / np.linalg.norm(b[:3, 3] - a[:3, 3])
    perp = (p - a[:3, 3]) - np.outer((p - a[:3, 3]) @ d, d)
    assert np.max(np.linalg.norm(perp, axis=1)) < 1e-15


def test_lin_orientation_is_slerp_synchronised_with_position():
    a, b = pose([0.4, 0.0, 0.3]), pose([0.6, 0.0, 0.3], [0.0, 0.0, 1.2])
    path = line_waypoints(a, b, max_step=0.001)
    frac_pos = np.linalg.norm(path.poses[:, :3, 3] - a[:3, 3], axis=1) / 0.2
    frac_rot = np.array([rotation_angle(a[:3, :3], m[:3, :3]) for m in path.poses]) / 1.2
    np.testing.assert_allclose(frac_pos, frac_rot, atol=1e-12)
    # slerp about a fixed axis: every intermediate rotation is about z
    rv = Rotation.from_matrix(path.poses[:, :3, :3]).as_rotvec()
    np.testing.assert_allclose(rv[:, :2], 0.0, atol=1e-12)
    np.testing.assert_allclose(path.angle, frac_rot * 1.2, atol=1e-12)


def test_lin_rotation_step_adds_points_when_orientation_changes_faster_than_position():
    a, b = pose([0.4, 0.0, 0.3]), pose([0.41, 0.0, 0.3], [0.0, 0.0, 1.0])
    path = line_waypoints(a, b, max_step=0.005, max_angle_step=np.deg2rad(1.0))
    steps = [rotation_angle(x[:3, :3], y[:3, :3]) for x, y in zip(path.poses[:-1], path.poses[1:])]
    assert len(path.u) == segment_count(1.0, np.deg2rad(1.0)) + 1
    assert max(steps) <= np.deg2rad(1.0) + 1e-12


def test_pure_reorientation_is_a_valid_lin():
    a, b = pose([0.4, 0.0, 0.3]), pose([0.4, 0.0, 0.3], [0.3, 0.0, 0.0])
    path = line_waypoints(a, b, max_step=0.001, max_angle_step=0.01)
    assert len(path.u) == 31 + 1
    np.testing.assert_allclose(path.poses[:, :3, 3], np.tile(a[:3, 3], (32, 1)), atol=0)
    assert path.length == 0.0 and np.all(path.s == 0.0)
    np.testing.assert_array_equal(path.poses[-1], b)


def test_lin_rejects_coincident_start_and_goal():
    with pytest.raises(CoincidentPoints, match=r"LIN start and goal coincide: distance 0 m < 1e-07 m"):
        line_waypoints(pose([0.4, 0, 0.3]), pose([0.4, 0, 0.3]), max_step=0.001)


@pytest.mark.parametrize("step", [0.0, -1e-3, float("nan"), float("inf")])
def test_lin_rejects_step_not_positive_finite(step):
    with pytest.raises(InvalidStep, match=r"max_step must be a finite value > 0 m, got"):
        line_waypoints(pose([0, 0, 0]), pose([0.1, 0, 0]), max_step=step)


def test_lin_rejects_velocity_without_period_and_no_step():
    with pytest.raises(InvalidStep, match="velocity and period must be given together"):
        line_waypoints(pose([0, 0, 0]), pose([0.1, 0, 0]), velocity=0.1)
    with pytest.raises(InvalidStep, match="no step given"):
        line_waypoints(pose([0, 0, 0]), pose([0.1, 0, 0]))
    with pytest.raises(InvalidStep, match="period must be a finite value > 0 s, got -0.001"):
        line_waypoints(pose([0, 0, 0]), pose([0.1, 0, 0]), velocity=0.1, period=-0.001)
    with pytest.raises(InvalidStep, match="max_angle_step must be a finite value > 0 rad, got nan"):
        line_waypoints(pose([0, 0, 0]), pose([0.1, 0, 0]), 0.001, max_angle_step=float("nan"))


def test_lin_rejects_nan_and_non_rotation_poses():
    bad = pose([0, 0, 0])
    bad[0, 3] = np.nan
    with pytest.raises(InvalidInput, match="start pose contains NaN or inf"):
        line_waypoints(bad, pose([0.1, 0, 0]), max_step=0.001)
    skew = pose([0, 0, 0])
    skew[0, 1] = 0.1
    with pytest.raises(InvalidInput, match="goal pose rotation is not a proper rotation"):
        line_waypoints(pose([0.1, 0, 0]), skew, max_step=0.001)
    with pytest.raises(InvalidInput, match=r"goal pose must be a \(4, 4\) homogeneous transform, got shape \(3, 3\)"):
        line_waypoints(pose([0.1, 0, 0]), np.eye(3), max_step=0.001)


# ---------------------------------------------------------------- CIRC


def circle_points(centre, radius, normal, angles):
    normal = np.asarray(normal, float) / np.linalg.norm(normal)
    e1 = np.cross(normal, [1.0, 0.3, 0.2])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    return [np.asarray(centre) + radius * (np.cos(t) * e1 + np.sin(t) * e2) for t in angles]


@pytest.mark.parametrize("angles", [(0.0, 0.7, 1.9), (0.0, 2.0, 3.0), (0.3, 3.0, 6.0), (0.0, 0.01, 0.02)])
def test_circ_interim_centre_radius_angles_and_every_point_at_radius(angles):
    centre, radius, normal = np.array([0.4, 0.1, 0.5]), 0.15, np.array([0.2, -0.4, 1.0])
    p1, p2, p3 = circle_points(centre, radius, normal, angles)
    path = arc_waypoints(pose(p1), pose(p3), max_step=0.001, interim=p2)
    arc = path.curve
    np.testing.assert_allclose(arc.centre, centre, atol=1e-12)
    assert abs(arc.radius - radius) < 1e-12
    total = angles[2] - angles[0]
    assert abs(arc.angle - total) < 1e-12 and abs(arc.interim_angle - (angles[1] - angles[0])) < 1e-12
    r = np.linalg.norm(path.poses[:, :3, 3] - arc.centre, axis=1)
    assert np.max(np.abs(r - arc.radius)) < 1e-12
    # counted by the corrected Eq. 6 with dtheta = dL / R, spacing uniform in angle and <= dL
    n = int(np.floor(total / (0.001 / arc.radius))) + 1
    assert len(path.u) == n + 1
    chords = np.linalg.norm(np.diff(path.poses[:, :3, 3], axis=0), axis=1)
    np.testing.assert_allclose(chords, 2 * radius * np.sin(total / n / 2), atol=1e-13)
    assert np.all(chords <= 0.001)
    np.testing.assert_allclose(path.s[-1], radius * total, rtol=1e-12)
    # in the plane and passing through the interim point
    np.testing.assert_allclose((path.poses[:, :3, 3] - centre) @ (normal / np.linalg.norm(normal)), 0, atol=1e-12)
    assert np.min(np.linalg.norm(path.pose_at(np.linspace(0, 1, 20001))[:, :3, 3] - p2, axis=1)) < 1e-4


def test_circ_end_points_exact_and_orientation_slerp_end_points():
    centre = np.array([0.4, 0.0, 0.4])
    p1, p2, p3 = circle_points(centre, 0.1, [0, 0, 1], (0.0, 1.0, 2.5))
    a, b = pose(p1, [0.1, 0, 0]), pose(p3, [0.0, 0.5, 0.2])
    path = arc_waypoints(a, b, max_step=0.002, interim=p2)
    np.testing.assert_array_equal(path.poses[0], a)
    np.testing.assert_array_equal(path.poses[-1], b)
    frac_rot = np.array([rotation_angle(a[:3, :3], m[:3, :3]) for m in path.poses]) / rotation_angle(a[:3, :3], b[:3, :3])
    np.testing.assert_allclose(frac_rot, path.u, atol=1e-9)


def test_circ_points_are_evaluated_directly_without_drift():
    # 1 million steps of the printed recurrence drift; the direct evaluation stays on the circle
    centre = np.zeros(3)
    p1, p2, p3 = circle_points(centre, 1.0, [0, 0, 1], (0.0, 3.0, 6.2))
    path = arc_waypoints(pose(p1), pose(p3), max_step=1e-5, interim=p2)
    assert len(path.u) > 600_000
    r = np.linalg.norm(path.poses[:, :3, 3], axis=1)
    assert np.max(np.abs(r - 1.0)) < 1e-12
    np.testing.assert_allclose(path.poses[-1, :3, 3], p3, atol=0)


def test_circ_local_frame_is_eq5_transform():
    centre = np.array([0.4, 0.1, 0.5])
    p1, p2, p3 = circle_points(centre, 0.2, [0, 1, 1], (0.0, 1.0, 2.0))
    arc = arc_waypoints(pose(p1), pose(p3), max_step=0.01, interim=p2).curve
    t = arc.base_T_arc
    n, o, a = t[:3, 0], t[:3, 1], t[:3, 2]
    np.testing.assert_allclose(t[:3, :3].T @ t[:3, :3], np.eye(3), atol=1e-14)
    assert np.linalg.det(t[:3, :3]) > 0
    np.testing.assert_allclose(t[:3, 3], centre, atol=1e-12)
    np.testing.assert_allclose(n, (p1 - centre) / 0.2, atol=1e-12)
    # a local point [R cos phi, 0, R sin phi] maps to the base point on the arc (Eq. 5 and direct Eq. 7)
    phi = 0.8
    np.testing.assert_allclose(t @ [0.2 * np.cos(phi), 0, 0.2 * np.sin(phi), 1], np.r_[arc.position_at(phi / arc.angle)[0], 1])
    np.testing.assert_allclose(np.cross(a, n), o, atol=1e-14)  # n, o, a right-handed


def test_circ_centre_mode_takes_the_shorter_arc():
    centre = np.array([0.4, 0.0, 0.4])
    p1, _, p3 = circle_points(centre, 0.15, [0, 0, 1], (0.0, 0, 4.0))  # 4 rad one way = 2.28 rad the other
    path = arc_waypoints(pose(p1), pose(p3), max_step=0.001, centre=centre)
    assert abs(path.curve.angle - (2 * np.pi - 4.0)) < 1e-12
    r = np.linalg.norm(path.poses[:, :3, 3] - centre, axis=1)
    assert np.max(np.abs(r - 0.15)) < 1e-12
    np.testing.assert_allclose(path.poses[-1, :3, 3], p3, atol=1e-15)


def test_circ_full_circle_by_centre_axis_angle():
    centre = np.array([0.4, 0.0, 0.4])
    start = centre + [0.1, 0, 0]
    path = arc_waypoints(pose(start), None, max_step=0.001, centre=centre, axis=[0, 0, 1], angle=2 * np.pi)
    assert abs(path.length - 2 * np.pi * 0.1) < 1e-12
    np.testing.assert_allclose(path.poses[-1, :3, 3], start, atol=1e-15)
    np.testing.assert_allclose(path.poses[:, :3, :3], np.tile(np.eye(3), (len(path.u), 1, 1)), atol=1e-15)
    # right-hand rule about +z: the first step moves toward +y
    assert path.poses[1, 1, 3] > 0
    neg = arc_waypoints(pose(start), None, max_step=0.001, centre=centre, axis=[0, 0, 1], angle=-np.pi / 2)
    np.testing.assert_allclose(neg.poses[-1, :3, 3], centre + [0, -0.1, 0], atol=1e-15)


def test_circ_rejects_collinear_points():
    with pytest.raises(CollinearPoints, match=r"are collinear: \|\(interim - start\) x \(goal - start\)\| = .* m\^2 < 1e-08 m\^2"):
        arc_waypoints(pose([0, 0, 0]), pose([0.2, 0, 0]), max_step=0.001, interim=[0.1, 1e-10, 0])
    # just above the tolerance is a (huge) valid circle
    arc_waypoints(pose([0, 0, 0]), pose([0.2, 0, 0]), max_step=0.01, interim=[0.1, 2 * COLLINEAR_TOLERANCE / 0.2, 0])


def test_circ_rejects_coincident_points():
    with pytest.raises(CoincidentPoints, match=r"CIRC start \[0.0, 0.0, 0.0\] and interim \[0.0, 0.0, 0.0\] coincide"):
        arc_waypoints(pose([0, 0, 0]), pose([0.2, 0, 0]), max_step=0.001, interim=[0, 0, 0])
    with pytest.raises(CoincidentPoints, match=r"CIRC interim .* and goal .* coincide"):
        arc_waypoints(pose([0, 0, 0]), pose([0.2, 0, 0]), max_step=0.001, interim=[0.2, 0, 0])
    with pytest.raises(CoincidentPoints, match=r"CIRC start .* and centre .* coincide: radius 0 m"):
        arc_waypoints(pose([0, 0, 0]), pose([0.2, 0, 0]), max_step=0.001, centre=[0, 0, 0])


def test_circ_rejects_start_equal_goal_with_interim_as_ambiguous():
    with pytest.raises(AmbiguousCircle, match=r"start .* = goal .* with an interim point is ambiguous"):
        arc_waypoints(pose([0.1, 0, 0]), pose([0.1, 0, 0]), max_step=0.001, interim=[0.2, 0.1, 0])


def test_circ_rejects_ambiguous_centre_mode_half_circle_and_full_circle():
    with pytest.raises(AmbiguousCircle, match="a half circle by centre has no defined plane"):
        arc_waypoints(pose([0.1, 0, 0]), pose([-0.1, 0, 0]), max_step=0.001, centre=[0, 0, 0])
    with pytest.raises(AmbiguousCircle, match="plane and sense of the full circle are undefined"):
        arc_waypoints(pose([0.1, 0, 0]), pose([0.1, 0, 0]), max_step=0.001, centre=[0, 0, 0])


def test_circ_rejects_centre_not_equidistant():
    with pytest.raises(CentreNotEquidistant, match=r"\|start - centre\| = 0.1 m, \|goal - centre\| = 0.1001 m, difference 0.0001 m > 1e-05 m"):
        arc_waypoints(pose([0.1, 0, 0]), pose([0, 0.1001, 0]), max_step=0.001, centre=[0, 0, 0])
    # within the tolerance it is accepted, points on the start radius
    path = arc_waypoints(pose([0.1, 0, 0]), pose([0, 0.1 + 0.5 * CENTRE_DISTANCE_TOLERANCE, 0]), max_step=0.001, centre=[0, 0, 0])
    assert np.max(np.abs(np.linalg.norm(path.poses[:, :3, 3], axis=1) - 0.1)) < 1e-12


@pytest.mark.parametrize("step", [0.0, -0.5, float("nan")])
def test_circ_rejects_step_not_positive_finite(step):
    with pytest.raises(InvalidStep, match="max_step must be a finite value > 0 m"):
        arc_waypoints(pose([0.1, 0, 0]), pose([0, 0.1, 0]), max_step=step, centre=[0, 0, 0])


def test_circ_rejects_bad_mode_arguments():
    a, b = pose([0.1, 0, 0]), pose([0, 0.1, 0])
    with pytest.raises(InvalidInput, match="exactly one of an interim point or a centre point"):
        arc_waypoints(a, b, max_step=0.001)
    with pytest.raises(InvalidInput, match="exactly one of an interim point or a centre point"):
        arc_waypoints(a, b, max_step=0.001, interim=[0.07, 0.07, 0], centre=[0, 0, 0])
    with pytest.raises(InvalidInput, match="with an interim point takes no axis or angle"):
        arc_waypoints(a, b, max_step=0.001, interim=[0.07, 0.07, 0], angle=1.0)
    with pytest.raises(InvalidInput, match="with an interim point needs a goal pose"):
        arc_waypoints(a, None, max_step=0.001, interim=[0.07, 0.07, 0])
    with pytest.raises(InvalidInput, match="CIRC by centre needs a goal pose, or an axis and an angle"):
        arc_waypoints(a, None, max_step=0.001, centre=[0, 0, 0])
    with pytest.raises(InvalidInput, match="CIRC by centre needs a goal point, or an axis and an angle"):
        arc_waypoints(a, None, max_step=0.001, centre=[0, 0, 0], axis=[0, 0, 1])
    with pytest.raises(InvalidInput, match=r"CIRC angle must be finite with 0 < \|angle\| <= 2π rad, got 7.0"):
        arc_waypoints(a, None, max_step=0.001, centre=[0, 0, 0], axis=[0, 0, 1], angle=7.0)
    with pytest.raises(InvalidInput, match=r"CIRC axis \[0.0, 0.0, 0.0\] has zero length"):
        arc_waypoints(a, None, max_step=0.001, centre=[0, 0, 0], axis=[0, 0, 0], angle=1.0)
    with pytest.raises(InvalidInput, match="is not perpendicular to the radius"):
        arc_waypoints(a, None, max_step=0.001, centre=[0, 0, 0], axis=[1, 0, 1], angle=1.0)
    with pytest.raises(InvalidInput, match=r"is not the end .* of the arc of angle 1.0 rad"):
        arc_waypoints(a, b, max_step=0.001, centre=[0, 0, 0], axis=[0, 0, 1], angle=1.0)
    with pytest.raises(InvalidInput, match=r"interim must be a \(3,\) position in m"):
        arc_waypoints(a, b, max_step=0.001, interim=[0.07, 0.07])
    with pytest.raises(InvalidInput, match="centre contains NaN or inf"):
        arc_waypoints(a, b, max_step=0.001, centre=[0, np.nan, 0])


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=9, max_size=9), st.floats(0.0005, 0.05))
def test_circ_random_three_points_every_point_on_the_circumcircle(xs, step):
    p1, p2, p3 = np.reshape(xs, (3, 3))
    u, v = p2 - p1, p3 - p1
    if np.linalg.norm(np.cross(u, v)) < 1e-3 or min(np.linalg.norm(u), np.linalg.norm(v), np.linalg.norm(p3 - p2)) < 1e-3:
        return
    path = arc_waypoints(pose(p1), pose(p3), max_step=step, interim=p2)
    c, r = path.curve.centre, path.curve.radius
    for p in (p1, p2, p3):  # independent oracle: the centre is equidistant from the three points
        assert abs(np.linalg.norm(p - c) - r) < 1e-12 * max(1.0, r)
    d = np.linalg.norm(path.poses[:, :3, 3] - c, axis=1)
    assert np.max(np.abs(d - r)) < 1e-12 * max(1.0, r)
    chords = np.linalg.norm(np.diff(path.poses[:, :3, 3], axis=0), axis=1)
    assert np.all(chords <= step * (1 + 1e-12))
