"""The shape of the code base: imports flow one way, the text says what the code does.

Properties that no functional test sees and that decay unless checked:

- no import cycle among zonoftc's modules, counting imports inside functions (an import
  deferred into a function body hides a cycle from the interpreter, not from the design);
- README.md, docs/*.md and src/ describe what the code does, never how or when it was
  developed (rounds of work, sessions, tracker issue numbers, commit hashes as baselines);
  nor do the comments of pyproject.toml and scenarios/*.toml, nor the tests' docstrings;
  CHANGELOG.md is the place for history and is exempt;
- no product module is named like a test (pytest would collect it, a reader would skip it);
- README.md stays a short manual (<= 200 lines) that shows the command .ci/run runs;
- the kernels tests/conftest.py compiles aside for a test module are read from its code
  (tests/_source_graph.py), checked against the entry points the module calls;
- no src file is over 800 lines and no function (also one generated from a source string)
  over 150, but for a commented allow-list of rooms being rebuilt.

Everything is read from the source tree with ``ast`` and ``re``; nothing is imported, so the
test needs no compiled kernel.
"""

from __future__ import annotations

import ast
import functools
import re
import textwrap
from pathlib import Path

from _source_graph import (
    KERNEL_MODULES,
    PACKAGE,
    ROOT,
    SRC,
    import_graph,
    kernels_of,
    kernels_of_source,
)
from _source_graph import _module_name
from _source_graph import resolve as _resolve

# -- (a) the module graph ---------------------------------------------------------------------
# read by tests/_source_graph.py (also what tests/conftest.py asks which kernels a module needs)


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
                return [*stack[stack.index(succ) :], succ]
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
    re.compile(r"\b[0-9a-f]{7,40}\)?(?:'s)?\s+(?:baseline|commit|engine)\b", re.IGNORECASE),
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


def toml_comments(text: str) -> str:
    """The comments of a TOML file, each on its line (a ``#`` outside a string starts one)."""
    out = []
    for line in text.splitlines():
        quote, comment = None, ""
        for i, ch in enumerate(line):
            if quote:
                quote = None if ch == quote else quote
            elif ch in "\"'":
                quote = ch
            elif ch == "#":
                comment = line[i + 1 :]
                break
        out.append(comment)
    return "\n".join(out)


def docstrings(text: str) -> str:
    """The docstrings of a Python module (module, classes, functions), each at its line."""
    lines = [""] * (text.count("\n") + 1)
    tree = ast.parse(text)
    for node in [tree, *ast.walk(tree)]:
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) \
                and node.body and isinstance(node.body[0], ast.Expr) \
                and isinstance(node.body[0].value, ast.Constant) \
                and isinstance(node.body[0].value.value, str):
            doc = node.body[0].value
            for k, line in enumerate(doc.value.splitlines()):
                if doc.lineno - 1 + k < len(lines):
                    lines[doc.lineno - 1 + k] = line
    return "\n".join(lines)


def _other_texts() -> list[tuple[Path, str]]:
    """pyproject.toml's and the scenarios' comments, the tests' docstrings."""
    texts = [(ROOT / "pyproject.toml", toml_comments((ROOT / "pyproject.toml").read_text()))]
    texts += [(p, toml_comments(p.read_text(encoding="utf-8")))
              for p in sorted((ROOT / "scenarios").rglob("*.toml"))]
    texts += [(p, docstrings(p.read_text(encoding="utf-8")))
              for p in sorted((ROOT / "tests").rglob("*.py"))]
    return texts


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


def test_the_comments_and_docstrings_readers_take_what_they_should():
    assert toml_comments('a = "x # not a comment"  # issue 5\n# b\nc = 1').split("\n") == \
        [" issue 5", " b", ""]
    text = '"""Module (issue 5)."""\n\ndef f():\n    """Doc."""\n    return "issue 6"\n'
    assert narration_hits(docstrings(text)) and "issue 6" not in docstrings(text)
    assert docstrings(text).splitlines()[3].strip() == "Doc."


def test_comments_of_pyproject_and_scenarios_and_test_docstrings_do_not_narrate():
    found = []
    for path, text in _other_texts():
        for hit in narration_hits(text):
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


def test_no_two_test_modules_share_a_basename():
    # the tests are not packages: pytest imports each module under its basename (rootdir
    # "rootdir/conftest" mode), so a second test_monitor.py in another folder is an import
    # error at collection when both run in one session
    seen: dict[str, list[str]] = {}
    for p in sorted((ROOT / "tests").rglob("test_*.py")):
        seen.setdefault(p.name, []).append(str(p.relative_to(ROOT)))
    shared = {name: paths for name, paths in seen.items() if len(paths) > 1}
    assert not shared, f"test modules sharing a basename: {shared}"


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


# -- (e) the compiled kernels a test module needs (tests/conftest.py) ---------------------------
# tests/_source_graph.py reads them from the code; here the reading is checked against a second,
# independent reading: a test module that calls an entry point of a kernel's module (a name of
# the ``__all__`` of the engine's front, its compiled loop, the monitor) must have been found to
# need that kernel.

#: kernel -> the modules whose public callables run it
ENTRY_MODULES = {"engine": (f"{PACKAGE}.sim.engine", KERNEL_MODULES["engine"]),
                 "monitor": (KERNEL_MODULES["monitor"],)}


@functools.cache
def _public_names(module: str) -> frozenset[str]:
    path = SRC / (module.replace(".", "/") + ".py")
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == "__all__"
                                                for t in node.targets):
            return frozenset(ast.literal_eval(node.value))
    return frozenset()


def _entry_calls(text: str) -> dict[str, set[str]]:
    """kernel -> the entry points of its modules that ``text`` calls (``f(...)``, ``m.f(...)``),
    except through a name that an import statement bound to something else (``from
    zonoftc.joints import simulate`` is the n-DOF loop, not the engine's)."""
    tree = ast.parse(text)
    bound: dict[str, str] = {}  # name -> the dotted path an import statement bound it to
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            for a in node.names:
                bound[a.asname or a.name] = f"{node.module}.{a.name}"
        elif isinstance(node, ast.Import):
            for a in node.names:
                top = a.name.split(".")[0]
                bound[a.asname or top] = a.name if a.asname else top
    calls: dict[str, set[str]] = {k: set() for k in ENTRY_MODULES}
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        if isinstance(f, ast.Name):
            name, path = f.id, bound.get(f.id)
        elif isinstance(f, ast.Attribute):
            base = bound.get(f.value.id) if isinstance(f.value, ast.Name) else None
            name, path = f.attr, None if base is None else f"{base}.{f.attr}"
        else:
            continue
        for kernel, mods in ENTRY_MODULES.items():
            if path is None:  # not bound by an import: judged by its name
                hit = any(name in _public_names(m) for m in mods)
            else:
                hit = any(path == f"{m}.{name}" and name in _public_names(m) for m in mods)
            if hit:
                calls[kernel].add(name)
    return calls


def undetected_kernel_users(files: dict[str, str], found) -> list[str]:
    """The modules of ``files`` (name -> source) that call a kernel's entry point while
    ``found(name)`` (the kernels read for them) does not hold that kernel."""
    bad = []
    for name, text in files.items():
        for kernel, calls in _entry_calls(text).items():
            if calls and kernel not in found(name):
                bad.append(f"{name}: calls {sorted(calls)} but is not read as needing {kernel}")
    return bad


def test_the_kernel_reading_sees_imports_commands_subprocesses_and_conftests():
    engine, monitor = frozenset({"engine"}), frozenset({"engine", "monitor"})
    assert kernels_of_source("from zonoftc.sim.engine import simulate\n") == engine
    assert kernels_of_source("def test_x():\n    from zonoftc.sim import fast\n") == engine
    # the monitor runs its own kernel (zonoftc.sim.kernels.monitor), not the engine's loop
    assert kernels_of_source("code = 'import zonoftc.sets, zonoftc.monitor'\n") == {"monitor"}
    assert kernels_of_source("from zonoftc.cli import app\n"
                             "def test_run(runner):\n    runner.invoke(app, ['run', 's.toml'])\n"
                             ) == engine
    assert kernels_of_source("from zonoftc.cli import app\n"
                             "def test_d(runner):\n    runner.invoke(app, ['diagnose', 'x'])\n"
                             ) == {"monitor"}  # a replay runs the monitor's kernel only
    # the app imported for --version, and the set library, compile nothing
    assert kernels_of_source("from zonoftc.cli import app\nrunner.invoke(app, ['--version'])\n"
                             ) == frozenset()
    assert kernels_of_source("from zonoftc.sets import Zonotope\n") == frozenset()
    # the suite: a recorded log replayed by `zonoftc diagnose`; the campaign tests through the
    # fixture of their directory's conftest.py
    tests = ROOT / "tests"
    assert kernels_of(tests / "io" / "test_recorded.py") == monitor
    assert kernels_of(tests / "experiments" / "test_store.py") == engine
    assert kernels_of(tests / "sets" / "test_zonotope.py") == frozenset()


def test_a_kernel_user_the_reading_misses_fails_the_check():
    # an engine reached without an import statement: the reading misses it, the check does not
    hidden = ("import importlib\n"
              "def test_hidden(sc):\n"
              "    importlib.import_module('zonoftc.sim.engine').simulate(sc)\n")
    files = {"hidden": hidden, "plain": "from zonoftc.sim.engine import simulate\nsimulate(1)\n"}
    read = {name: kernels_of_source(text) for name, text in files.items()}
    assert read["hidden"] == frozenset()
    bad = undetected_kernel_users(files, read.__getitem__)
    assert len(bad) == 1 and bad[0].startswith("hidden: calls ['simulate']"), bad


def test_every_test_module_that_runs_a_kernel_is_read_as_needing_it():
    tests = ROOT / "tests"
    files = {p.relative_to(tests).as_posix(): p.read_text(encoding="utf-8")
             for p in sorted(tests.rglob("test_*.py"))}
    bad = undetected_kernel_users(files, lambda name: kernels_of(tests / name))
    assert not bad, "\n".join(bad)


# -- (f) sizes: no src file over 800 lines, no function over 150 -------------------------------
MAX_FILE_LINES = 800
MAX_FUNCTION_LINES = 150
#: Over the limits today, each in a room another piece of work rebuilds; trimmed as they land.
#: Nothing else belongs here.
FILE_ALLOW = {
    "zonoftc/sim/setup.py",  # the engine's set-up (same work)
    "zonoftc/supervision.py",  # the fail-safe kernels the engines compile (same work)
    "zonoftc/sensors.py",  # the sensor room: the fault library is being generalised
}
FUNCTION_ALLOW = {
    "zonoftc/sim/closed_loop.py::run_reference",  # the readable engine (the loop written once)
    "zonoftc/sim/setup.py::build_events",  # the events of both engines (same work)
    "zonoftc/robots/enclosure.py::_enclose",  # the n-DOF robot room's interval enclosure
}


def _function_lengths(tree: ast.AST, offset: int = 0):
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield node.name, offset + node.lineno, node.end_lineno - node.lineno + 1


def _generated_functions(tree: ast.AST):
    """Functions written as source in string constants (code generated at run time counts
    like written code): each string that parses as Python once its ``{...}`` placeholders
    are names."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) \
                and "def " in node.value and node.value.count("\n") > 2:
            text = re.sub(r"\{[^{}\n]*\}", "_x", textwrap.dedent(node.value))
            try:
                sub = ast.parse(text)
            except SyntaxError:
                continue
            yield from _function_lengths(sub, node.lineno - 1)


def size_violations(src: Path = SRC) -> list[str]:
    found = []
    for path in sorted((src / PACKAGE).rglob("*.py")):
        rel = path.relative_to(src).as_posix()
        text = path.read_text(encoding="utf-8")
        lines = text.count("\n")
        if lines > MAX_FILE_LINES and rel not in FILE_ALLOW:
            found.append(f"{rel}: {lines} lines (> {MAX_FILE_LINES})")
        tree = ast.parse(text)
        for name, lineno, length in [*_function_lengths(tree), *_generated_functions(tree)]:
            if length > MAX_FUNCTION_LINES and f"{rel}::{name}" not in FUNCTION_ALLOW:
                found.append(f"{rel}:{lineno} {name}: {length} lines (> {MAX_FUNCTION_LINES})")
    return found


def test_the_size_check_sees_long_files_long_functions_and_generated_ones(tmp_path):
    pkg = tmp_path / PACKAGE
    pkg.mkdir()
    body = "".join(f"    x{i} = {i}\n" for i in range(MAX_FUNCTION_LINES))
    (pkg / "long_function.py").write_text(f"def f():\n{body}")
    (pkg / "long_file.py").write_text("x = 1\n" * (MAX_FILE_LINES + 1))
    (pkg / "generated.py").write_text(f'TEMPLATE = """\ndef {{name}}():\n{body}"""\n')
    (pkg / "fine.py").write_text("def g():\n    return 1\n")
    found = size_violations(tmp_path)
    assert any(v.startswith("zonoftc/long_function.py:1 f: 151 lines") for v in found), found
    assert any(v.startswith("zonoftc/long_file.py: 801 lines") for v in found), found
    assert any(v.startswith("zonoftc/generated.py:2 _x: 151 lines") for v in found), found
    assert not any("fine.py" in v for v in found), found


def test_no_src_file_over_800_lines_and_no_function_over_150():
    found = size_violations()
    assert not found, "split by job:\n" + "\n".join(found)


def test_the_allow_lists_hold_only_what_is_still_over():
    """An entry that is no longer over its limit leaves the list (so the list only shrinks)."""
    stale = []
    for rel in FILE_ALLOW:
        if (SRC / rel).read_text(encoding="utf-8").count("\n") <= MAX_FILE_LINES:
            stale.append(rel)
    for entry in FUNCTION_ALLOW:
        rel, name = entry.split("::")
        tree = ast.parse((SRC / rel).read_text(encoding="utf-8"))
        if all(length <= MAX_FUNCTION_LINES for n, _, length in _function_lengths(tree)
               if n == name):
            stale.append(entry)
    assert not stale, f"no longer over the limit, remove from the allow-list: {stale}"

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
