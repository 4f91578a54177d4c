"""The package's layout holds: no import cycle between its modules (counting the imports inside
functions, which only hide a cycle until the first call), and every module imports alone."""

import ast
import subprocess
import sys

from conftest import ROOT


def _modules() -> dict[str, object]:
    out = {}
    for f in (ROOT / "oovpipe").rglob("*.py"):
        name = ".".join(f.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        out[name] = f
    return out


def _imports(path, modules) -> set[str]:
    """The oovpipe modules a file imports anywhere in it (top level or inside a function)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("oovpipe"):
            out.add(node.module)
            out.update(f"{node.module}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("oovpipe"))
    return {m for m in out if m in modules}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Each strongly connected set of more than one module (Tarjan's algorithm)."""
    index, low, stack, on, found, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return found


def test_no_import_cycles():
    modules = _modules()
    # a package's __init__ re-exporting its submodules is not a cycle with them: drop package -> child edges
    graph = {m: {d for d in _imports(f, modules) if d != m and not d.startswith(m + ".")} for m, f in modules.items()}
    assert _cycles(graph) == []
    planted = {**graph, "oovpipe.pose.solvers": graph["oovpipe.pose.solvers"] | {"oovpipe.pose.pnp"}}
    assert _cycles(planted), "the check finds a cycle when one is there"


def test_every_module_imports_alone():
    """Each module in a fresh interpreter state of its own (oovpipe.* cleared before each), so an
    import that works only after another module was loaded fails here; and no run-time module
    imports torch (only nn/ and the torch heatmapper may)."""
    names = sorted(n for n in _modules() if not n.startswith("oovpipe.nn")
                   and n not in ("oovpipe.heatmaps.torch", "oovpipe.__main__"))   # torch's, and the console entry
    code = ("import importlib, sys\n"
            f"for name in {names!r}:\n"
            "    for k in [k for k in sys.modules if k == 'oovpipe' or k.startswith('oovpipe.')]:\n"
            "        del sys.modules[k]\n"
            "    importlib.import_module(name)\n"
            "assert 'torch' not in sys.modules, 'a run-time module imported torch'\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]


def _floor_crossings(graph: dict[str, set[str]], lower: str, upper: str) -> list[str]:
    """Each import from a module under ``lower`` (a package, e.g. ``oovpipe.io``) into ``upper``."""
    return sorted(f"{m} -> {d}" for m, deps in graph.items() if m.startswith(lower + ".")
                  for d in deps if d == upper or d.startswith(upper + "."))


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {m: _imports(f, modules) for m, f in modules.items()}


def test_the_sinks_do_not_import_the_pose_stages():
    """io/ (sources and sinks: Rerun, MCAP) reads the estimate types from oovpipe.estimate, below both."""
    graph = _graph()
    assert _floor_crossings(graph, "oovpipe.io", "oovpipe.pose") == []
    planted = {**graph, "oovpipe.io.rerun_log": graph["oovpipe.io.rerun_log"] | {"oovpipe.pose.base"}}
    assert _floor_crossings(planted, "oovpipe.io", "oovpipe.pose") == ["oovpipe.io.rerun_log -> oovpipe.pose.base"]


def test_the_pose_stages_do_not_import_synthesis():
    """pose/ renders with oovpipe.raster (the z-buffer that synth/ and the texture baker share), not synth/."""
    graph = _graph()
    assert _floor_crossings(graph, "oovpipe.pose", "oovpipe.synth") == []
    assert _floor_crossings(graph, "oovpipe.objects", "oovpipe.synth") == []
    planted = {**graph, "oovpipe.pose.edges": graph["oovpipe.pose.edges"] | {"oovpipe.synth.render"}}
    assert _floor_crossings(planted, "oovpipe.pose", "oovpipe.synth") == ["oovpipe.pose.edges -> oovpipe.synth.render"]
