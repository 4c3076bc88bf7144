"""The import graph: one-way layers, no cycles (lazy imports inside functions count too)."""

import ast
from pathlib import Path

from conftest import ROOT

# the physics core: it knows nothing of the environment, the drivers or the agents
PHYSICS = {
    "flutter_env.params",
    "flutter_env.state",
    "flutter_env.arrays",
    "flutter_env.aero.kernels",
    "flutter_env.aero.uvlm",
    "flutter_env.structure",
    "flutter_env.integrator",
    "flutter_env.coupled",
    "flutter_env.simulation",
    "flutter_env.analysis",
    "flutter_env.theodorsen",
    "flutter_env.stability",
    "flutter_env.onset_results",
    "flutter_env.onset_figures",
    "flutter_env.validation",
    "flutter_env.progress",
    "flutter_env.registration",
    "flutter_env.clusters",
    "flutter_env.batch",  # compiled, like the modules above: numba's cache key leaves out envs/ (numba_cache.py)
}
ABOVE_PHYSICS = ("flutter_env.envs", "flutter_env.plots", "flutter_env.onset", "flutter_env.cli", "agents")


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path, modules: set[str]) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names = []
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{alias.name}" for alias in node.names]
        found |= {name for name in names if name in modules}
    return found


def graph() -> dict[str, set[str]]:
    files = [p for folder in ("flutter_env", "agents") for p in (ROOT / folder).rglob("*.py")]
    modules = {module_name(p) for p in files}
    edges = {module_name(p): imports_of(p, modules) for p in files}
    # a package's __init__ is imported with any of its modules, but does not import them back
    return {name: {t for t in targets if t != name} for name, targets in edges.items()}


def test_physics_imports_nothing_above_it():
    edges = graph()
    for module in PHYSICS:
        above = {t for t in edges[module] if any(t == x or t.startswith(f"{x}.") for x in ABOVE_PHYSICS)}
        assert not above, f"{module} imports {sorted(above)}"


def test_the_import_graph_has_no_cycle():
    edges = graph()
    # package __init__ modules re-export their children: leave them out of the cycle search
    edges = {m: {t for t in ts if not (ROOT / t.replace(".", "/") / "__init__.py").exists()} for m, ts in edges.items()}
    state: dict[str, int] = {}

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for target in sorted(edges.get(node, ())):
            if state.get(target) == 1:
                raise AssertionError("import cycle: " + " -> ".join([*path, node, target]))
            if target not in state:
                visit(target, [*path, node])
        state[node] = 2

    for module in sorted(edges):
        if module not in state:
            visit(module, [])


def test_the_physics_and_the_env_run_without_the_rl_stack(tmp_path):
    """The core install (no extras) has no torch, SB3, python-control, rliable or matplotlib: the
    physics and the env must import and step without them."""
    import subprocess
    import sys
    import textwrap

    script = textwrap.dedent(
        """
        import sys
        for name in ("torch", "stable_baselines3", "control", "rliable", "matplotlib", "safetensors"):
            sys.modules[name] = None  # an import of any of them fails as if it were not installed
        import gymnasium as gym

        import flutter_env
        from flutter_env import Flow, Simulation

        Simulation(flow=Flow(reduced_speed=1.9, height=0.5)).run(20)
        env = gym.make("PlateFlutterGroundRealistic-v0", start="disturbance")
        env.reset(seed=0)
        env.step(env.action_space.sample())
        vector = gym.make_vec("PlateFlutterGround-v0", num_envs=2, start="disturbance")
        vector.reset(seed=0)
        vector.step(vector.action_space.sample())
        print("ok")
        """
    )
    done = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr[-2000:]


def test_no_module_reaches_into_another_objects_private_names():
    """Modules talk through public names: an attribute ``x._name`` is read only on ``self`` or
    ``cls`` (or on the standard library's and NumPy's own modules)."""
    allowed_bases = {"self", "cls", "sys", "os", "np", "numpy"}
    named_tuple = {"_fields", "_replace", "_asdict", "_make", "_field_defaults"}
    found = []
    for folder in ("flutter_env", "agents"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                if not (isinstance(node, ast.Attribute) and node.attr.startswith("_")):
                    continue
                if node.attr.startswith("__") or node.attr in named_tuple:
                    continue
                if isinstance(node.value, ast.Name) and node.value.id in allowed_bases:
                    continue
                found.append(f"{path.relative_to(ROOT)}:{node.lineno}: {ast.unparse(node)}")
    assert not found, "\n".join(found)
