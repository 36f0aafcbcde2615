"""Import graph of the safe_traj package: modules, upward imports, cycles.

    python tools/import_graph.py [--list] [--root PATH/TO/safe_traj]

Every ``import``/``from ... import`` of a ``safe_traj`` module is an edge, also
the ones inside functions (a lazy import is still a dependency).  An edge runs
"back up" when it goes from a lower layer to a higher one in LAYERS below (the
data flow sensors -> estimate -> occupancy -> constraints -> QP -> command,
with the closed loop, the analysis and the tools on top).  Cycles are the
strongly connected components of more than one module, plus module pairs that
import each other (counted once per pair).
"""
from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(sys.argv[sys.argv.index("--root") + 1]).resolve() if "--root" in sys.argv else Path(__file__).resolve().parents[1] / "safe_traj"

#: compiled extension modules of the package (no .py file; C++ that imports no Python module of
#: the package): nodes at the bottom layer, so ``from safe_traj import _core`` is an edge to
#: ``safe_traj._core``, not to the root package (which would close a false cycle through it)
EXTENSIONS = {"safe_traj._core"}

# Layer rank of a module, by longest matching prefix (higher = further up).
LAYERS = {
    "safe_traj._core": 0,
    "safe_traj.errors": 0, "safe_traj.atomic_file": 0, "safe_traj.validation": 0,
    "safe_traj.geometry": 1,
    # human: model/limits/state/recordings, then estimation, reachability, occupancy
    "safe_traj.human": 2.0, "safe_traj.human.fusion": 2.1, "safe_traj.human.reachability": 2.2,
    "safe_traj.human.occupancy": 2.3,
    # robot: model and IK, then constraints, then controllers
    "safe_traj.robot": 3.0, "safe_traj.robot.constraints": 3.1, "safe_traj.robot.controller": 3.2,
    # the closed loop: task path and configuration, motion, sensors, metrics, the loop's stages
    "safe_traj.sim": 4.4, "safe_traj.sim.path": 4.0, "safe_traj.sim.scenario": 4.0, "safe_traj.sim.records": 4.0,
    "safe_traj.sim.motion": 4.1, "safe_traj.sim.sensors": 4.2, "safe_traj.sim.agents": 4.2,
    "safe_traj.sim.metrics": 4.3, "safe_traj.sim.loop": 4.5,
    "safe_traj.experiment": 4.4, "safe_traj.experiment.path": 4.0, "safe_traj.experiment.scenario": 4.0,
    "safe_traj.experiment.motion": 4.1, "safe_traj.experiment.sensors": 4.2, "safe_traj.experiment.metrics": 4.3,
    "safe_traj.analysis": 5, "safe_traj.experiment.conformance": 5, "safe_traj.experiment.fit": 5,
    "safe_traj.experiment.plots": 5, "safe_traj.experiment.campaign": 5,
    "safe_traj.viewer": 6, "safe_traj.demo": 6, "safe_traj.experiment.viewer": 6, "safe_traj.experiment.demo": 6,
    "safe_traj.bench": 7, "safe_traj.cli": 7,
    "safe_traj": 8,  # the root package re-exports the public API
}


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def rank(mod: str) -> int:
    best: float = 8
    best_len = -1
    for prefix, r in LAYERS.items():
        if (mod == prefix or mod.startswith(prefix + ".")) and len(prefix) > best_len:
            best, best_len = r, len(prefix)
    return best


PRIVATE: list[tuple[str, str]] = []


def imports(path: Path, modules: set[str]) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    me = module_name(path)
    pkg = me if path.name == "__init__.py" else me.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            subs = [f"{base}.{a.name}" for a in node.names]
            if base.startswith("safe_traj"):
                PRIVATE.extend((me, f"{base}.{a.name}") for a in node.names
                               if a.name.startswith("_") and not a.name.startswith("__") and f"{base}.{a.name}" not in modules)
            # "from pkg import mod" depends on pkg.mod; "from pkg import name" on pkg
            names = [n for n in subs if n in modules]
            if len(names) < len(subs):
                names.append(base)
        for n in names:
            # resolve to the longest existing module (a name imported from a package
            # is either a submodule or an attribute of the package)
            while n and n not in modules:
                n = n.rpartition(".")[0]
            if n and n != me:
                out.add(n)
    return out


def sccs(graph: dict[str, set[str]]) -> list[list[str]]:
    index, low, stack, on, res, counter = {}, {}, [], set(), [], [0]
    sys.setrecursionlimit(10000)

    def visit(v: str) -> None:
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
                res.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return res


def main(argv: list[str]) -> int:
    files = sorted(ROOT.rglob("*.py"))
    modules = {module_name(p) for p in files} | EXTENSIONS
    graph = {module_name(p): imports(p, modules) for p in files}
    graph.update({m: set() for m in EXTENSIONS})
    # a package's __init__ importing its own submodules is not an edge "up"; a
    # submodule importing its parent package only for a name is resolved above
    up = [(a, b) for a, bs in graph.items() for b in bs if rank(b) > rank(a)]
    pairs = sorted({tuple(sorted((a, b))) for a, bs in graph.items() for b in bs
                    if a in graph.get(b, set()) and not (a.startswith(b + ".") or b.startswith(a + "."))})
    comps = [c for c in sccs(graph)]
    # package-level cycles (sub-package -> sub-package), e.g. human.occupancy <-> human.reachability
    def pkg_of(m: str) -> str:
        return ".".join(m.split(".")[:3]) if m.count(".") >= 2 else m
    pgraph: dict[str, set[str]] = {}
    for a, bs in graph.items():
        pa = pkg_of(a)
        pgraph.setdefault(pa, set())
        for b in bs:
            pb = pkg_of(b)
            pgraph.setdefault(pb, set())
            if pa != pb and not pa.startswith(pb + ".") and not pb.startswith(pa + "."):
                pgraph[pa].add(pb)
    pcomps = sccs(pgraph)
    print(f"modules: {len(modules)}")
    print(f"import edges: {sum(len(b) for b in graph.values())}")
    print(f"imports back up the layers: {len(up)}")
    print(f"module pairs importing each other: {len(pairs)}")
    print(f"module cycles (SCCs > 1): {len(comps)}")
    print(f"package cycles (SCCs > 1 over sub-packages): {len(pcomps)}")
    print(f"private names imported from another module: {len(PRIVATE)}")
    if "--list" in argv:
        for a, b in sorted(up):
            print(f"  up: {a} -> {b}")
        for a, b in pairs:
            print(f"  pair: {a} <-> {b}")
        for c in comps:
            print(f"  cycle: {' , '.join(c)}")
        for c in pcomps:
            print(f"  package cycle: {' , '.join(c)}")
        for a, b in sorted(PRIVATE):
            print(f"  private: {a} imports {b}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
