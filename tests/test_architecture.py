"""The package's shape: no import circles (lazy imports inside functions count too), and the
front ends reach navigation only through the one Navigator."""

import ast
import pathlib

SRC = pathlib.Path(__file__).resolve().parents[1] / "src"


def _import_graph() -> dict[str, set[str]]:
    mods = {}
    for f in (SRC / "ddmpc").rglob("*.py"):
        name = ".".join(f.relative_to(SRC).with_suffix("").parts)
        mods[name.removesuffix(".__init__")] = f
    edges = {m: set() for m in mods}
    for m, f in mods.items():
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("ddmpc"):
                targets = [node.module + "." + a.name for a in node.names] + [node.module]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names if a.name.startswith("ddmpc")]
            else:
                continue
            for t in targets:          # the most specific module named
                if t in mods and t != m and not t.startswith(m + "."):
                    edges[m].add(t)
                    break
    return edges


def _cycles(edges) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges[v]:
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
                out.append(sorted(comp))

    for v in edges:
        if v not in index:
            visit(v)
    return out


def test_the_import_graph_has_no_circles():
    assert _cycles(_import_graph()) == []


def test_the_checker_finds_a_circle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == [["a", "b", "c"]]


def test_front_ends_do_not_rebuild_the_stack():
    """Route planning, the perceiver, obstacle selection and the controller's build are the
    Navigator's: no front end (adapters, bench, evaluation) calls them itself."""
    inner = ("plan_route(", "Perceiver(", "ObstacleSelector(", "AdaptiveWeights(", "controller_spec(")
    offenders = []
    for part in ("adapters", "bench", "evaluation"):
        for f in (SRC / "ddmpc" / part).rglob("*.py"):
            text = f.read_text(encoding="utf-8")
            offenders += [f"{f.name}: {name}" for name in inner if name in text]
    assert offenders == []
