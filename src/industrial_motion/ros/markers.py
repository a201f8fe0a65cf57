"""visualization_msgs builders for the scene obstacles and TCP paths shown in rviz.

Used by the motion_planner node (``~markers``: scene + planned TCP path) and the snapshot node
(``scene/markers``, ``executed_path/markers``). No OpenGL here: the renderer's colours are passed in.
"""
import numpy as np
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from industrial_motion.ros.conversions import pose_from_matrix


def color_msg(rgba):
    """std_msgs/ColorRGBA of an (r, g, b, a) tuple, each in [0, 1]."""
    r, g, b, a = (float(x) for x in rgba)
    return ColorRGBA(r, g, b, a)


def obstacle_markers(obstacles, frame_id, default_color, colors=None, ns="scene", name_in_ns=False):
    """visualization_msgs/MarkerArray of scene obstacles, preceded by a DELETEALL so a re-published
    scene replaces the old one in rviz.

    Parameters
    ----------
    obstacles : sequence of industrial_motion.planning.collision.Obstacle (name, shape, size m, base_M_obstacle (4, 4))
    frame_id : str, the frame of the obstacle poses (the robot base)
    default_color : (4,) RGBA of obstacles not in ``colors``
    colors : mapping obstacle name -> (4,) RGBA, optional
    ns : str, marker namespace; marker ``i`` is obstacle ``i``
    name_in_ns : bool
        Namespace ``"<ns>/<obstacle name>"`` (for clients that look obstacles up by name, and so rviz
        lists them by name). Not Marker.text: rviz ignores ``text`` on CUBE / CYLINDER / SPHERE
        markers and flags the display with a "Non-empty text is ignored." warning.

    Notes
    -----
    Marker.scale is the full extent (visualization_msgs/Marker): box = its sizes, cylinder =
    (2 r, 2 r, length), sphere = (2 r, 2 r, 2 r).
    """
    out = MarkerArray()
    clear = Marker()
    clear.action = Marker.DELETEALL
    clear.header.frame_id = frame_id
    out.markers.append(clear)
    for i, ob in enumerate(obstacles):
        m = Marker()
        m.header.frame_id = frame_id
        m.ns, m.id, m.action = (f"{ns}/{ob.name}" if name_in_ns else ns), i, Marker.ADD
        m.pose = pose_from_matrix(ob.base_M_obstacle)
        if ob.shape == "box":
            m.type = Marker.CUBE
            m.scale.x, m.scale.y, m.scale.z = (float(v) for v in ob.size)
        elif ob.shape == "cylinder":
            m.type = Marker.CYLINDER
            m.scale.x = m.scale.y = 2.0 * float(ob.size[0])
            m.scale.z = float(ob.size[1])
        else:
            m.type = Marker.SPHERE
            m.scale.x = m.scale.y = m.scale.z = 2.0 * float(ob.size[0])
        m.color = color_msg((colors or {}).get(ob.name, default_color))
        out.markers.append(m)
    return out


def line_strip_marker(points, frame_id, ns, marker_id, width, rgba):
    """visualization_msgs/Marker LINE_STRIP through ``points`` (N, 3) m in ``frame_id``, line ``width`` m."""
    m = Marker()
    m.header.frame_id = frame_id
    m.ns, m.id, m.type, m.action = ns, marker_id, Marker.LINE_STRIP, Marker.ADD
    m.pose.orientation.w = 1.0
    m.scale.x = float(width)
    m.color = color_msg(rgba)
    m.points = [Point(float(x), float(y), float(z)) for x, y, z in np.asarray(points, dtype=float).reshape(-1, 3)]
    return m
