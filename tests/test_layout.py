"""The package layout: imports run one way, stage to stage, and modules keep to their own names.

Read from the source with ``ast`` (nothing is imported), so a violation names its file and line.
"""
import ast
import re
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "esd_lib"

#: Layers in data-flow order: a module may import from its own layer and the layers before it.
LAYERS = ["paper", "core", "sim", "config", "lexicon", "renders", "annotations", "describers", "perception", "scoring",
          "agent", "train", "evaluation", "app", "pipeline", "reproduce", "__main__"]
#: The most modules (``__init__.py`` included) a package may hold: past it, it is two packages.
MAX_MODULES = 10
#: Third-party packages that are optional extras: the only imports allowed inside functions.
OPTIONAL = {"transformers", "ai2thor", "dask", "distributed", "sb3_contrib", "stable_baselines3"}
#: Modules allowed to import inside functions, and why: the command line checks its arguments and the
#: run configuration before torch and the library's stages are imported (issue 32: a bad --set answers
#: at once), so the configuration and the backend registry it names must load without torch.
DEFERRED_IMPORTS = {"esd_lib.__main__", "esd_lib.config.checks", "esd_lib.sim"}


def modules():
    return sorted(p for p in PACKAGE.rglob("*.py"))


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def layer(name: str) -> int:
    """Layer index of a module ``esd_lib.<stage>...`` (the package root itself is layer 0)."""
    parts = name.split(".")
    return LAYERS.index(parts[1]) if len(parts) > 1 else 0


def kit_imports(tree: ast.AST, name: str):
    """(line, imported module, imported names, inside a function) of every import of the kit."""
    functions = {id(n) for f in ast.walk(tree) if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
                 for n in ast.walk(f) if n is not f}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{name}:{node.lineno}: relative import; the kit imports by absolute path"
            yield node.lineno, node.module or "", [a.name for a in node.names], id(node) in functions
        elif isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name, [], id(node) in functions


@pytest.mark.parametrize("path", modules(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_run_one_way(path):
    name = module_name(path)
    tree = ast.parse(path.read_text())
    for line, target, names, local in kit_imports(tree, name):
        top = target.split(".")[0]
        if local and name not in DEFERRED_IMPORTS:
            assert top in OPTIONAL, f"{name}:{line}: function-local import of {target}; import at the top " \
                                    "(only optional extras may be imported inside functions)"
        if top != "esd_lib":
            continue
        targets = [target] + [f"{target}.{n}" for n in names if (PACKAGE.parent / f"{target}.{n}".replace(".", "/")
                                                               ).with_suffix(".py").exists()]
        for t in targets:
            assert layer(t) <= layer(name), f"{name}:{line}: imports {t}, a later stage of the data flow"
        private = [n for n in names if n.startswith("_")]
        assert not private, f"{name}:{line}: imports private names {private} from {target}"


def test_no_import_cycles():
    graph = {}
    for path in modules():
        name = module_name(path)
        graph[name] = {t for _, t, _, _ in kit_imports(ast.parse(path.read_text()), name)
                       if t.startswith("esd_lib") and t != name}
    state = {}

    def visit(node, stack):
        state[node] = "open"
        for nxt in graph.get(node, ()):
            if state.get(nxt) == "open":
                cycle = stack[stack.index(nxt):] + [nxt]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if nxt not in state:
                visit(nxt, stack + [nxt])
        state[node] = "done"

    for node in graph:
        if node not in state:
            visit(node, [node])


@pytest.mark.parametrize("path", modules(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_no_writes_into_other_objects_private_fields(path):
    for node in ast.walk(ast.parse(path.read_text())):
        targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(
            node, (ast.AugAssign, ast.AnnAssign)) else []
        for target in targets:
            while isinstance(target, ast.Subscript):
                target = target.value
            if isinstance(target, ast.Attribute) and target.attr.startswith("_") and not target.attr.startswith("__"):
                owner = target.value
                assert isinstance(owner, ast.Name) and owner.id in ("self", "cls"), \
                    f"{path.name}:{node.lineno}: writes {ast.unparse(target)}, a private field of another object"


def packages():
    return sorted({p.parent for p in modules()})


@pytest.mark.parametrize("package", packages(), ids=lambda p: str(p.relative_to(PACKAGE.parent)))
def test_packages_hold_at_most_ten_modules(package):
    count = len(list(package.glob("*.py")))
    where = package.relative_to(PACKAGE.parent)
    assert count <= MAX_MODULES, f"{where} holds {count} modules (at most {MAX_MODULES}, __init__.py included): " \
                                 "split it by task"


def test_every_package_is_a_stage_of_the_data_flow():
    """Each folder of the kit is a package (has ``__init__.py``) and a layer of :data:`LAYERS`."""
    for folder in (p for p in PACKAGE.iterdir() if p.is_dir() and p.name != "__pycache__"):
        assert (folder / "__init__.py").exists(), f"{folder.name}/ has no __init__.py"
        assert folder.name in LAYERS, f"{folder.name}/ is not a layer of LAYERS"
    for path in PACKAGE.glob("*.py"):
        assert path.stem in LAYERS or path.stem == "__init__", f"{path.name} is not a layer of LAYERS"


def test_every_noqa_says_why():
    root = PACKAGE.parent
    for folder in ("esd_lib", "tests", "benchmarks", "tools", "notebooks"):
        for path in (root / folder).rglob("*.py"):
            for i, line in enumerate(path.read_text().splitlines(), 1):
                marker = "# " + "noqa"  # spelled apart so this line is not a marker itself
                if marker in line:
                    reason = line.split(marker, 1)[1].split(":", 1)[-1].strip().split(maxsplit=1)
                    assert len(reason) > 1, f"{path.relative_to(root)}:{i}: a noqa without a reason"


def test_the_packages_read_as_the_data_flow():
    stages = {p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    assert stages == {"core", "sim", "config", "renders", "annotations", "describers", "perception", "scoring", "agent",
                      "train", "evaluation", "app"}
    doc = ast.get_docstring(ast.parse((PACKAGE / "__init__.py").read_text()))
    names = [re.split(r"\s{2,}", line.strip())[0] for line in doc.splitlines() if line.startswith("    ")]
    order = [w.strip(",") for w in " ".join(names).split()]
    assert [s for s in order if s in stages] == [s for s in LAYERS if s in stages]


@pytest.mark.parametrize("path", modules(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_no_assert_statements_and_seeding_in_one_place(path):
    """Runtime checks raise (an ``assert`` is gone under ``python -O``); only core seeds the generators."""
    tree = ast.parse(path.read_text())
    asserts = [n.lineno for n in ast.walk(tree) if isinstance(n, ast.Assert)]
    assert not asserts, f"{path.name}: assert statements at lines {asserts}; raise an exception instead"
    if module_name(path) != "esd_lib.core.runtime":
        text = path.read_text()
        for call in ("torch.manual_seed(", "np.random.seed(", "random.seed("):
            assert call not in text, f"{path.name} calls {call}...): seed with esd_lib.core.runtime.seed_everything"


def test_the_readme_layout_diagram_names_every_module():
    """The layout diagram (docs/layout.md, linked from the README) matches the code: every module of
    the kit is named in it, and every ``*.py`` it names exists."""
    readme = (PACKAGE.parent / "docs" / "layout.md").read_text()
    start = readme.index("    paper, core", readme.index("`esd_lib` has one package per stage of the data flow"))
    diagram = readme[start:readme.index("**One run configuration.**", start)]
    named = set(re.findall(r"([a-z0-9_]+)\.py", diagram))
    present = {p.stem for p in PACKAGE.rglob("*.py") if p.stem != "__init__"}
    assert present - named == set(), f"modules missing from docs/layout.md's diagram: {sorted(present - named)}"
    missing = named - present - {"__init__"}
    assert missing == set(), f"docs/layout.md's diagram names modules that do not exist: {sorted(missing)}"
