"""docs/missions.md's key reference is the generator's output, and names every mission key."""

from __future__ import annotations

import dataclasses

from autopilot import mission_reference as ref
from autopilot.control.params import GainSet


def test_docs_contain_exactly_the_generated_reference() -> None:
    text = ref.DOC_PATH.read_text(encoding="utf-8")
    assert text.count(ref.BEGIN) == 1 and text.count(ref.END) == 1
    start, end = text.index(ref.BEGIN), text.index(ref.END) + len(ref.END) + 1
    assert text[start:end] == ref.generate(), "run: python -m autopilot.mission_reference --write"
    assert ref.splice(text, ref.generate()) == text


def test_every_field_appears_in_its_section() -> None:
    generated = ref.generate()
    for section in [*ref.sections(), *ref.sections(GainSet, "gains")]:
        for f in dataclasses.fields(section.cls):
            if f.name == "source" or ref._table_type(f.type if not isinstance(f.type, str) else
                                                     ref.get_type_hints(section.cls)[f.name])[0] is not None:
                continue
            if section.header.startswith("[gains.position.") and not section.header.endswith(".x]"):
                continue
            if section.header.startswith("[gains.attitude.") and not section.header.endswith(".roll]"):
                continue
            title = "#### Top-level keys" if section.header == "top level" else f"`{section.header}`"
            block = generated[generated.index(title):]
            block = block[:block.index("\n\n", block.index("| --- |"))]
            assert f"| `{f.name}` |" in block, f"{section.header} {f.name}"


def test_sections_cover_the_mission() -> None:
    headers = {s.header for s in ref.sections()}
    for name in ("controller", "trajectory", "plant", "disturbance", "formation", "airframe", "limits", "ugv",
                 "report", "fly", "safety", "inspection", "disturbance.gust", "inspection.park"):
        assert f"[{name}]" in headers
    assert "[[vehicles]]" in headers and "[[inspection.trenches]]" in headers


def test_every_row_has_a_description() -> None:
    for line in ref.generate().splitlines():
        if line.startswith("| `"):
            cells = [c.strip() for c in line.strip("|").split(" | ")]
            assert cells[-1], line


def test_main_prints_the_reference(capsys) -> None:
    assert ref.main([]) == 0
    assert capsys.readouterr().out == ref.generate()


def test_formation_mission_reference_prints_it(capsys) -> None:
    from autopilot.cli import main

    assert main(["mission", "reference"]) == 0
    assert capsys.readouterr().out == ref.generate()
