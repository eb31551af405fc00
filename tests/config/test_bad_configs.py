"""The corpus of malformed configs: one line naming the file, the key and what was expected.

Each file of ``tests/data/bad_configs/`` starts with two comment lines:
``# expect key: <key path>`` and ``# expect message: <words of the message>``.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from conftest import ROOT

from geoavoid.cli import main

CORPUS = ROOT / "tests" / "data" / "bad_configs"
FILES = sorted(CORPUS.glob("*.yaml"))


def _expectation(path: Path) -> tuple[str, str]:
    lines = path.read_bytes().decode("utf-8", errors="replace").splitlines()
    key = lines[0].removeprefix("# expect key:").strip()
    message = lines[1].removeprefix("# expect message:").strip()
    return key, message


def test_every_file_states_its_expectation_and_the_readme_counts_them():
    """Each file opens with its two expectation lines (a file without them would pass unchecked), and the number
    docs/reliability.md gives is the corpus's."""
    import re

    for path in FILES:
        head = path.read_bytes().decode("utf-8", errors="replace").splitlines()[:2]
        assert len(head) == 2 and head[0].startswith("# expect key:") and head[1].startswith("# expect message:"), path
        assert head[1].removeprefix("# expect message:").strip(), f"{path}: an empty expected message matches anything"
    readme = (ROOT / "docs" / "reliability.md").read_text()
    stated = re.search(r"`tests/data/bad_configs/` holds (\d+) such files", readme)
    assert stated and int(stated.group(1)) == len(FILES)


def _check(err: str, path: Path) -> None:
    key, message = _expectation(path)
    assert err.count("\n") == 1 and err.endswith("\n"), err
    assert "Traceback" not in err
    prefix = f"error: {path}: {key}: " if key else f"error: {path}: "
    assert err.startswith(prefix), err
    assert message in err, err


@pytest.mark.parametrize("path", FILES, ids=[f.stem for f in FILES])
def test_run_rejects_bad_config(path, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 2
    _check(capsys.readouterr().err, path)
    assert not out.exists()


@pytest.mark.parametrize("path", FILES, ids=[f.stem for f in FILES])
def test_compare_rejects_bad_scenario_config(path, tmp_path, capsys):
    comparison = tmp_path / "comparison.yaml"
    comparison.write_text(yaml.safe_dump({
        "scenarios": [str(path)],
        "solvers": ["daqp"],
        "controllers": [{"name": "gp", "mode": "gradient_projection", "k": 1.0}],
    }))
    out = tmp_path / "out"
    assert main(["compare", str(comparison), "--out", str(out)]) == 2
    # A scenario's own controllers are ignored by compare, but still validated.
    _check(capsys.readouterr().err, path)
    assert not out.exists()


def test_missing_and_unreadable_files(tmp_path, capsys):
    for command in ("run", "compare"):
        missing = tmp_path / "nope.yaml"
        assert main([command, str(missing)]) == 2
        assert capsys.readouterr().err == f"error: {missing}: file not found\n"
        folder = tmp_path / "folder.yaml"
        folder.mkdir(exist_ok=True)
        assert main([command, str(folder)]) == 2
        assert capsys.readouterr().err == f"error: {folder}: not a regular file; expected a YAML config file\n"


def test_a_rule_over_the_whole_config_does_not_print_the_whole_config(capsys):
    """Unique names are checked over the whole document: the error says which names repeat, and nothing more
    (it had appended "; got {'controllers': [...", the document itself, cut short)."""
    path = CORPUS / "duplicate_controller_names.yaml"
    assert main(["run", str(path), "--out", "unused"]) == 2
    assert capsys.readouterr().err == (f"error: {path}: controllers: names must be unique; "
                                       "repeated: ['minimum_norm']\n")  # fmt: skip
