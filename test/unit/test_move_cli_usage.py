"""`move` usage errors: one line on stderr, nothing on stdout, exit status 2, without a ROS master
(ROS_MASTER_URI points at a port nothing listens on: a usage error never connects). --help shows
per-motion usage with examples and every option has help text."""
import os
import subprocess
import sys

import pytest

from industrial_motion.ros.move_cli import parser

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
MOVE = os.path.join(REPO, "scripts", "move")
#: s, one `move` process (Python start-up on a loaded machine).
RUN_TIMEOUT = 60.0


def move(*args, tmp_env=None):
    env = dict(os.environ, ROS_MASTER_URI="http://127.0.0.1:1")
    proc = subprocess.run([sys.executable, MOVE, *args], capture_output=True, text=True, timeout=RUN_TIMEOUT, env=env)
    return proc.returncode, proc.stdout, proc.stderr


@pytest.fixture
def program(tmp_path):
    def write(text):
        path = tmp_path / "program.yaml"
        path.write_text(text)
        return str(path)
    return write


@pytest.mark.parametrize("args, words", [
    ((), "the following arguments are required"),
    (("jog",), "invalid choice: 'jog'"),
    (("lin", "0.1", "0.2"), "required: z"),
    (("lin", "a", "0", "0"), "argument x: invalid float value: 'a'"),
    (("lin", "0", "0", "nan"), "X Y Z 0 0 nan: every number must be finite"),
    (("lin", "0", "0.1", "0", "--relative", "--speed", "nan"), "--speed nan: every number must be finite"),
    (("lin", "0", "0", "0", "--speed", "-1"), "--speed -1.0 must be >= 0"),
    (("lin", "0", "0", "0", "--velocity-scaling", "2"), "--velocity-scaling 2.0 must be in (0, 1]"),
    (("lin", "0", "0", "0", "--rpy", "0", "0"), "argument --rpy: expected 3 arguments"),
    (("circ", "0", "0", "0"), "one of the arguments --interim --center is required"),
    (("circ", "0", "0", "0", "--interim", "1", "0", "0", "--center", "0", "1", "0"), "not allowed with argument"),
    (("ptp",), "ptp needs --joints Q1 .. Qn or the goal position X Y Z (got 0 numbers)"),
    (("ptp", "0.1", "0.2"), "(got 2 numbers)"),
    (("ptp", "0.4", "0", "0.6", "--joints", "0", "0"), "either --joints or X Y Z, not both"),
    (("ptp", "--joints", "0", "0", "0", "0", "0", "0", "--relative"), "--rpy and --relative are for a pose goal"),
    (("lin", "0", "0", "0", "--fast"), "unrecognized arguments: --fast"),
    (("program", "/nonexistent/program.yaml"), "No such file or directory"),
])
def test_a_wrong_invocation_is_one_line_and_exit_status_2(args, words):
    code, out, err = move(*args)
    assert code == 2, (out, err)
    assert out == ""
    assert len(err.splitlines()) == 1, err
    assert words in err


@pytest.mark.parametrize("text, words", [
    ("- {type: lin, offset: [0, 0.1, 0]}\n", "a program is a mapping with a non-empty list 'items'"),
    ("items: []\n", "a program is a mapping with a non-empty list 'items' (and an optional 'start'), got items = []"),
    ("items:\n  - {type: PTP, joints: [0, 0, 0, 0, 0.5, 0]}\n  - {type: jog, offset: [0, 0, 0]}\n",
     "items[1].type = 'jog' must be PTP, LIN or CIRC"),
    ("items:\n  - {type: LIN}\n", "items[0] needs exactly one of joints, position or offset, got none"),
    ("items:\n  - {type: CIRC, offset: [0, 0, 0.1]}\n", "items[0] (CIRC) needs exactly one of interim"),
    ("items:\n  - {type: LIN, offset: [0, 0, 0.1], interim: [0, 0, 0]}\n", "items[0] (LIN) has interim"),
    ("items:\n  - {type: LIN, offset: [0, 0, 0.1], sped: 0.2}\n", "items[0] has unknown keys ['sped']"),
    ("items:\n  - {type: LIN, offset: [0, 0, 0.1], speed: fast}\n", "items[0].speed = 'fast' must be a finite"),
    ("items:\n  - {type: LIN, offset: [0, 0, 0.1], blend_radius: -0.01}\n", "items[0].blend_radius = -0.01 must be"),
    ("items:\n  - {type: LIN, offset: [0, 0, 0.1]}\nloop: true\n", "the program has unknown keys ['loop']"),
    ("- [1, 2\n", "program"),
])
def test_a_wrong_program_is_one_line_naming_the_item_and_exit_status_2(program, text, words):
    code, out, err = move("program", program(text))
    assert code == 2, (out, err)
    assert len(err.splitlines()) == 1, err
    assert words in err


@pytest.mark.parametrize("name", ["square.yaml", "rectangle_circ.yaml"])
def test_the_shipped_programs_have_the_shape_of_a_program(name):
    from industrial_motion.ros.move_cli import program_file

    program = program_file(os.path.join(REPO, "config", "programs", name))
    assert len(program["start"]) == 6 and program["items"]


def test_the_shipped_square_program_loads_as_a_sequence_with_its_blends():
    from industrial_motion.model.robot import load_robot_by_name
    from industrial_motion.planning.program import load_program

    items = load_program(os.path.join(REPO, "config", "programs", "square.yaml"), load_robot_by_name())
    assert [i.request.motion_type.name for i in items] == ["LIN", "LIN", "LIN", "CIRC"]
    assert [i.blend_radius for i in items] == [0.02, 0.02, 0.0, 0.0]


def test_without_a_master_a_valid_motion_says_so_in_one_line_and_exits_1():
    code, out, err = move("lin", "0", "0.1", "0", "--relative")
    assert code == 1, (out, err)
    assert out.splitlines() == ["move: no ROS master at http://127.0.0.1:1: start the stack first "
                                "(roslaunch industrial_motion bringup.launch)"]


@pytest.mark.parametrize("motion", ["", "lin", "circ", "ptp", "program"])
def test_help_shows_usage_with_examples(motion):
    code, out, _ = move(*([motion] if motion else []), "--help")
    assert code == 0
    assert out.startswith(f"usage: move {motion}".rstrip())
    assert "example" in out


def test_every_option_has_help_text():
    top = parser()
    subs = top._subparsers._group_actions[0].choices
    for name, p in [("move", top)] + [(f"move {k}", v) for k, v in subs.items()]:
        for action in p._actions:
            assert action.help, f"{name} {action.option_strings or action.dest} has no help text"


def test_each_blend_line_gives_the_distance_from_the_junction_and_the_speed_against_the_programmed():
    from types import SimpleNamespace

    from industrial_motion.ros.move_run import blend_lines, stopped_line

    res = SimpleNamespace(blend_max_distance=[0.01995, 0.0198, 0.005], blend_radius=[0.02, 0.02, 0.005],
                          blend_min_tcp_speed=[0.066, 0.25, 0.016], blend_programmed_tcp_speed=[0.2, float("nan"), 0.25])
    assert blend_lines(res) == [
        "blend 1: radius 20.0 mm, TCP at most 19.95 mm from the junction, slowest TCP speed 0.066 m/s "
        "(33% of the programmed 0.200 m/s)",
        "blend 2: radius 20.0 mm, TCP at most 19.80 mm from the junction, slowest TCP speed 0.250 m/s",   # next to a PTP
        "blend 3: radius 5.0 mm, TCP at most 5.00 mm from the junction, slowest TCP speed 0.016 m/s (6% of the "
        "programmed 0.250 m/s)"]
    stopped = SimpleNamespace(error_code=1, error_message="", trajectory_duration=2.0)
    assert stopped_line(SimpleNamespace(**{**vars(res), "trajectory_duration": 1.5}), stopped) == \
        "stopped at every junction: 2.000 s; blending saves 0.500 s (25%)"
    assert stopped_line(SimpleNamespace(**{**vars(res), "trajectory_duration": 2.1}), stopped) == (
        "stopped at every junction: 2.000 s, faster than blended by 0.100 s: blend 3 stays below 20% of the "
        "programmed speed (a larger radius keeps more speed; blend_radius 0 stops there instead)")
    scaled = SimpleNamespace(**{**vars(res), "trajectory_duration": 2.1, "warnings": [
        "items[0] (LIN) is timed with the velocity_scaling 0.1 of items[1] (LIN): items blended together are timed "
        "as one motion, with the smallest scaling among them (...)"]})
    assert stopped_line(scaled, stopped) == ("stopped at every junction: 2.000 s, faster than blended by 0.100 s: "
                                             "blended items run at the smallest scaling among them (the warning above)")
    failed = SimpleNamespace(error_code=-2, error_message="items[1] (LIN): ...", trajectory_duration=0.0)
    assert stopped_line(res, failed) == "stopped at every junction: not planned (INVALID_MOTION_PLAN: items[1] (LIN): ...)"
    assert stopped_line(res, None) is None
    older = SimpleNamespace(blend_max_distance=[0.01], blend_radius=[0.02], blend_min_tcp_speed=[0.1],
                            blend_programmed_tcp_speed=[])   # an answer without programmed speeds
    assert blend_lines(older) == ["blend 1: radius 20.0 mm, TCP at most 10.00 mm from the junction, slowest TCP "
                                  "speed 0.100 m/s"]
