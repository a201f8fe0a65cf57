#!/usr/bin/env python3
"""rostest node: config/demo.rviz loads in Debian's rviz and draws the robot (test/rviz.test).

The node starts ``Xvfb -fbdir`` (the X framebuffer is a memory-mapped XWD file, read here with numpy,
so no screenshot tool is needed) and rviz with ``LIBGL_ALWAYS_SOFTWARE=1``, publishes joint_states and
a magenta planned-path line strip, waits until the robot appears, and checks:

- robot: the bright (white, lit) pixels of the IRB 120 lie inside the projection of its FK geometry,
  computed from the Orbit view of demo.rviz (distance, yaw, pitch, focal point, field of view) and the
  size of the render panel (the region of the configured background colour), and cover most of it;
- planned path: magenta pixels at the projection of the marker's points;
- status: no red (error) and no orange (warning) text in the Displays panel, where rviz writes
  "Global Status: Error" and the names of displays in error / warning in those colours (the icons
  left of the text are not checked: the MarkerArray icon has a red ball), and no ``[ERROR]`` /
  ``[FATAL]`` line in rviz's output. The snapshot node runs too, so the Scene and Executed path
  displays receive their markers (scene/markers, executed_path/markers).

A negative control runs the same rviz with the RobotModel pointed at a missing parameter: then the
Displays panel must show red error pixels and no robot pixels, so the two checks can fail.
Screenshots are written to $ROS_HOME/rviz_screenshot_*.png.
"""
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
import unittest

import numpy as np
import rospy
import rostest
import yaml
from geometry_msgs.msg import Point
from PIL import Image
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "unit"))
from render_oracle import pinhole_project, robot_points  # noqa: E402

from industrial_motion.model.robot import load_robot, robot_paths  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CONFIG = os.path.join(REPO, "config", "demo.rviz")
SCREEN = (1200, 800)
Q = np.array([0.4, 0.3, -0.2, 0.5, 0.6, 0.0])
STARTUP_TIMEOUT = 120.0   # s, rviz on software GL on a shared machine
SETTLE = 3.0              # s, after the robot first appears (TF and markers arrive)
MARGIN = 8.0              # px, rviz's lighting / anti-aliasing / panel border vs the ideal projection
MAGENTA = (1.0, 0.0, 1.0)


def read_xwd(path):
    """(H, W, 3) uint8 RGB of an XWD file (Xvfb -fbdir screen, 24-bit depth, 32 bits per pixel)."""
    data = open(path, "rb").read()
    h = np.frombuffer(data, dtype=">u4", count=25)
    header_size, width, height = int(h[0]), int(h[4]), int(h[5])
    byte_order, bits_per_pixel, bytes_per_line, ncolors = int(h[7]), int(h[11]), int(h[12]), int(h[19])
    if bits_per_pixel != 32:
        raise ValueError(f"XWD {path}: {bits_per_pixel} bits per pixel, expected 32")
    offset = header_size + 12 * ncolors
    px = np.frombuffer(data, dtype=np.uint8, count=bytes_per_line * height, offset=offset)
    px = px.reshape(height, bytes_per_line)[:, : 4 * width].reshape(height, width, 4)
    return np.ascontiguousarray(px[..., [2, 1, 0]] if byte_order == 0 else px[..., [1, 2, 3]])


class _RvizCrashed(Exception):
    """rviz was killed by a signal before it drew its first frame."""


class Rviz:
    """Xvfb + rviz as subprocesses (own process groups), stopped by ``stop``."""

    def __init__(self, config, log_path):
        self.fbdir = tempfile.mkdtemp(prefix="viz_xvfb_")
        self.xvfb = subprocess.Popen(["Xvfb", "-displayfd", "1", "-screen", "0", f"{SCREEN[0]}x{SCREEN[1]}x24",
                                      "-fbdir", self.fbdir, "-nolisten", "tcp", "-nocursor"],
                                     stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, start_new_session=True)
        display = self.xvfb.stdout.readline().decode().strip()
        if not display:
            raise RuntimeError("Xvfb did not report a display number")
        env = dict(os.environ, DISPLAY=f":{display}", LIBGL_ALWAYS_SOFTWARE="1")
        self.log_path = log_path
        self.log = open(log_path, "w")
        self.rviz = subprocess.Popen(["rviz", "-d", config], env=env, stdout=self.log, stderr=subprocess.STDOUT,
                                     start_new_session=True)

    def screenshot(self):
        return read_xwd(os.path.join(self.fbdir, "Xvfb_screen0"))

    def output(self):
        self.log.flush()
        with open(self.log_path) as f:
            return f.read()

    def stop(self):
        for p in (self.rviz, self.xvfb):
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
        self.log.close()


MIN_PANEL_WIDTH = 300  # px, a run of background pixels this long in one row is the top of the 3D view


def render_panel(img, background):
    """(u0, v0, u1, v1) of the 3D render panel, or None while rviz has not drawn it.

    The top rows of the view are background (the camera looks down on the robot): the first row with a
    run of MIN_PANEL_WIDTH background pixels gives the top and the horizontal extent; the panel ends
    where a whole row across it has the colour of the UI just left of the panel (the status bar).
    """
    bg = np.all(img == np.asarray(background, dtype=np.uint8), axis=2)
    for v0 in range(img.shape[0]):
        row = np.concatenate([[False], bg[v0], [False]]).astype(np.int8)
        edges = np.flatnonzero(np.diff(row))
        starts, ends = edges[::2], edges[1::2]
        if len(starts) and np.max(ends - starts) >= MIN_PANEL_WIDTH:
            k = int(np.argmax(ends - starts))
            u0, u1 = int(starts[k]), int(ends[k])
            break
    else:
        return None
    ui = img[v0, max(u0 - 1, 0)]
    below = np.all(np.all(img[v0:, u0:u1] == ui, axis=2), axis=1)
    v1 = v0 + int(np.argmax(below)) if below.any() else img.shape[0]
    return u0, v0, u1, v1


def bright_mask(img):
    """Lit white robot surfaces: bright and nearly grey (rviz' UI outside the panel is excluded by the caller)."""
    i = img.astype(int)
    return (i.min(axis=2) > 170) & (i.max(axis=2) - i.min(axis=2) < 30)


TEXT_COLUMN = 44  # px, where the Displays tree's text starts (left of it: the display icons, some red)


def status_text(img, panel):
    """The text of the Displays panel (left of the render panel, right of the icons)."""
    return img[:, TEXT_COLUMN: panel[0]]


def red_mask(img):
    i = img.astype(int)
    return (i[..., 0] > 150) & (i[..., 1] < 90) & (i[..., 2] < 90)


def orange_mask(img):
    """rviz' warning colour (192, 128, 0) of display names and "Status: Warn"."""
    i = img.astype(int)
    return (i[..., 0] > 150) & (i[..., 1] > 80) & (i[..., 1] < 170) & (i[..., 2] < 80)


def magenta_mask(img):
    i = img.astype(int)
    return (i[..., 0] > 120) & (i[..., 2] > 120) & (i[..., 1] < 0.5 * np.minimum(i[..., 0], i[..., 2]))


class RvizScreenshotTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("rviz_screenshot_test")
        cls.model = load_robot(*robot_paths("irb120"))
        with open(CONFIG) as f:
            cls.config = yaml.safe_load(f)
        manager = cls.config["Visualization Manager"]
        cls.background = tuple(int(x) for x in manager["Global Options"]["Background Color"].split(";"))
        view = manager["Views"]["Current"]
        cls.focal = np.array([view["Focal Point"][k] for k in "XYZ"], dtype=float)
        d, yaw, pitch = float(view["Distance"]), float(view["Yaw"]), float(view["Pitch"])
        # rviz OrbitViewController: the eye on a sphere of radius Distance around the focal point
        cls.eye = cls.focal + d * np.array([np.cos(yaw) * np.cos(pitch), np.sin(yaw) * np.cos(pitch), np.sin(pitch)])
        cls.fov_y = float(view["Field of View"])
        cls.path = np.stack([np.full(20, 0.40), np.linspace(-0.30, 0.30, 20), np.full(20, 0.12)], axis=1)
        cls.joint_pub = rospy.Publisher("joint_states", JointState, queue_size=10)
        cls.marker_pub = rospy.Publisher("motion_planner/markers", MarkerArray, queue_size=1, latch=True)
        m = Marker(type=Marker.LINE_STRIP, action=Marker.ADD, ns="planned", id=0)
        m.header.frame_id = "base_link"
        m.pose.orientation.w = 1.0
        m.scale.x = 0.02
        m.color.r, m.color.g, m.color.b, m.color.a = MAGENTA + (1.0,)
        m.points = [Point(*p) for p in cls.path]
        cls.marker_pub.publish(MarkerArray(markers=[m]))
        cls.running = True
        cls.thread = threading.Thread(target=cls._publish_joints, daemon=True)
        cls.thread.start()
        cls.out_dir = os.environ.get("ROS_HOME", tempfile.gettempdir())

    @classmethod
    def tearDownClass(cls):
        cls.running = False
        cls.thread.join(2.0)

    @classmethod
    def _publish_joints(cls):
        rate = rospy.Rate(50)
        while cls.running and not rospy.is_shutdown():
            msg = JointState(name=list(cls.model.joint_names), position=list(Q))
            msg.header.stamp = rospy.Time.now()
            cls.joint_pub.publish(msg)
            rate.sleep()

    def _run(self, config_path, name, wait_for_robot):
        """Screenshot of rviz showing ``config_path``. rviz 1.14 with Mesa's software renderer
        sometimes aborts in its own start-up (glibc "free(): invalid next size", seen under heavy
        load); such a crash of the viewer, killed by a signal before it drew anything, is retried
        once. Any other early exit fails the test."""
        for attempt in (1, 2):
            try:
                return self._run_once(config_path, name, wait_for_robot)
            except _RvizCrashed as crash:
                if attempt == 2:
                    self.fail(f"rviz crashed twice at start-up:\n{crash}")
                print(f"rviz crashed at start-up (attempt {attempt}), retrying once:\n{crash}")

    def _run_once(self, config_path, name, wait_for_robot):
        rviz = Rviz(config_path, os.path.join(self.out_dir, f"rviz_screenshot_{name}.log"))
        try:
            deadline = time.time() + STARTUP_TIMEOUT
            img, seen = None, None
            while time.time() < deadline:
                time.sleep(1.0)
                code = rviz.rviz.poll()
                if code is not None and code < 0 and seen is None:
                    raise _RvizCrashed(f"signal {-code}:\n{rviz.output()[-2000:]}")
                self.assertIsNone(code, f"rviz exited early:\n{rviz.output()[-2000:]}")
                img = rviz.screenshot()
                if render_panel(img, self.background) is None:
                    continue  # rviz has not drawn its 3D view yet
                if seen is None and (not wait_for_robot or self._robot_pixels(img)[0].sum() > 500):
                    seen = time.time()
                if seen is not None and time.time() - seen >= SETTLE:
                    break
            self.assertIsNotNone(seen, f"rviz showed no robot within {STARTUP_TIMEOUT} s:\n{rviz.output()[-2000:]}")
            img = rviz.screenshot()
            Image.fromarray(img).save(os.path.join(self.out_dir, f"rviz_screenshot_{name}.png"))
            return img, rviz.output()
        finally:
            rviz.stop()

    def _robot_pixels(self, img):
        panel = render_panel(img, self.background)
        self.assertIsNotNone(panel, "no render panel (background colour) on the screen")
        u0, v0, u1, v1 = panel
        mask = np.zeros(img.shape[:2], dtype=bool)
        mask[v0:v1, u0:u1] = bright_mask(img[v0:v1, u0:u1])
        return mask, (u0, v0, u1, v1)

    def _project(self, points, panel):
        u0, v0, u1, v1 = panel
        uv = pinhole_project(points, self.eye, self.focal, (0, 0, 1), self.fov_y, u1 - u0, v1 - v0)
        return uv + [u0, v0]

    def test_demo_config_draws_robot_and_planned_path_without_errors(self):
        img, log = self._run(CONFIG, "demo", wait_for_robot=True)
        robot, panel = self._robot_pixels(img)
        uv = self._project(robot_points(self.model, Q), panel)
        lo, hi = uv.min(axis=0), uv.max(axis=0)
        rows, cols = np.nonzero(robot)
        got_lo, got_hi = np.array([cols.min(), rows.min()]), np.array([cols.max() + 1, rows.max() + 1])
        self.assertGreater(robot.sum(), 1500, "too few robot pixels")
        self.assertTrue(np.all(got_lo >= lo - MARGIN) and np.all(got_hi <= hi + MARGIN),
                        f"robot pixels {got_lo}-{got_hi} outside the projected robot {lo}-{hi}")
        self.assertTrue(np.all(got_hi - got_lo >= 0.6 * (hi - lo)),
                        f"robot pixels {got_lo}-{got_hi} cover little of the projected robot {lo}-{hi}")
        mp = self._project(self.path[2:-2], panel).astype(int)
        self.assertGreater(magenta_mask(img)[mp[:, 1], mp[:, 0]].mean(), 0.6, "planned path not drawn")
        self.assertEqual(int(red_mask(status_text(img, panel)).sum()), 0, "red (error) status in the Displays panel")
        self.assertEqual(int(orange_mask(status_text(img, panel)).sum()), 0, "orange (warning) status in Displays")
        errors = [line for line in log.splitlines() if re.search(r"\[ ?(ERROR|FATAL)\]", line)]
        self.assertEqual(errors, [], "rviz logged errors")

    def test_negative_control_broken_robot_model_shows_error_and_no_robot(self):
        with open(CONFIG) as f:
            text = f.read()
        broken = text.replace("Robot Description: robot_description", "Robot Description: no_such_robot_description")
        self.assertNotEqual(broken, text)
        path = os.path.join(tempfile.mkdtemp(prefix="viz_rviz_"), "broken.rviz")
        with open(path, "w") as f:
            f.write(broken)
        img, _ = self._run(path, "broken", wait_for_robot=False)
        robot, panel = self._robot_pixels(img)
        self.assertLess(robot.sum(), 50, "robot drawn although its description is missing")
        self.assertGreater(int(red_mask(status_text(img, panel)).sum()), 100, "no red error status shown")


if __name__ == "__main__":
    rostest.rosrun("industrial_motion", "rviz_screenshot", RvizScreenshotTest)
