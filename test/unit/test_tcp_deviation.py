"""tcp_deviation / polyline_distance against hand-computed ground truth."""
import numpy as np
import pytest

from industrial_motion.errors import InvalidInput
from industrial_motion.model.kinematics import fk
from industrial_motion.model.robot import load_robot, robot_paths
from industrial_motion.planning.tcp_deviation import polyline_distance, tcp_deviation

MODEL = load_robot(*robot_paths("irb120"))
Q = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])


def test_polyline_distance_is_the_distance_to_the_nearest_segment_point():
    vertices = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    points = np.array([[0.5, 0.2, 0.0],    # above the first segment: 0.2
                       [1.3, 0.5, 0.0],    # beside the second: 0.3
                       [-0.3, 0.0, 0.4],   # beyond the first vertex: |(-0.3, 0, 0.4)| = 0.5
                       [1.0, 1.0, 0.0]])   # on the last vertex
    np.testing.assert_allclose(polyline_distance(points, vertices), [0.2, 0.3, 0.5, 0.0], atol=1e-15)


def test_final_errors_are_the_goal_offset_of_the_last_state():
    # goal = last TCP pose moved by 2 mm along base x and turned by 1e-6 rad about the tool z axis
    last = fk(MODEL, Q)
    goal = last.copy()
    goal[:3, 3] += [0.002, 0.0, 0.0]
    c, s = np.cos(1e-6), np.sin(1e-6)
    goal[:3, :3] = last[:3, :3] @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    dev = tcp_deviation(MODEL, np.stack([np.zeros(6), Q]), lambda p: np.array([0.001, 0.003]), goal)
    assert dev.samples == 2 and dev.max == pytest.approx(0.003) and dev.mean == pytest.approx(0.002)
    assert dev.final_position_error == pytest.approx(0.002, abs=1e-15)
    assert dev.final_orientation_error == pytest.approx(1e-6, rel=1e-6)  # arccos would lose it to rounding


def test_tcp_deviation_rejects_an_empty_record():
    with pytest.raises(InvalidInput, match="joint_positions has shape"):
        tcp_deviation(MODEL, np.zeros((0, 6)), lambda p: p[:, 0], fk(MODEL, Q))
