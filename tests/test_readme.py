"""The README's examples run as written and print what it says."""

from __future__ import annotations

import re

import pytest
from conftest import ROOT


def _documentation() -> str:
    """The README and every page of docs/ it sends a reader to, one after the other."""
    return "\n".join(p.read_text() for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))])


@pytest.mark.slow
def test_readme_python_examples_run(monkeypatch, capsys):
    """Every python block of the README and docs/ runs and prints what its comments say: the QP step's status and active
    rows, the run folder's files, a solver back end and a row form registered (the registries restored after)."""
    from geoavoid import solvers
    from geoavoid.limits.distance_rows import ROW_FORMS

    monkeypatch.chdir(ROOT)
    monkeypatch.setattr(solvers, "REGISTRY", dict(solvers.REGISTRY))  # the example's back end stays in this test
    forms = dict(ROW_FORMS)
    text = _documentation()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    outputs = []
    try:
        for block in blocks:
            exec(compile(block, "README.md", "exec"), {})
            outputs.append(capsys.readouterr().out)
        assert "exp_barrier" in ROW_FORMS and not ROW_FORMS["exp_barrier"].code >= 0
    finally:
        ROW_FORMS.clear()
        ROW_FORMS.update(forms)  # the example's row form stays in this test
    library = next(out for block, out in zip(blocks, outputs, strict=True) if "FusedStackStep" in block)
    assert re.search(r"\] ok \('upper_arm-sphere', 'forearm-sphere'\)\n", library), library
    folder = next(out for block, out in zip(blocks, outputs, strict=True) if "write_run" in block)
    assert all(f"'{name}'" in folder for name in ("summary.json", "manifest.json", "config.resolved.yaml"))
    assert "my_quadprog" in solvers.REGISTRY and "my_quadprog" in solvers.installed_solvers()


def test_readme_table_is_what_the_paper_run_prints(paper_cli_run):
    """The table under "What the paper run gives" is, line for line, what `geoavoid run` prints."""
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## What the paper run gives") :]
    block = re.search(r"```\n(controller .*?)```", section, flags=re.S).group(1).strip().splitlines()
    printed = paper_cli_run.stdout.splitlines()
    assert len(block) >= 3 and printed[: len(block)] == block


def test_readme_yaml_blocks_are_valid_configs(tmp_path):
    """Every complete config the README and docs/ show (a block with robot, task, potential and controllers) loads."""
    import yaml

    from geoavoid.config import load_config

    text = _documentation()
    checked = 0
    paper = (ROOT / "configs" / "paper_simulation.yaml").read_text()
    for block in re.findall(r"```yaml\n(.*?)```", text, flags=re.S):
        if block.startswith("controllers:"):  # a controllers block: in the paper config, in place of its own
            data = yaml.safe_load(paper)
            data["controllers"] = yaml.safe_load(block)["controllers"]
            block = yaml.safe_dump(data)
        if all(f"\n{key}:" in "\n" + block for key in ("robot", "task", "potential", "controllers")):
            path = tmp_path / f"readme_{checked}.yaml"
            path.write_text(block.replace("      # ...\n", ""))
            checked += 1
            try:
                load_config(path)
            except Exception as err:  # noqa: BLE001 - report which block
                raise AssertionError(f"README yaml block {checked} does not load: {err}") from err
    assert checked >= 2


def _models_under(*roots: type) -> list[type]:
    """Every pydantic model reachable from ``roots`` through field annotations (unions, lists, dicts, Annotated)."""
    import typing

    from pydantic import BaseModel

    found: list[type] = []

    def annotation(ann: object) -> None:
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            model(ann)
        for arg in typing.get_args(ann):
            annotation(arg)

    def model(m: type) -> None:
        if m in found:
            return
        found.append(m)
        for f in m.model_fields.values():
            annotation(f.annotation)

    for root in roots:
        model(root)
    return found


def test_every_config_key_is_in_the_configuration_reference():
    """docs/configuration.md names every key of every config model, found from the root configs through the schema
    (every registered shape, task kind and controller mode included)."""
    from geoavoid.config import ExperimentConfig
    from geoavoid.studies.comparison import ComparisonConfig
    from geoavoid.studies.sweep_config import SweepConfig

    models = _models_under(ExperimentConfig, ComparisonConfig, SweepConfig)
    assert len(models) >= 35, [m.__name__ for m in models]  # the walk reaches into the unions
    text = (ROOT / "docs" / "configuration.md").read_text()
    missing = [f"{m.__name__}.{name}" for m in models for name in m.model_fields
               if not re.search(rf"[`.{{]{name}[`.:]", text)]
    assert missing == []


def test_every_figure_of_the_docs_is_redrawn_by_the_figures_script():
    """Each picture in docs/, and each one the README and docs/ show, is one that experiments/doc_figures.py
    redraws from a shipped config (or a timing record it names): running it leaves none from older code."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("doc_figures", ROOT / "experiments" / "doc_figures.py")
    figures = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(figures)
    redrawn = {name for name, _, _ in figures.FIGURES} | set(figures.TIMING_RECORDS)
    shown = {m.rsplit("/", 1)[-1] for m in re.findall(r"\]\(([\w/.]+\.png)\)", _documentation())}
    present = {p.name for p in (ROOT / "docs").glob("*.png")}
    assert shown <= present and present - redrawn == set(), (shown - present, present - redrawn)
    for name, command, _ in figures.FIGURES:
        assert (ROOT / command[1]).is_file(), (name, command)


@pytest.mark.parametrize(("name", "count"), [("performance.md", 3), ("wholebody.md", 2)])
def test_the_performance_tables_are_those_of_the_documented_run(name, count):
    """docs/performance.md's and docs/wholebody.md's marked tables are what experiments/performance_tables.py
    writes from docs/benchmark.json: no figure there is typed by hand or left from another run."""
    import importlib.util
    import json

    spec = importlib.util.spec_from_file_location("performance_tables", ROOT / "experiments" / "performance_tables.py")
    tables = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tables)
    page = (ROOT / "docs" / name).read_text()
    run = json.loads((ROOT / "docs" / "benchmark.json").read_text())
    assert page.count("<!-- table:") == len(tables.PAGES[name]) == count
    assert tables.fill(page, run, ROOT / "docs" / "benchmark.json", tables.PAGES[name]) == page


def test_the_readme_speed_figures_are_those_of_the_documented_benchmark_run():
    """The README's Pink ratios are docs/benchmark.json's (a refreshed benchmark that left them stale failed
    nothing: the README said 12.62x while the documented run said 12.03x)."""
    import json

    ratios = json.loads((ROOT / "docs" / "benchmark.json").read_text())["ratios"]
    text = " ".join((ROOT / "README.md").read_text().split())
    found = re.search(r"Pink's step costs ([0-9.]+)x geoavoid's QP with rows on the same robot and sphere, and "
                      r"([0-9.]+)x its QP cascade on Talos", text)  # fmt: skip
    assert found, "the README's speed line changed: update this test with it"
    assert float(found.group(1)) == round(ratios["pink_over_qp"], 1)
    assert float(found.group(2)) == round(ratios["wholebody_pink_over_qp"])
