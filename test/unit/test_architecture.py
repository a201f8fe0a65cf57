"""The import graph of the core follows docs/architecture.md: no ROS outside ros/, arrows point down
the stages, no cycles.  Read from the source with ast (every import, also those inside functions)."""

import ast
import os

import pytest

PACKAGE_DIR = os.path.join(os.path.dirname(__file__), "..", "..", "src", "industrial_motion")

#: Folder (or top-level module) -> the folders it may import (docs/architecture.md, "may import").
MAY_IMPORT = {
    "": set(),  # the package's __init__
    "errors": set(),
    "process_memory": set(),
    "model": {"errors"},
    "timing": {"model", "errors"},
    "planning": {"timing", "model", "errors"},
    "execution": {"timing", "model", "errors"},
    "hardware": {"model", "errors"},
    "ethercat": {"hardware", "model", "errors"},
    "ethercat/virtual": {"errors"},
    "viz": {"planning", "timing", "execution", "hardware", "ethercat", "model", "errors"},
    "ros": {"viz", "planning", "timing", "execution", "hardware", "ethercat", "model", "errors", "msg", "srv"},
}
#: Top-level names of ROS 1 Python packages (clients, message packages, tools).
ROS_MODULES = {"rospy", "rosbag", "roslib", "rosgraph", "rostopic", "rosservice", "actionlib", "genpy", "tf",
               "tf2_ros", "tf2_msgs", "interactive_markers", "visualization_msgs", "diagnostic_msgs", "std_msgs",
               "sensor_msgs", "geometry_msgs", "trajectory_msgs", "control_msgs", "moveit_msgs", "actionlib_msgs"}


def _layer(module):
    """'industrial_motion.ethercat.virtual.bus' -> 'ethercat/virtual'; 'industrial_motion.errors' -> 'errors'."""
    parts = module.split(".")[1:]
    if parts[:2] == ["ethercat", "virtual"]:
        return "ethercat/virtual"
    return parts[0] if parts else ""


def _modules():
    """(dotted module name, [(imported module, line)]) of every module of the package."""
    out = []
    for folder, _, files in os.walk(PACKAGE_DIR):
        for name in sorted(files):
            if not name.endswith(".py"):
                continue
            path = os.path.join(folder, name)
            rel = os.path.relpath(path, os.path.dirname(PACKAGE_DIR))[:-3].replace(os.sep, ".")
            rel = rel[: -len(".__init__")] if rel.endswith(".__init__") else rel
            imports = []
            for node in ast.walk(ast.parse(open(path).read(), path)):
                if isinstance(node, ast.Import):
                    imports += [(alias.name, node.lineno) for alias in node.names]
                elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                    imports += [(node.module, node.lineno)]
                    imports += [(f"{node.module}.{alias.name}", node.lineno) for alias in node.names]
            out.append((rel, imports))
    return out


MODULES = _modules()
NAMES = {name for name, _ in MODULES}


def test_the_package_has_every_documented_stage():
    assert {_layer(name) for name, _ in MODULES} == set(MAY_IMPORT)


@pytest.mark.parametrize("name, imports", MODULES, ids=[name for name, _ in MODULES])
def test_a_module_imports_only_lower_stages_and_ros_only_in_ros(name, imports):
    layer = _layer(name)
    assert layer in MAY_IMPORT, f"{name}: folder {layer!r} is not in docs/architecture.md"
    for module, line in imports:
        top = module.split(".")[0]
        if layer != "ros":
            assert top not in ROS_MODULES, f"{name}:{line} imports {module}: ROS belongs in ros/"
        if top == "industrial_motion" and module in NAMES | {"industrial_motion.msg", "industrial_motion.srv"}:
            target = _layer(module)
            assert target == layer or target in MAY_IMPORT[layer], \
                f"{name}:{line} imports {module}: {layer}/ may import only {sorted(MAY_IMPORT[layer])}"


def test_the_kinematics_take_the_robot_model_as_an_argument_and_do_not_import_it():
    for name, imports in MODULES:
        if name.startswith("industrial_motion.model.kinematics"):
            assert not [m for m, _ in imports if m.startswith("industrial_motion.model.robot")], name


def test_the_module_import_graph_is_acyclic():
    graph = {name: {m for m, _ in imports if m in NAMES and m != name} for name, imports in MODULES}
    # a package's __init__ re-exporting its submodules is not an arrow back up: drop package -> child
    graph = {name: {m for m in targets if not m.startswith(name + ".")} for name, targets in graph.items()}
    state, path = {}, []

    def visit(node):
        state[node] = "open"
        path.append(node)
        for nxt in sorted(graph[node]):
            assert state.get(nxt) != "open", "import cycle: " + " -> ".join(path[path.index(nxt):] + [nxt])
            if nxt not in state:
                visit(nxt)
        path.pop()
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node)


#: Inside ethercat/: which of its modules each may import (docs/architecture.md, "The EtherCAT
#: master"). The cycle step is pure: no socket, thread, clock or pysoem.
ETHERCAT_MAY_IMPORT = {
    "faults": {"cia402"},
    "cycle": {"cia402", "config", "counts", "faults", "reply_age"},
    "reply_age": set(),
    "counts": set(),
    "bringup": {"cia402", "faults"},
    "supervisor": {"cia402", "cycle", "faults"},
    "pacing": set(),
    "master": {"bringup", "cia402", "config", "counts", "cycle", "faults", "pacing", "supervisor"},
}
CYCLE_FORBIDDEN = {"socket", "threading", "time", "pysoem", "queue", "multiprocessing"}


@pytest.mark.parametrize("module", sorted(ETHERCAT_MAY_IMPORT))
def test_the_master_s_modules_keep_their_seams(module):
    name = f"industrial_motion.ethercat.{module}"
    imports = dict(MODULES)[name]
    own = {m.split(".")[2] for m, _ in imports
           if m.startswith("industrial_motion.ethercat.") and m.count(".") == 2 and m in NAMES}
    assert own <= ETHERCAT_MAY_IMPORT[module], f"{name} imports {sorted(own - ETHERCAT_MAY_IMPORT[module])}"
    if module == "cycle":
        tops = {m.split(".")[0] for m, _ in imports}
        assert not tops & CYCLE_FORBIDDEN, f"the cycle step must stay pure: imports {sorted(tops & CYCLE_FORBIDDEN)}"



#: Longest module and function of the core (issue "the house": one module, one job; short functions).
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 60


def _sources():
    for folder, _, files in os.walk(PACKAGE_DIR):
        for name in sorted(files):
            if name.endswith(".py"):
                path = os.path.join(folder, name)
                yield os.path.relpath(path, PACKAGE_DIR), open(path).read()


def test_no_module_of_the_core_is_longer_than_600_lines():
    long = {rel: text.count("\n") for rel, text in _sources() if text.count("\n") > MAX_MODULE_LINES}
    assert not long, f"modules over {MAX_MODULE_LINES} lines (split them at a seam): {long}"


def test_no_function_of_the_core_is_longer_than_60_lines():
    long = []
    for rel, text in _sources():
        for node in ast.walk(ast.parse(text, rel)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    long.append(f"{rel}:{node.lineno} {node.name} ({lines} lines)")
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines: {long}"
