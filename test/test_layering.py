"""Layering contract (README "Layout"): core -> msg_adapters -> nodes, never backwards, no cycles.

* The numeric core (``tether_planner`` except ``tether_planner.nodes``) never imports ROS
  or ``msg_adapters``.
* ``msg_adapters`` never imports ``tether_planner.nodes``.
* No import cycles among the modules of ``tether_planner/`` (and ``msg_adapters/``).

The first two are checked by importing, the third by reading the imports (``ast``).

Every module under ``tether_planner/`` -- except the ROS-facing
``tether_planner.nodes`` subpackage (nodes and the demo) -- is imported
in a fresh interpreter in which rclpy, the ROS message packages and the rosidl
runtime are blocked by a ``sys.meta_path`` finder.  Any attempt to import one of
them (even inside ``try/except ImportError``) fails the test.  ``msg_adapters``
is the place for ROS message conversions and is not checked here.

Modules are discovered with ``pkgutil`` (see ``_CHECKER``), so new core modules
are covered without editing this file.  The second group of tests runs the same
checker against fake packages in a temporary directory to show that it really
catches ROS imports and skips the excluded modules.
"""

import ast
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent

CORE_PACKAGE = "tether_planner"
#: Modules (and everything below them) allowed to import ROS.
EXCLUDED = ("tether_planner.nodes",)

#: Top-level module names that count as ROS.  Names ending in '*' are prefixes.
BLOCKED = (
    "rclpy",
    "std_msgs",
    "std_srvs",
    "sensor_msgs",
    "trajectory_msgs",
    "nav_msgs",
    "geometry_msgs",
    "diagnostic_msgs",
    "builtin_interfaces",
    "rosidl_*",
    "rcl_*",
    "rmw*",
    "rpyutils",
    "rosgraph_msgs",
    "action_msgs",
    "unique_identifier_msgs",
    "service_msgs",
    "type_description_interfaces",
    "lifecycle_msgs",
    "ament_index_python",
    "launch",
    "launch_ros",
    "msg_adapters",
)

# Runs in a fresh interpreter: argv[1] is a JSON config
# {"package": ..., "path": ..., "excluded": [...], "blocked": [...]}.
# Prints one JSON line: {"modules": [...], "attempts": {...}, "errors": {...},
# "leaked": [...]}.
_CHECKER = textwrap.dedent(r'''
    import importlib
    import importlib.abc
    import json
    import os
    import pkgutil
    import sys
    import traceback

    cfg = json.loads(sys.argv[1])
    blocked = cfg['blocked']
    excluded = cfg['excluded']


    def is_blocked(name):
        top = name.partition('.')[0]
        for pattern in blocked:
            if '.' in pattern:  # a dotted name blocks that module and everything below it
                if name == pattern or name.startswith(pattern + '.'):
                    return True
            elif pattern.endswith('*'):
                if top.startswith(pattern[:-1]):
                    return True
            elif top == pattern:
                return True
        return False


    def is_excluded(name):
        return any(name == e or name.startswith(e + '.') for e in excluded)


    current = [None]
    attempts = {}


    class RosBlocker(importlib.abc.MetaPathFinder):
        def find_spec(self, fullname, path=None, target=None):
            if is_blocked(fullname):
                attempts.setdefault(current[0] or '<discovery>', []).append(
                    fullname)
                raise ImportError(
                    f'{fullname} is blocked by the layering rules',
                    name=fullname)
            return None


    preloaded = {m for m in sys.modules if is_blocked(m)}
    sys.meta_path.insert(0, RosBlocker())
    sys.path.insert(0, cfg['path'])


    def discover(package, pkgdir):
        """pkgutil.walk_packages without its side effect.

        walk_packages imports every subpackage to recurse into it, which would
        execute tether_planner/nodes/__init__.py; this recursion uses the same
        pkgutil.iter_modules primitive on directories and imports nothing.
        """
        found = [package]
        for info in pkgutil.iter_modules([pkgdir], package + '.'):
            if is_excluded(info.name):
                continue
            if info.ispkg:
                sub = os.path.join(pkgdir, info.name.rpartition('.')[2])
                found.extend(discover(info.name, sub))
            else:
                found.append(info.name)
        return found


    pkgdir = os.path.join(cfg['path'], cfg['package'])
    modules = []
    if os.path.isfile(os.path.join(pkgdir, '__init__.py')):
        modules = discover(cfg['package'], pkgdir)

    errors = {}
    for name in modules:
        current[0] = name
        try:
            importlib.import_module(name)
        except BaseException:
            errors[name] = traceback.format_exc(limit=-3)
    current[0] = None

    leaked = sorted(m for m in sys.modules
                    if is_blocked(m) and m not in preloaded)
    excluded_loaded = sorted(m for m in sys.modules if is_excluded(m))
    print(json.dumps({'modules': modules, 'attempts': attempts,
                      'errors': errors, 'leaked': leaked,
                      'excluded_loaded': excluded_loaded}))
''')


def run_checker(package, path, tmp_path, excluded=EXCLUDED, blocked=BLOCKED):
    """Import every module of ``package`` (found under ``path``) with ROS blocked.

    Returns the checker's JSON report (dict).
    """
    script = tmp_path / "layering_checker.py"
    script.write_text(_CHECKER)
    cfg = {
        "package": package,
        "path": str(path),
        "excluded": list(excluded),
        "blocked": list(blocked),
    }
    env = dict(os.environ)
    # Import the source tree under test, not whatever is installed.
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(path), env.get("PYTHONPATH", "")) if p)
    proc = subprocess.run(
        [sys.executable, str(script), json.dumps(cfg)],
        cwd=str(tmp_path),
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, (
        f"checker crashed (rc={proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    )
    return json.loads(proc.stdout.strip().splitlines()[-1])


def format_failures(report):
    lines = []
    for module, names in sorted(report["attempts"].items()):
        lines.append(f"{module} tried to import ROS: {', '.join(names)}")
    for module, tb in sorted(report["errors"].items()):
        if module not in report["attempts"]:
            lines.append(f"{module} failed to import:\n{tb}")
    if report["leaked"]:
        lines.append(f"ROS modules loaded: {report['leaked']}")
    if report["excluded_loaded"]:
        lines.append(
            f"excluded ROS-facing modules were imported by core modules: "
            f"{report['excluded_loaded']}"
        )
    return "\n".join(lines)


def test_core_modules_do_not_import_ros(tmp_path):
    report = run_checker(CORE_PACKAGE, REPO_ROOT, tmp_path)
    assert report["modules"], (
        f"no modules found under {REPO_ROOT / CORE_PACKAGE} (is tether_planner/__init__.py there?)"
    )
    assert CORE_PACKAGE in report["modules"]
    assert not any(m == e or m.startswith(e + ".") for m in report["modules"] for e in EXCLUDED)
    failures = format_failures(report)
    assert not failures, failures


# --- the checker itself, on fake packages ------------------------------------


def _make_package(root, files):
    for rel, text in files.items():
        target = root / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(textwrap.dedent(text))


def test_checker_flags_ros_imports_and_skips_excluded(tmp_path):
    src = tmp_path / "src"
    _make_package(
        src,
        {
            "fakepkg/__init__.py": "",
            "fakepkg/core.py": "import math\nimport numpy\n",
            "fakepkg/sub/__init__.py": "from . import deep\n",
            "fakepkg/sub/deep.py": "VALUE = 1\n",
            "fakepkg/bad.py": "import rclpy\n",
            "fakepkg/msgs.py": "from trajectory_msgs.msg import JointTrajectory\n",
            "fakepkg/idl.py": "import rosidl_runtime_py\n",
            "fakepkg/sneaky.py": """
            try:
                import std_msgs.msg
            except ImportError:
                std_msgs = None
        """,
            "fakepkg/lazy.py": """
            def later():
                import rclpy  # not executed at import: allowed
        """,
            "fakepkg/broken.py": 'raise RuntimeError("boom")\n',
            "fakepkg/nodes/__init__.py": "import rclpy\n",
            "fakepkg/nodes/node.py": "import rclpy\n",
            "fakepkg/demo.py": "import rclpy\n",
        },
    )
    report = run_checker("fakepkg", src, tmp_path, excluded=("fakepkg.nodes", "fakepkg.demo"))

    assert sorted(report["modules"]) == sorted(
        [
            "fakepkg",
            "fakepkg.core",
            "fakepkg.sub",
            "fakepkg.sub.deep",
            "fakepkg.bad",
            "fakepkg.msgs",
            "fakepkg.idl",
            "fakepkg.sneaky",
            "fakepkg.lazy",
            "fakepkg.broken",
        ]
    )
    assert report["attempts"] == {
        "fakepkg.bad": ["rclpy"],
        "fakepkg.msgs": ["trajectory_msgs"],
        "fakepkg.idl": ["rosidl_runtime_py"],
        "fakepkg.sneaky": ["std_msgs"],
    }
    assert sorted(report["errors"]) == [
        "fakepkg.bad",
        "fakepkg.broken",
        "fakepkg.idl",
        "fakepkg.msgs",
    ]
    assert "boom" in report["errors"]["fakepkg.broken"]
    assert report["leaked"] == []
    assert report["excluded_loaded"] == []
    assert format_failures(report)


def test_checker_passes_clean_package_and_catches_excluded_import(tmp_path):
    src = tmp_path / "src"
    _make_package(
        src,
        {
            "cleanpkg/__init__.py": "",
            "cleanpkg/math_core.py": "import numpy\nimport scipy.special\n",
            "cleanpkg/nodes/__init__.py": "import rclpy\n",
        },
    )
    report = run_checker("cleanpkg", src, tmp_path, excluded=("cleanpkg.nodes",))
    assert sorted(report["modules"]) == ["cleanpkg", "cleanpkg.math_core"]
    assert format_failures(report) == ""

    # A core module reaching into the ROS-facing layer is caught too.
    (src / "cleanpkg/uses_nodes.py").write_text("import cleanpkg.nodes\n")
    report = run_checker("cleanpkg", src, tmp_path, excluded=("cleanpkg.nodes",))
    assert report["attempts"] == {"cleanpkg.uses_nodes": ["rclpy"]}


def test_checker_reports_missing_package(tmp_path):
    report = run_checker("nosuchpkg", tmp_path, tmp_path)
    assert report["modules"] == []


# --- msg_adapters never imports the nodes --------------------------------------

#: What msg_adapters must not import: the ROS-facing layer above it.
ABOVE_MSG_ADAPTERS = ("tether_planner.nodes",)


def test_msg_adapters_do_not_import_nodes(tmp_path):
    report = run_checker(
        "msg_adapters", REPO_ROOT, tmp_path, excluded=(), blocked=ABOVE_MSG_ADAPTERS
    )
    assert "msg_adapters.plan_response" in report["modules"]
    failures = format_failures(report)
    assert not failures, failures


def test_checker_blocks_dotted_names(tmp_path):
    src = tmp_path / "src"
    _make_package(
        src,
        {
            "outer/__init__.py": "",
            "outer/nodes/__init__.py": "",
            "outer/nodes/node.py": "X = 1\n",
            "adapters/__init__.py": "",
            "adapters/ok.py": "import outer\n",
            "adapters/bad.py": "from outer.nodes import node\n",
        },
    )
    report = run_checker("adapters", src, tmp_path, excluded=(), blocked=("outer.nodes",))
    assert report["attempts"] == {"adapters.bad": ["outer.nodes"]}


# --- no import cycles ----------------------------------------------------------


def module_imports(root, packages=("tether_planner", "msg_adapters")):
    """Module name -> the project modules it imports at module level.

    Imports inside functions are left out: they run on a call, after every module
    has loaded, which is what a deferred import is for. ``from pkg import name``
    counts as an import of ``pkg.name`` when that is a module, of ``pkg``
    otherwise.
    """
    files = {}
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            files[name] = path

    def resolve(base, level, module, is_package):
        if level:
            anchor = base.split(".") if is_package else base.split(".")[:-1]
            anchor = anchor[: len(anchor) - (level - 1)]
            return ".".join(anchor + ([module] if module else []))
        return module

    graph = {}
    for name, path in files.items():
        tree = ast.parse(path.read_text(), str(path))
        is_package = path.name == "__init__.py"
        edges = set()
        for node in _module_level(tree.body):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                target = resolve(name, node.level, node.module, is_package)
                targets = [
                    f"{target}.{a.name}" if f"{target}.{a.name}" in files else target
                    for a in node.names
                ]
            else:
                continue
            edges.update(t for t in targets if t in files and t != name)
        graph[name] = edges
    return graph


def _module_level(body):
    """The statements run at import: the body and the blocks of its if/try/with."""
    for node in body:
        yield node
        for field in ("body", "orelse", "finalbody", "handlers"):
            block = getattr(node, field, None)
            if isinstance(
                node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)
            ) or not isinstance(block, list):
                continue
            yield from _module_level(block)


def import_cycles(graph):
    """The strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on_stack, cycles = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return cycles


def test_no_import_cycles():
    graph = module_imports(REPO_ROOT)
    assert "tether_planner.optimize.planning" in graph
    assert "tether_planner.errors" in graph["tether_planner.problem"]
    assert import_cycles(graph) == []


def test_cycle_finder_on_a_fake_package(tmp_path):
    _make_package(
        tmp_path,
        {
            "cyc/__init__.py": "from . import a\n",
            "cyc/a.py": "from .b import VALUE\n",
            "cyc/b.py": "from cyc import c\nVALUE = 1\n",
            "cyc/c.py": "import cyc.a\n",
            "cyc/lazy.py": "def f():\n    from . import a\n",
            "cyc/sub/__init__.py": "",
            "cyc/sub/d.py": (
                "from .. import lazy\n"
                "try:\n    from ..sub import e\nexcept ImportError:\n    pass\n"
            ),
            "cyc/sub/e.py": "from . import d\n",
        },
    )
    graph = module_imports(tmp_path, packages=("cyc",))
    assert graph["cyc.lazy"] == set()
    assert graph["cyc.sub.d"] == {"cyc.lazy", "cyc.sub.e"}
    assert import_cycles(graph) == [["cyc.a", "cyc.b", "cyc.c"], ["cyc.sub.d", "cyc.sub.e"]]


def test_nodes_share_helpers_through_modules_not_through_each_other():
    """What both nodes use lives in tether_planner.nodes.parameters / rclpy_compat / spin."""
    graph = module_imports(REPO_ROOT)
    nodes = [m for m in graph if m.startswith("tether_planner.nodes.") and m.endswith("_node")]
    assert len(nodes) >= 2
    for node in nodes:
        assert not graph[node] & set(nodes), (node, sorted(graph[node] & set(nodes)))
