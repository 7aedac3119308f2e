"""The benchmark and report scripts are run by hand, seldom: each must at least import against the
package as it is now (a name a refactor removed fails here, not minutes into a study)."""

import importlib.util
from pathlib import Path

import pytest

from conftest import ROOT

# Scripts, not the helpers they share (`_name.py`).
SCRIPTS = sorted(path for path in (ROOT / "scripts").glob("*.py") if not path.name.startswith("_"))


@pytest.mark.parametrize("script", SCRIPTS, ids=[path.name for path in SCRIPTS])
def test_the_script_imports(script: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(script.parent))  # as `python3 scripts/X.py` has it: its folder first
    spec = importlib.util.spec_from_file_location(f"script_{script.stem}", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert callable(getattr(module, "main", None)), f"{script.name} has no main()"


def test_a_study_rewrites_its_own_section_of_the_results_and_keeps_the_others(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(ROOT / "scripts"))
    from _sections import study_sections, with_section

    text = with_section("# Results\n\nthe thesis' tables\n", "pipeline_study.py", ["pipelines, first"])
    text = with_section(text, "cell_learning_study.py", ["learning in the cell"])
    text = with_section(text, "pipeline_study.py", ["pipelines, again"])
    assert text.startswith("# Results\n\nthe thesis' tables\n")
    assert "pipelines, first" not in text and text.count("pipelines, again") == 1
    assert [section.splitlines()[1] for section in study_sections(text)] == ["pipelines, again", "learning in the cell"]
