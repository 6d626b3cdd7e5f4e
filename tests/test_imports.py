"""The import graph of our packages: no circle (function-level imports count too), and
the layers point one way: physics knows nothing of FMI, the master nothing of motors."""
import ast
from pathlib import Path


from layout import module_files   # one import namespace: every module of ours is esoservo.*

SUBPACKAGES = ("base", "build", "servo", "fmi_layer", "plant_fmu", "controller_fmu", "trajectory_fmu", "cosim",
               "scenarios", "runs", "study", "tune", "report", "api", "verify")
# the application's rooms, one way: a room imports only rooms before it (verify: none imports it);
# report reads what runs, study and tune write; api wraps them all
APPLICATION = ("runs", "study", "tune", "report", "api")
PHYSICS = ("esoservo.servo.model", "esoservo.servo.paper", "esoservo.plant_fmu.motor", "esoservo.controller_fmu.eso",
           "esoservo.controller_fmu.laws", "esoservo.controller_fmu.laws.law", "esoservo.controller_fmu.laws.sampled",
           "esoservo.trajectory_fmu.trajectory")


def _imports(path: Path, module: str) -> set[str]:
    """Every module that `module` imports, anywhere in the file, as absolute names.
    `from pkg import name` imports pkg.name and pkg; the caller drops what is no module
    and a module's import of its own package (`from . import x` in pkg.y: pkg is being
    imported already when pkg.y runs, it is no edge of a circle)."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                prefix = ".".join(base + ([node.module] if node.module else []))
            else:
                prefix = node.module
            found.add(prefix)
            found.update(f"{prefix}.{alias.name}" for alias in node.names)
    return found


def _our_modules() -> dict[str, Path]:
    return module_files()


def _layer(module: str) -> str:
    """esoservo.cosim.fmu -> cosim; esoservo.cli -> esoservo (the application); fmpy.x -> fmpy."""
    parts = module.split(".")
    if parts[0] == "esoservo" and len(parts) > 1 and parts[1] in SUBPACKAGES:
        return parts[1]
    return parts[0]


def import_graph() -> dict[str, set[str]]:
    files = _our_modules()
    return {m: {i for i in _imports(p, m) if i in files and i != m and not _parent_of(i, m)}
            for m, p in files.items()}


def _parent_of(package: str, module: str) -> bool:
    return module.startswith(package + ".")


def _cycles(graph):
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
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
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_checker_finds_a_planted_circle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_a_package_that_imports_its_own_modules_is_a_circle_only_through_its_init(tmp_path):
    # "from . import b" in pkg.a: pkg.b (a module) counts, pkg itself does not
    assert _imports_of("from . import b\nfrom .c import d\n", "pkg.a", tmp_path) >= {"pkg.b", "pkg.c"}
    graph = {"pkg": {"pkg.a"}, "pkg.a": {"pkg.b"}, "pkg.b": set()}
    assert _cycles(graph) == []
    assert not _parent_of("pkg", "pkg") and _parent_of("pkg", "pkg.a") and not _parent_of("pk", "pkg.a")


def _imports_of(text, module, folder):
    path = folder / "a.py"
    path.write_text(text, encoding="utf-8")
    return _imports(path, module)


def test_our_packages_import_no_circle():
    graph = import_graph()
    assert len(graph) > 30 and graph["esoservo.cosim.scenario"]   # the graph is really read
    assert _cycles(graph) == []


def test_physics_imports_nothing_of_fmi_and_the_master_nothing_of_motors():
    everything = {m: _imports(p, m) for m, p in _our_modules().items()}
    assert set(PHYSICS) <= set(everything)
    fmi = ("fmpy", "pythonfmu", "pythonfmu3", "fmi_layer", "cosim", "esoservo", *APPLICATION, "verify")
    for module in PHYSICS:
        bad = sorted(i for i in everything[module] if _layer(i) in fmi)
        assert not bad, f"{module} imports {bad}"
    ours = ("servo", "plant_fmu", "controller_fmu", "trajectory_fmu", "fmi_layer", "build", "esoservo",
            *APPLICATION, "verify")
    for module, imported in everything.items():
        if _layer(module) == "cosim":
            bad = sorted(i for i in imported if _layer(i) in ours)
            assert not bad, f"{module} imports {bad}"
    # base is below everything: it imports nothing of ours but itself
    for module, imported in everything.items():
        if _layer(module) == "base":
            bad = sorted(i for i in imported if i.startswith("esoservo") and _layer(i) != "base")
            assert not bad, f"{module} imports {bad}"
    # a build imports nothing of the master (function-level imports count too)
    for module, imported in everything.items():
        if _layer(module) == "build":
            bad = sorted(i for i in imported if _layer(i) in ("cosim", "runs"))
            assert not bad, f"{module} imports {bad}"
    controller = {i for m, imp in everything.items() if _layer(m) == "controller_fmu" for i in imp}
    assert not [i for i in controller if _layer(i) == "plant_fmu"]


def test_the_application_rooms_point_one_way():
    """runs (our scenarios) <- study <- tune <- report <- api; nothing of ours imports verify; the models, the
    FMU side, the master and the builds import none of them; the command line (cli.py) is the
    top and may import any."""
    everything = {m: _imports(p, m) for m, p in _our_modules().items()}
    rooms = APPLICATION + ("verify",)
    for module, imported in everything.items():
        layer = _layer(module)
        if module == "esoservo.cli":
            continue
        if layer in rooms:
            allowed = set(APPLICATION[:APPLICATION.index(layer) + 1]) if layer in APPLICATION else {layer}
        else:
            allowed = set()
        modules = {i if i in everything else i.rpartition(".")[0] for i in imported}
        bad = sorted(i for i in modules if _layer(i) in rooms and _layer(i) not in allowed)
        assert not bad, f"{module} imports {bad}"


def test_the_layer_of_a_module():
    assert _layer("esoservo.cosim.fmu") == "cosim" and _layer("esoservo.cli") == "esoservo"
    assert _layer("esoservo") == "esoservo" and _layer("fmpy.fmi2") == "fmpy"
