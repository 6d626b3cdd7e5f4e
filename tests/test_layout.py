"""The design card's top level: plant_fmu/, controller_fmu/, trajectory_fmu/ and scenarios/ beside
esoservo/, mapped into the one import name by pyproject.toml. The packages listed there are every
package folder of the checkout (setuptools does not discover mapped ones), each model of the
registry has its folder mapped and its C port shipped, and the installed (here: editable) package
imports every one of them from the checkout's folders. test_wheel.py checks the same of the wheel."""
import importlib
import tomllib
from pathlib import Path

from esoservo.base import paths
from esoservo import registry
from layout import PACKAGE_DIR, PACKAGES, REPO, folder_of, roots


def test_the_top_level_is_the_design_cards():
    top = {p.name for p in REPO.iterdir() if not p.name.startswith(".")}
    assert {"pyproject.toml", "fmus", "plant_fmu", "controller_fmu", "scenarios", "tests"} <= top
    assert {"trajectory_fmu", "esoservo"} <= top
    # a model's Python and its C port in one folder, never under esoservo/
    for model in registry.MODELS.values():
        assert not (REPO / "esoservo" / model.package).exists(), model.package
        assert (REPO / model.package / "c").is_dir() and (REPO / model.package / "interface.py").is_file()


def test_the_package_list_is_every_package_folder():
    on_disk = {f"{package}.{'.'.join(p.parent.relative_to(folder).parts)}".rstrip(".")
               for package, folder in roots().items() for p in folder.rglob("__init__.py")}
    assert set(PACKAGES) == on_disk, (sorted(set(PACKAGES) - on_disk), sorted(on_disk - set(PACKAGES)))
    assert len(PACKAGES) == len(set(PACKAGES))


def test_every_model_and_the_scenarios_are_mapped_with_their_c_files_shipped():
    mapped = {name.removeprefix("esoservo.") for name in PACKAGE_DIR}
    assert mapped == {m.package for m in registry.MODELS.values()} | {"scenarios"}
    data = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    for model in registry.MODELS.values():
        assert set(data[f"esoservo.{model.package}"]) >= {"c/*.c", "c/*.h"}, model.package
        for source in model.c_sources:
            package = source.partition("/")[0]
            assert f"esoservo.{package}" in data, source


def test_every_package_imports_from_its_checkout_folder():
    for package in PACKAGES:
        module = importlib.import_module(package)
        assert folder_of(package).samefile(module.__path__[0]), package
        assert (module.__doc__ or "").strip(), f"{package} says nowhere what its job is"
    assert paths.SCENARIOS.samefile(REPO / "scenarios")
    assert paths.package_folder("plant_fmu").samefile(REPO / "plant_fmu")


def test_a_shipped_scenario_names_the_checkouts_fmus_folder(fmus):
    """The card's point: from the checkout, scenarios/X.toml's ../fmus/ is the checkout's fmus/
    (the master asks for exactly those files; here they are answered by the session's builds,
    since tests never build into the repository)."""
    from esoservo.cosim import load_scenario
    asked = []

    def locate(path):
        asked.append(Path(path).resolve())
        return str(fmus[Path(path).stem])

    scenario = load_scenario(REPO / "scenarios" / "case1_ofceso.toml", locate_fmu=locate)
    assert sorted(asked) == sorted((REPO / "fmus" / f"{m}.fmu").resolve() for m in registry.MODELS)
    assert scenario is not None
