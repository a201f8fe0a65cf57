"""Tests of the message conversions of the snapshot node (industrial_motion.ros.snapshot_conversions).
Message classes only, no ROS master."""
import numpy as np
import pytest
from geometry_msgs.msg import Point
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from industrial_motion.errors import InvalidInput
from industrial_motion.ros.snapshot_conversions import (MarkerStore, camera_from_request, joint_positions,
                                                        line_strip_marker, marker_to_primitives, obstacle_markers,
                                                        pose_matrix)
from industrial_motion.srv import SnapshotRequest
from industrial_motion.viz.snapshot import Camera


def _marker(kind, points=(), frame="base_link", ns="n", mid=0, action=Marker.ADD):
    m = Marker(type=kind, action=action, ns=ns, id=mid)
    m.header.frame_id = frame
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = 0.01
    m.color = ColorRGBA(0.1, 0.2, 0.3, 1.0)
    m.points = [Point(*p) for p in points]
    return m


def test_marker_pose_is_applied_to_its_points():
    m = _marker(Marker.LINE_STRIP, [(1, 0, 0), (1, 1, 0)])
    m.pose.position.x = 0.5
    m.pose.orientation.z, m.pose.orientation.w = np.sin(np.pi / 4), np.cos(np.pi / 4)  # 90 deg about z
    lines, spheres, shapes = marker_to_primitives(m)
    assert len(lines) == 1 and not spheres and not shapes
    np.testing.assert_allclose(lines[0].points, [[0.5, 1, 0], [-0.5, 1, 0]], atol=1e-12)
    assert lines[0].width == pytest.approx(0.01)
    assert lines[0].color == pytest.approx((0.1, 0.2, 0.3, 1.0))


def test_pose_matrix_matches_rotation_of_a_known_quaternion():
    m = _marker(Marker.CUBE)
    m.pose.orientation.x, m.pose.orientation.w = 1.0, 0.0     # 180 deg about x
    np.testing.assert_allclose(pose_matrix(m.pose)[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-12)


def test_line_list_becomes_one_strip_per_pair_and_sphere_list_keeps_point_colours():
    lines, _, _ = marker_to_primitives(_marker(Marker.LINE_LIST, [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 1, 1)]))
    assert [len(s.points) for s in lines] == [2, 2]
    m = _marker(Marker.SPHERE_LIST, [(0, 0, 0), (1, 0, 0)])
    m.colors = [ColorRGBA(1, 0, 0, 1), ColorRGBA(0, 1, 0, 1)]
    _, spheres, _ = marker_to_primitives(m)
    np.testing.assert_allclose(spheres[0].color, [[1, 0, 0, 1], [0, 1, 0, 1]])


def test_cube_marker_becomes_a_box_of_the_marker_scale():
    m = _marker(Marker.CUBE)
    m.scale.x, m.scale.y, m.scale.z = 0.2, 0.4, 0.6
    m.pose.position.z = 1.0
    _, _, shapes = marker_to_primitives(m)
    v, _ = shapes[0].mesh.triangles(shapes[0].pose)
    np.testing.assert_allclose(v.min(axis=0), [-0.1, -0.2, 0.7])
    np.testing.assert_allclose(v.max(axis=0), [0.1, 0.2, 1.3])


def test_scaled_sphere_marker_has_unit_normals_of_the_ellipsoid():
    m = _marker(Marker.SPHERE)
    m.scale.x, m.scale.y, m.scale.z = 0.2, 0.2, 1.0
    _, _, shapes = marker_to_primitives(m)
    v, n = shapes[0].mesh.triangles(shapes[0].pose)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0)
    # ellipsoid x^2/a^2 + y^2/b^2 + z^2/c^2 = 1: the normal is parallel to (x/a^2, y/b^2, z/c^2)
    grad = v / np.array([0.1, 0.1, 0.5]) ** 2
    grad /= np.linalg.norm(grad, axis=1, keepdims=True)
    assert np.min(np.einsum("ij,ij->i", grad, n)) > 0.99


def test_marker_store_follows_rviz_add_delete_deleteall_semantics():
    store = MarkerStore(fixed_frames=("base_link",))
    store.update(MarkerArray(markers=[_marker(Marker.LINE_STRIP, [(0, 0, 0), (1, 0, 0)], mid=0),
                                      _marker(Marker.LINE_STRIP, [(0, 0, 0), (0, 1, 0)], mid=1),
                                      _marker(Marker.LINE_STRIP, [(0, 0, 0), (0, 0, 1)], frame="world", mid=2)]))
    assert len(store) == 2 and store.skipped_frames == {"world": 1}
    store.update(MarkerArray(markers=[_marker(Marker.LINE_STRIP, [(0, 0, 0), (2, 0, 0)], mid=0)]))  # MODIFY
    lines, _, _ = store.primitives()
    np.testing.assert_allclose(lines[0].points[-1], [2, 0, 0])
    store.update(MarkerArray(markers=[_marker(Marker.LINE_STRIP, mid=1, action=Marker.DELETE)]))
    assert len(store) == 1
    store.update(MarkerArray(markers=[_marker(Marker.LINE_STRIP, action=3),
                                      _marker(Marker.SPHERE_LIST, [(0, 0, 0)], mid=5)]))
    lines, spheres, _ = store.primitives()
    assert len(store) == 1 and not lines and len(spheres) == 1


def test_camera_request_zero_fields_take_the_defaults():
    default = Camera(eye=(1, 2, 3), target=(0, 0, 0.5), width=320, height=240)
    cam = camera_from_request(SnapshotRequest(), default)
    assert (cam.eye, cam.target, cam.up, cam.width, cam.height, cam.fov_y) == \
        (default.eye, default.target, default.up, 320, 240, default.fov_y)
    req = SnapshotRequest(width=64, height=48, fov_y=0.5)
    req.eye.x, req.target.z, req.up.y = 2.0, 1.0, 1.0
    cam = camera_from_request(req, default)
    assert cam.eye == (2.0, 0.0, 0.0) and cam.up == (0.0, 1.0, 0.0) and (cam.width, cam.height) == (64, 48)
    req.up.y, req.up.x, req.target.z = 0.0, 1.0, 0.0  # up parallel to the view direction (-x)
    with pytest.raises(InvalidInput, match="up"):
        camera_from_request(req, default)


def test_joint_positions_are_taken_by_name_and_missing_joints_named():
    js = JointState(name=["b", "a", "c"], position=[2.0, 1.0, 3.0])
    np.testing.assert_allclose(joint_positions(js, ("a", "b", "c")), [1.0, 2.0, 3.0])
    with pytest.raises(InvalidInput, match="'d'"):
        joint_positions(js, ("a", "d"))


def test_obstacle_and_line_strip_markers_round_trip_through_the_store():
    from industrial_motion.planning.collision import Obstacle

    pose = np.eye(4)
    pose[:3, 3] = (0.4, 0.1, 0.2)
    obstacles = [Obstacle("box", "box", (0.1, 0.2, 0.3), pose), Obstacle("cyl", "cylinder", (0.05, 0.4), np.eye(4))]
    msg = obstacle_markers(obstacles, "base_link", {"box": (1, 0, 0, 1)})
    assert msg.markers[0].action == 3 and [m.type for m in msg.markers[1:]] == [Marker.CUBE, Marker.CYLINDER]
    msg.markers.append(line_strip_marker([[0, 0, 0], [1, 1, 1]], "base_link", "p", 0, 0.01, (0, 1, 0, 1)))
    store = MarkerStore()
    store.update(msg)
    lines, _, shapes = store.primitives()
    v, _ = shapes[0].mesh.triangles(shapes[0].pose)  # sorted by (ns, id): scene/0 = box
    np.testing.assert_allclose(v.min(axis=0), [0.35, 0.0, 0.05], atol=1e-12)
    v, _ = shapes[1].mesh.triangles(shapes[1].pose)
    np.testing.assert_allclose(v.max(axis=0), [0.05, 0.05, 0.2], atol=1e-3)
    assert shapes[0].color == (1.0, 0.0, 0.0, 1.0) and len(lines) == 1


def test_shared_obstacle_markers_use_full_extents_names_and_the_given_default_color():
    from industrial_motion.planning.collision import Obstacle
    from industrial_motion.ros import markers
    from industrial_motion.viz.snapshot import OBSTACLE_COLOR

    obstacles = [Obstacle("ball", "sphere", (0.05,), np.eye(4)), Obstacle("cyl", "cylinder", (0.05, 0.4), np.eye(4))]
    msg = markers.obstacle_markers(obstacles, "base_link", (0.6, 0.6, 0.65, 0.8), {"cyl": (0, 0, 1, 1)},
                                   name_in_ns=True)
    ball, cyl = msg.markers[1:]
    assert (ball.type, ball.ns, (ball.scale.x, ball.scale.y, ball.scale.z)) == (Marker.SPHERE, "scene/ball", (0.1, 0.1, 0.1))
    assert ball.text == "" and cyl.ns == "scene/cyl"
    assert (cyl.scale.x, cyl.scale.y, cyl.scale.z) == (0.1, 0.1, 0.4)
    assert [round(c, 6) for c in (ball.color.r, ball.color.g, ball.color.b, ball.color.a)] == [0.6, 0.6, 0.65, 0.8]
    assert (cyl.color.b, cyl.color.a) == (1.0, 1.0)
    # the snapshot module's name keeps the renderer's colour as the default, one "scene" namespace and
    # empty text (rviz warns "Non-empty text is ignored." for shape markers with text)
    m = obstacle_markers(obstacles, "base_link").markers[1]
    assert m.ns == "scene"
    np.testing.assert_allclose((m.color.r, m.color.g, m.color.b, m.color.a), OBSTACLE_COLOR, atol=1e-6)
    assert m.text == ""
