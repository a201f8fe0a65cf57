"""The ``move`` command-line tool: plan one motion (or a YAML program, as one blended motion sequence) with
the motion_planner, execute it on the trajectory server, print the result and the measured path error.

Usage errors are one line on stderr and exit status 2, before anything connects to ROS: the module
imports only the standard library at the top; rospy, the messages and the kinematics are imported
when they are needed (the kinematics only after the plan was sent). Exit status: 0 every motion
SUCCESSFUL, 1 a plan or an execution failed (or the stack is not running), 2 a wrong invocation
(including a request the planner rejects as malformed: INVALID_GOAL_CONSTRAINTS, FRAME_TRANSFORM_FAILURE).
"""
import argparse
import math
import sys



EXAMPLES = {
    "lin": """examples:
  move lin 0 0.1 -0.05 --relative --speed 0.2     10 cm along +y, 5 cm down, at 0.2 m/s
  move lin 0.35 0.1 0.5 --rpy 3.1416 0 0           to a base-frame pose, tool pointing down""",
    "circ": """examples:
  move circ 0 -0.1 0 --relative --interim 0.05 -0.05 0   arc through an interim point
  move circ 0.3 0.2 0.5 --center 0.3 0.1 0.5 --speed 0.1 arc about a centre point""",
    "ptp": """examples:
  move ptp --joints 0 0 0 0 0.5 0                  joint goal, rad, planning-group order
  move ptp 0.4 0 0.6 --rpy 3.1416 0 0 --planner RRTstar   pose goal, OMPL planner of your choice""",
    "program": """A program is a YAML mapping: an optional `start` (joint values, rad) and a list of `items`, each
a PTP, LIN or CIRC with its goal and options (SI units: m, rad, m/s; poses in the base frame):

  start: [0.0, 0.0, 0.0, 0.0, 0.5, 0.0]
  items:
    - {type: LIN, offset: [0.0, 0.15, 0.0], speed: 0.25, blend_radius: 0.02}
    - {type: CIRC, offset: [0.0, -0.15, 0.0], interim_offset: [-0.04, -0.075, 0.0], blend_radius: 0.02}
    - {type: PTP, joints: [0.0, 0.0, 0.0, 0.0, 0.5, 0.0], velocity_scaling: 0.5}

Goals: joints, position (+ rpy) or offset (from the previous goal); a CIRC takes interim, centre,
interim_offset or centre_offset. The whole program is planned as one motion sequence
(motion_planner/plan_sequence) and executed as one trajectory: inside the sphere of blend_radius (m)
around a goal the TCP flows into the next item without stopping; blend_radius 0 (the default, and
always on the last item) stops there. Without `start` the program starts where the robot is; with
it, a PTP to the start runs first when the robot is elsewhere.

example:
  move program config/programs/rectangle_circ.yaml
  move program config/programs/square.yaml --plan-only""",
}


class OneLineParser(argparse.ArgumentParser):
    """argparse with one-line usage errors (exit status 2)."""

    def error(self, message):
        sys.stderr.write(f"{self.prog}: error: {message} (see {self.prog} --help)\n")
        sys.exit(2)


class UsageError(Exception):
    """A wrong invocation found after parsing (one line, exit status 2)."""


class RaisingParser(OneLineParser):
    """argparse whose errors raise UsageError (a program's motions are reported with their index)."""

    def error(self, message):
        raise UsageError(message)


def _common(p, cartesian):
    if cartesian:
        for axis in "xyz":
            p.add_argument(axis, type=float, help=f"goal TCP {axis}, m (base frame, or an offset with --relative)")
        p.add_argument("--speed", type=float, default=0.0, help="TCP speed, m/s (0 = planner default)")
    p.add_argument("--rpy", nargs=3, type=float, metavar=("R", "P", "Y"),
                   help="goal orientation, rad (URDF rpy); without it the current orientation is kept")
    p.add_argument("--relative", action="store_true", help="positions are offsets from the current TCP position")
    p.add_argument("--frame", default="", help="frame of the positions: base frame (default) or a robot link")
    p.add_argument("--velocity-scaling", type=float, default=0.0, metavar="S",
                   help="fraction (0, 1] of the joint velocity limits (0 = 1)")
    p.add_argument("--acceleration-scaling", type=float, default=0.0, metavar="S",
                   help="fraction (0, 1] of the joint acceleration limits (0 = 1)")
    p.add_argument("--plan-only", action="store_true", help="plan and print the answer, do not move")
    p.add_argument("--timeout", type=float, default=60.0, help="s to wait for the execution result")


def parser(cls=OneLineParser):
    """The argparse parser of ``move`` (one subcommand per motion type, plus ``program``)."""
    top = cls(prog="move", description="Plan a PTP / LIN / CIRC motion with the motion_planner, execute "
                        "it and print the result code, the durations and the measured TCP path error. Exit status "
                        "0 success, 1 planning or execution failed, 2 wrong invocation.",
                        epilog="examples:\n" + "\n".join(EXAMPLES[k].split("\n", 1)[1] for k in ("lin", "circ", "ptp"))
                        + "\n  move program config/programs/square.yaml       a YAML program: one blended sequence"
                        "\n\nmove <motion> --help shows the options and examples of one motion.",
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = top.add_subparsers(dest="motion", metavar="{ptp,lin,circ,program}", required=True, parser_class=cls,
                             help="the motion type (or a program of motions)")
    fmt = argparse.RawDescriptionHelpFormatter
    lin = sub.add_parser("lin", help="straight TCP line (paper Eq. 1-3)", epilog=EXAMPLES["lin"], formatter_class=fmt,
                         description="LIN: the TCP moves on a straight line to the goal at the commanded speed.")
    _common(lin, True)
    circ = sub.add_parser("circ", help="TCP arc (paper Eq. 4-7)", epilog=EXAMPLES["circ"], formatter_class=fmt,
                          description="CIRC: the TCP moves on an arc through an interim point or about a centre.")
    _common(circ, True)
    aux = circ.add_mutually_exclusive_group(required=True)
    aux.add_argument("--interim", nargs=3, type=float, metavar=("AX", "AY", "AZ"),
                     help="a point the arc passes through, m (offsets with --relative)")
    aux.add_argument("--center", nargs=3, type=float, metavar=("CX", "CY", "CZ"),
                     help="the arc's centre, m (offsets with --relative)")
    ptp = sub.add_parser("ptp", help="joint-space motion planned by OMPL around obstacles", epilog=EXAMPLES["ptp"],
                         formatter_class=fmt, description="PTP: a collision-free joint-space motion to joint values "
                         "or to a TCP pose.")
    ptp.add_argument("xyz", nargs="*", type=float, metavar="X Y Z",
                     help="goal TCP position, m (base frame, or offsets with --relative); or use --joints")
    ptp.add_argument("--joints", nargs="+", type=float, metavar="Q", help="joint goal, rad, planning-group order")
    ptp.add_argument("--planner", default="", help="OMPL planner (default RRTConnect)")
    ptp.add_argument("--planning-time", type=float, default=0.0, help="s, OMPL time limit (0 = planner default)")
    _common(ptp, False)
    program = sub.add_parser("program", help="run a YAML program as one blended motion sequence",
                             epilog=EXAMPLES["program"], formatter_class=fmt,
                             description="Plan the items of a YAML program as one motion sequence (blend radii "
                             "honoured) and execute it.")
    program.add_argument("file", help="YAML program (start, items)")
    program.add_argument("--plan-only", action="store_true", help="plan and print the answer, do not move")
    program.add_argument("--timeout", type=float, default=120.0, help="s to wait for the execution result")
    return top


def _check(args):
    if args.motion in ("lin", "circ"):
        args.xyz = [args.x, args.y, args.z]
    if args.motion == "ptp":
        if args.joints is not None and args.xyz:
            raise UsageError("ptp takes either --joints or X Y Z, not both")
        if args.joints is None and len(args.xyz) != 3:
            raise UsageError(f"ptp needs --joints Q1 .. Qn or the goal position X Y Z (got {len(args.xyz)} numbers)")
        if args.joints is not None and (args.rpy is not None or args.relative):
            raise UsageError("--rpy and --relative are for a pose goal, not --joints")
    named = {"X Y Z": getattr(args, "xyz", None), "--joints": getattr(args, "joints", None),
             "--rpy": getattr(args, "rpy", None), "--interim": getattr(args, "interim", None),
             "--center": getattr(args, "center", None), "--speed": [getattr(args, "speed", 0.0)],
             "--velocity-scaling": [args.velocity_scaling], "--acceleration-scaling": [args.acceleration_scaling]}
    for name, values in named.items():
        if values and not all(map(math.isfinite, values)):
            shown = " ".join(f"{v:g}" for v in values)
            raise UsageError(f"{name} {shown}: every number must be finite")
    for name in ("velocity_scaling", "acceleration_scaling"):
        if not 0.0 <= getattr(args, name) <= 1.0:
            raise UsageError(f"--{name.replace('_', '-')} {getattr(args, name)} must be in (0, 1] (0 = 1)")
    if getattr(args, "speed", 0.0) < 0:
        raise UsageError(f"--speed {args.speed} must be >= 0 m/s")
    return args


def parse(argv):
    """Parsed and checked arguments of one motion (raises SystemExit 2 with one line on a usage error)."""
    p = parser()
    args = p.parse_args(argv)
    if args.motion != "program":
        try:
            _check(args)
        except UsageError as exc:
            sys.stderr.write(f"move {args.motion}: error: {exc} (see move {args.motion} --help)\n")
            sys.exit(2)
    return args


def program_file(path):
    """The parsed YAML program at ``path``, its shape checked (planning/program_format.py) with the standard
    library and PyYAML only; raises UsageError naming the file and ``items[k].field``."""
    import yaml

    from industrial_motion.planning.program_format import ProgramError, check_program_shape

    try:
        with open(path) as f:
            program = yaml.safe_load(f)
    except (OSError, yaml.YAMLError) as exc:
        raise UsageError(f"program {path}: {exc}".replace("\n", " ")) from None
    try:
        check_program_shape(program)
    except ProgramError as exc:
        raise UsageError(f"program {path}: {exc}") from None
    return program


def main(argv):
    """Entry point of scripts/move; returns the exit status."""
    args = parse(argv)
    program = None
    if args.motion == "program":
        try:
            program = program_file(args.file)
        except UsageError as exc:
            sys.stderr.write(f"move: error: {exc}\n")
            return 2
    from industrial_motion.ros.move_run import MoveRunner  # rospy and the messages: only now

    runner = MoveRunner()
    if not runner.connect():
        return 1
    if program is None:
        return runner.run(args)
    def to_start(start):
        """`move ptp --joints <start>` parsed as the user would type it (start already checked)."""
        return parse(["ptp", "--joints", *(repr(float(v)) for v in start), "--timeout", str(args.timeout)])
    return runner.run_program(program, args, to_start)
