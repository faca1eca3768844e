"""The shape of the code base: imports flow one way, the text says what the code does.

Properties that no functional test sees and that decay unless checked:

- no import cycle among zonoftc's modules, counting imports inside functions (an import
  deferred into a function body hides a cycle from the interpreter, not from the design);
- README.md, docs/*.md and src/ describe what the code does, never how or when it was
  developed (rounds of work, sessions, tracker issue numbers, commit hashes as baselines);
  CHANGELOG.md is the place for history and is exempt;
- no product module is named like a test (pytest would collect it, a reader would skip it);
- README.md stays a short manual (<= 200 lines) that shows the command .ci/run runs.

Everything is read from the source tree with ``ast`` and ``re``; nothing is imported, so the
test needs no compiled kernel.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
PACKAGE = "zonoftc"


# -- (a) the module graph ---------------------------------------------------------------------


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted((SRC / PACKAGE).rglob("*.py"))}


def _resolve(base: str, level: int, module: str | None, is_package: bool) -> str:
    """The absolute dotted name of ``from <level dots><module> import ...`` in module ``base``."""
    if level == 0:
        return module or ""
    parts = base.split(".")
    # a package's own name is its __init__'s: one dot means the package itself
    anchor = parts if is_package else parts[:-1]
    anchor = anchor[: len(anchor) - (level - 1)]
    return ".".join(anchor + ([module] if module else []))


def _target(name: str, modules: dict[str, Path]) -> str | None:
    """The most specific zonoftc module that ``import name`` executes, or None if outside."""
    parts = name.split(".")
    while parts:
        candidate = ".".join(parts)
        if candidate in modules:
            return candidate
        parts.pop()
    return None


def import_graph() -> dict[str, set[str]]:
    """Edges module -> the zonoftc modules it imports, anywhere in its body.

    ``from pkg import sub`` counts as an import of ``pkg.sub`` when that is a module, else of
    ``pkg``; ``import a.b.c`` counts as an import of the deepest module of the name.
    """
    modules = _modules()
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        is_package = path.name == "__init__.py"
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                origin = _resolve(name, node.level, node.module, is_package)
                for alias in node.names:
                    sub = f"{origin}.{alias.name}"
                    targets.append(sub if sub in modules else origin)
            for target in targets:
                resolved = _target(target, modules)
                if resolved is not None and resolved != name:
                    graph[name].add(resolved)
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of the directed graph as a closed path [a, b, ..., a], or None."""
    WHITE, GREY, BLACK = 0, 1, 2
    colour = dict.fromkeys(graph, WHITE)
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        colour[node] = GREY
        stack.append(node)
        for succ in sorted(graph[node]):
            if colour[succ] == GREY:
                return stack[stack.index(succ) :] + [succ]
            if colour[succ] == WHITE:
                found = visit(succ)
                if found:
                    return found
        stack.pop()
        colour[node] = BLACK
        return None

    for node in sorted(graph):
        if colour[node] == WHITE:
            found = visit(node)
            if found:
                return found
    return None


def test_the_cycle_finder_finds_a_cycle_and_accepts_a_chain():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


def test_the_graph_sees_imports_inside_functions_and_relative_imports():
    graph = import_graph()
    # a sanity anchor that does not depend on the layout of the moment: the command line
    # imports the scenario loader, and something imports the set library
    assert any(target.startswith(f"{PACKAGE}.cli") for node in graph for target in graph[node]) \
        or any(node.startswith(f"{PACKAGE}.cli") for node in graph)
    assert any(f"{PACKAGE}.sets.zonotope" in targets for targets in graph.values())
    assert _resolve("zonoftc.sim.fast", 1, "simd", False) == "zonoftc.sim.simd"
    assert _resolve("zonoftc.sim.fast", 2, "errors", False) == "zonoftc.errors"
    assert _resolve("zonoftc.sim", 1, "fast", True) == "zonoftc.sim.fast"


def test_no_import_cycle_among_zonoftc_modules():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


# -- (b) text that narrates development ---------------------------------------------------------

_HASH_WORDS = r"(?:baseline|commit|main|engine of|on|against)"
NARRATION = [
    re.compile(r"\bthis round\b", re.IGNORECASE),
    re.compile(r"\blast round\b", re.IGNORECASE),
    re.compile(r"\bprevious round\b", re.IGNORECASE),
    re.compile(r"\bearlier (?:in )?this round\b", re.IGNORECASE),
    re.compile(r"\blast session\b", re.IGNORECASE),
    re.compile(r"\bthis session\b", re.IGNORECASE),
    re.compile(r"\bsession before\b", re.IGNORECASE),
    re.compile(r"\b(?:the|this|last|previous) session'?s\b", re.IGNORECASE),
    re.compile(r"\bsessions? ago\b", re.IGNORECASE),
    re.compile(r"\b(?:the|this|previous) round'?s\b", re.IGNORECASE),
    re.compile(r"\bround before\b", re.IGNORECASE),
    re.compile(r"\btoday'?s\b", re.IGNORECASE),
    re.compile(r"\bissue \d+\b", re.IGNORECASE),
    re.compile(r"\bissues? \d+(?:\s*(?:,|and|/)\s*\d+)+\b", re.IGNORECASE),
    re.compile(r"\(issue", re.IGNORECASE),
    # a commit hash used as a reference point: "commit 19ff2ee", "baseline 3e05999",
    # "main (d8a8ae6)", "on 8d1cdd1"
    re.compile(rf"\b{_HASH_WORDS}\s*\(?\s*[0-9a-f]{{7,40}}\b", re.IGNORECASE),
    re.compile(rf"\b[0-9a-f]{{7,40}}\)?(?:'s)?\s+(?:baseline|commit|engine)\b", re.IGNORECASE),
    re.compile(r"\bgit archive\s+[0-9a-f]{7,40}\b", re.IGNORECASE),
]


def _is_hash(token: str) -> bool:
    return bool(re.search(r"[0-9]", token)) and bool(re.search(r"[a-f]", token))


def narration_hits(text: str) -> list[str]:
    hits = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        for pattern in NARRATION:
            for match in pattern.finditer(line):
                found = match.group(0)
                tokens = re.findall(r"[0-9a-fA-F]{7,40}", found)
                if tokens and "issue" not in found.lower() and not any(
                    _is_hash(t.lower()) for t in tokens
                ):
                    continue  # a word or number of 7+ letters a-f or digits, not a hash
                hits.append(f"{lineno}: {found!r} in {line.strip()[:120]}")
    return hits


def _documents() -> list[Path]:
    files = [ROOT / "README.md"]
    files += sorted((ROOT / "docs").glob("*.md"))
    files += sorted((SRC / PACKAGE).rglob("*.py"))
    return [f for f in files if f.name != "CHANGELOG.md" and f.exists()]


def test_the_narration_patterns_catch_what_they_are_for():
    for text in (
        "measured this round on the final code",
        "last round's engine ran 84 kHz",
        "last session's figures",
        "today's engine",
        "the horizon test of issue 11",
        "an open-loop predictor (issue 11)",
        "git archive 3e05999, the session's baseline",
        "commit 19ff2ee's engine",
        "a review of main (d8a8ae6)",
        "baseline 3e05999",
    ):
        assert narration_hits(text), text
    for text in (
        "the engine compiles the loop at two lane widths",
        "the round trip of a reading",
        "a deadbeef0 value",  # letters only
        "1000000 samples",  # digits only
        "the main loop and the todays_date variable",
    ):
        assert not narration_hits(text), text


def test_readme_docs_and_src_do_not_narrate_development():
    found = []
    for path in _documents():
        for hit in narration_hits(path.read_text(encoding="utf-8")):
            found.append(f"{path.relative_to(ROOT)}:{hit}")
    assert not found, "text that narrates development:\n" + "\n".join(found)


# -- (c) product modules named like tests -------------------------------------------------------


def test_no_product_module_is_named_like_a_test():
    named_like_tests = [
        str(p.relative_to(ROOT))
        for p in (SRC / PACKAGE).rglob("*.py")
        if p.name.startswith("test_") or p.stem.endswith("_test") or p.name == "conftest.py"
    ]
    assert not named_like_tests, f"product modules named like tests: {named_like_tests}"


# -- (d) the README is a manual, and proves its test command ------------------------------------


def test_readme_is_short_and_holds_the_ci_test_command():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(readme.splitlines()) <= 200, "README.md: keep it a short manual (<= 200 lines)"
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    command = [line for line in ci.splitlines() if line.startswith("python -m pip install")]
    assert len(command) == 1, ".ci/run: one pip-install-and-pytest line expected"
    assert command[0] in readme, f"README.md must show the command .ci/run runs: {command[0]}"


def _slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading: lower case, punctuation dropped, spaces to '-'."""
    text = re.sub(r"[`*_]", "", heading.strip().lower())
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def test_links_between_the_documents_resolve():
    broken = []
    for doc in [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").glob("*.md"))]:
        text = doc.read_text(encoding="utf-8")
        for target in re.findall(r"\]\(([^)\s]+)\)", text):
            if re.match(r"[a-z]+://", target):
                continue
            path, _, anchor = target.partition("#")
            dest = (doc.parent / path).resolve() if path else doc
            if not dest.exists():
                broken.append(f"{doc.name}: {target} (no such file)")
                continue
            if anchor and dest.suffix == ".md":
                headings = re.findall(r"^#+ (.+)$", dest.read_text(encoding="utf-8"), re.MULTILINE)
                if anchor not in {_slug(h) for h in headings}:
                    broken.append(f"{doc.name}: {target} (no such heading)")
    assert not broken, "broken links:\n" + "\n".join(broken)


def test_the_slug_is_githubs():
    assert _slug("The paper's conclusions") == "the-papers-conclusions"
    assert _slug("Intermittent faults, dropouts and re-admission") == \
        "intermittent-faults-dropouts-and-re-admission"


# ---------------------------------------------------------------- engine state by name
#: Names the engine's structures go by (zonoftc.sim.state), bare or as an attribute
#: (``self._cst``, ``st.out``, ``fi.plant``).
_ENGINE_STATE = {"ctrl", "cst", "cstate", "scr", "pst", "pstate", "lscr", "bw", "sim_logs"}
#: Names that are engine structures only in a module of the engine or one importing it (an
#: ``out`` argument of a supervision kernel is the array it writes).
_ENGINE_STATE_NEAR = {"out", "plant", "logs", "bank"}
#: The modules whose importers may hold the engine's structures.
_ENGINE_MODULES = ("zonoftc.sim.state", "zonoftc.sim.fast", "zonoftc.monitor",
                   "zonoftc.replay_kernel")
#: The one module that declares the engine's layout.
_STATE_MODULE = SRC / "zonoftc" / "sim" / "state.py"


def _int_index(node: ast.AST) -> bool:
    """An integer literal (``3``, ``-1``) or a slice with one (``[:10]``, ``[-6:]``)."""
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        node = node.operand
    if isinstance(node, ast.Constant):
        return isinstance(node.value, int) and not isinstance(node.value, bool)
    if isinstance(node, ast.Slice):
        return any(p is not None and _int_index(p) for p in (node.lower, node.upper))
    return False


def _state_name(node: ast.AST, names: set[str]) -> str | None:
    """The engine-state name (of ``names``) a subscripted expression is (``ctrl``,
    ``self._cst``, ``st.out``), or None."""
    if isinstance(node, ast.Name):
        name = node.id
    elif isinstance(node, ast.Attribute):
        name = node.attr
    else:
        return None
    name = name.lstrip("_")
    return name if name in names else None


def positional_state_reads(tree: ast.AST, near: bool = True) -> list[int]:
    """Lines of ``tree`` that index an engine structure by position (``out[7]``,
    ``ctrl[-1]``, ``self._cst[3]``, ``cst[:10]``), or unpack one by position
    (``a, b = cst``), in line order. ``near``: the module is of the engine or imports it
    (``out``, ``plant``, ... are then engine structures too)."""
    names = _ENGINE_STATE | (_ENGINE_STATE_NEAR if near else set())
    hits = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Subscript):
            if _state_name(node.value, names) and _int_index(node.slice):
                hits.add(node.lineno)
        elif isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Tuple):
            if _state_name(node.value, names):
                hits.add(node.lineno)
    return sorted(hits)


def test_the_positional_state_scan_sees_indices_slices_and_unpacking():
    src = ("a = out[7][0]\nb = self._cst[3]\nc = ctrl[-1]\nd = cst[:10]\ne, f = st.scr\n"
           "g = out.alarm[0]\nh = ctrl.bank.T_b\ni = x[3]\nj = out[k]\n")
    assert positional_state_reads(ast.parse(src)) == [1, 2, 3, 4, 5]
    assert positional_state_reads(ast.parse(src), near=False) == [2, 3, 4, 5]


def test_no_integer_indexed_engine_state_outside_its_declaration():
    """Every engine structure is read by name (zonoftc.sim.state declares the layout once):
    a positional read fails silently when a field is added."""
    graph = import_graph()
    hits = []
    for path in sorted((SRC / "zonoftc").rglob("*.py")):
        if path == _STATE_MODULE:
            continue
        name = _module_name(path)
        near = (name.startswith("zonoftc.sim.") or name in _ENGINE_MODULES
                or bool(graph.get(name, set()) & set(_ENGINE_MODULES)))
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for line in positional_state_reads(tree, near):
            hits.append(f"{path.relative_to(SRC)}:{line}")
    assert not hits, f"engine state read by position: {hits}"
