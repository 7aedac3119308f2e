"""The sections of docs/results.md that study scripts write, each between its own markers, the
rest of the file kept as it is (scripts/reproduce_thesis.py writes the rest and keeps these)."""

import sys
from collections.abc import Sequence
from pathlib import Path

STUDIES = ("adapt_study.py", "pipeline_study.py", "cell_learning_study.py")


def markers(study: str) -> tuple[str, str]:
    return f"<!-- {study}: begin -->", f"<!-- {study}: end -->"


def with_section(text: str, study: str, lines: list[str]) -> str:
    """`text` with `study`'s section replaced by `lines` (its markers around them), or appended."""
    begin, end = markers(study)
    section = "\n".join([begin, *lines, end])
    if begin in text and end in text:
        return text[:text.index(begin)] + section + text[text.index(end) + len(end):]
    return text.rstrip("\n") + "\n\n" + section + "\n"


def study_sections(text: str) -> list[str]:
    """Every study's section that `text` holds, markers included, in STUDIES' order."""
    found = []
    for study in STUDIES:
        begin, end = markers(study)
        if begin in text and end in text:
            found.append(text[text.index(begin):text.index(end) + len(end)])
    return found


def write_section(out: Path, study: str, lines: list[str], inputs: Sequence[Path]) -> None:
    """`study`'s section of the file `out` rewritten with `lines` (the rest kept), atomically."""
    from twin.atomic import write_text_atomic

    text = out.read_text(encoding="utf-8") if out.exists() else ""
    write_text_atomic(str(out), with_section(text, study, lines), inputs)
    print(f"wrote {out}", file=sys.stderr)
