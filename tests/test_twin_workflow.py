"""Reading draw.io workflows: the drawing variants diagrams.net writes, and bad input."""

import json
import os
import re
import time

import pytest
from lxml import etree

from conftest import SHAKER
from twin.drawing import DrawingSpec, PanelSpec, compress, drawio_file, model_xml
from scheduler.cli import build_parser, main
from twin.mdp import compile_workflow
from twin.workflow import read_workflow


def small_spec(agents=("YuMiR", "YuMiL", "Human")) -> DrawingSpec:
    """Two independent branches (one with two connected alternatives) joined by a final panel."""
    spec = DrawingSpec(sub_agents=agents)
    spec.objects += [("cap", "Cap", 0, 0), ("cup", "Cup", 0, 200)]
    r, l, h = agents[0], agents[1], agents[2:]
    spec.panels += [
        PanelSpec("p1", "Place_Cap", {r, *h}, 200, 0),
        PanelSpec("p2", "Press_Cap", {r, l}, 400, 0),
        PanelSpec("p2b", "Press_Cap_Human", set(h), 400, 100),
        PanelSpec("q1", "Place_Cup", {l, *h}, 200, 200),
        PanelSpec("j", "Screw", set(h), 600, 100),
    ]
    spec.arrows += [("cap", "p1"), ("cup", "q1"), ("p1", "p2"), ("p1", "p2b"), ("p2", "j"),
                    ("p2b", "j"), ("q1", "j")]
    spec.connectors += [("p2", "p2b")]
    return spec


def mdp_json(path) -> dict:
    data = compile_workflow(path).to_json()
    data.pop("workflow")
    data.pop("page")
    return data


@pytest.mark.parametrize("options", [
    {"compressed": True},
    {"html_labels": True},
    {"circles_as_children": False},
    {"wrap_in_user_objects": True},
    {"compressed": True, "html_labels": True, "circles_as_children": False, "wrap_in_user_objects": True},
])
def test_drawing_variants_compile_to_the_same_mdp(write_file, options):
    plain = write_file("plain.drawio", drawio_file(small_spec()))
    variant = write_file("variant.drawio", drawio_file(small_spec(), **options))
    assert mdp_json(variant) == mdp_json(plain)


def test_small_workflow_structure(write_file):
    mdp = compile_workflow(write_file("small.drawio", drawio_file(small_spec())))
    assert mdp.sub_agents == ("YuMiR", "YuMiL", "Human")
    assert mdp.branches == 2
    # cap branch: start, Place_Cap, Press_Cap|Press_Cap_Human; cup branch: start, Place_Cup; then Screw.
    assert mdp.n_states == 3 * 2 + 1
    vectors = {mdp.action_vector(a) for a in range(mdp.n_actions)}
    assert ("Press_Cap", "Press_Cap", "Place_Cup") in vectors  # the human works the other branch
    assert ("Press_Cap", "Press_Cap", "Wait") in vectors  # bimanual
    assert ("Press_Cap", "Wait", "Wait") not in vectors  # never one arm of a bimanual sub-action
    assert ("Place_Cap", "Place_Cup", "Wait") in vectors
    assert [v for v in vectors if "Screw" in v] == [("Wait", "Wait", "Screw")]  # a join goes alone
    assert not [v for v in vectors if "Place_Cap" in v and "Press_Cap_Human" in v]  # one per branch


def test_compressed_shaker_reads_like_the_plain_one(write_file):
    root = etree.parse(str(SHAKER)).getroot()
    model = etree.tostring(root.find("diagram/mxGraphModel"), encoding="unicode")
    compressed = write_file("shaker.drawio", f'<mxfile><diagram name="p">{compress(model)}</diagram></mxfile>')
    assert mdp_json(compressed) == mdp_json(SHAKER)


def test_four_sub_agents_compile_to_four_vectors(write_file):
    agents = ("YuMiR", "YuMiL", "Human1", "Human2")
    mdp = compile_workflow(write_file("four.drawio", drawio_file(small_spec(agents))))
    assert mdp.sub_agents == agents
    assert mdp.action_table.shape[1] == 4
    vectors = {mdp.action_vector(a) for a in range(mdp.n_actions)}
    assert ("Wait", "Wait", "Place_Cap", "Place_Cup") in vectors  # two humans, two branches
    assert ("Wait", "Wait", "Place_Cap", "Place_Cap") not in vectors


def test_sub_agents_come_from_the_circles(write_file):
    workflow = read_workflow(write_file("w.drawio", drawio_file(small_spec(("ArmR", "ArmL", "Op")))))
    assert workflow.sub_agents == ("ArmR", "ArmL", "Op")
    assert {p.name for p in workflow.panels} == {"Place_Cap", "Press_Cap", "Press_Cap_Human",
                                                 "Place_Cup", "Screw"}


def _edit(spec: DrawingSpec, **changes) -> str:
    for key, value in changes.items():
        setattr(spec, key, value)
    return drawio_file(spec)


def _with_panel(spec, pid, **fields):
    spec.panels = [PanelSpec(**{**vars(p), **fields}) if p.id == pid else p for p in spec.panels]
    return spec


BOMB = ('<?xml version="1.0"?><!DOCTYPE lolz [<!ENTITY lol "lol">'
        + "".join(f'<!ENTITY lol{i} "{("&lol%s;" % (i - 1 if i > 1 else "")) * 10}">' for i in range(1, 10))
        + ']><mxfile><diagram name="x">&lol9;</diagram></mxfile>')


def bad_inputs(tmp_path):
    secret = tmp_path / "secret.txt"
    secret.write_text("TOP-SECRET-CONTENT")
    spec = small_spec
    cases = {
        "malformed": ("<mxfile><diagram name='x'><mxGraphModel><root></mxfile>", r"not well-formed"),
        "truncated": (SHAKER.read_text()[: len(SHAKER.read_text()) // 2], r"not well-formed"),
        "not drawio": ("<svg xmlns='http://www.w3.org/2000/svg'></svg>", r"not a draw\.io file"),
        "cycle": (_edit(spec(), arrows=spec().arrows + [("j", "p1")]), r"cycle: panel '\w+' \(cell \w+\)"),
        "arrow to nowhere": (_edit(spec(), arrows=spec().arrows + [("q1", "ghost")]),
                             r"arrow arrow-7: arrow target 'ghost' does not exist"),
        "connector from nowhere": (_edit(spec(), connectors=[("ghost", "p2b")]),
                                   r"connector connector-0: connector source 'ghost' does not exist"),
        "nothing selected": (drawio_file(_with_panel(spec(), "q1", selected=set())),
                             r"panel 'Place_Cup' \(cell q1\): no sub-agent is selected"),
        "object with input": (_edit(spec(), arrows=spec().arrows + [("p1", "cup")]),
                              r"object 'Cup' \(cell cup\): an object has only outgoing arrows"),
        "panel without object": (_edit(spec(), arrows=[a for a in spec().arrows if a != ("cup", "q1")]),
                                 r"panel 'Place_Cup' \(cell q1\): no object leads to this panel"),
        "external entity": (f'<?xml version="1.0"?><!DOCTYPE m [<!ENTITY x SYSTEM "file://{secret}">]>'
                            '<mxfile><diagram name="x">&x;</diagram></mxfile>', r"DOCTYPE"),
        "entity bomb": (BOMB, r"DOCTYPE"),
        "not a zip": ('<mxfile><diagram name="p1">bm90IGRlZmxhdGU=</diagram></mxfile>',
                      r"diagram 'p1': compressed content cannot be decoded"),
        "connector to itself": (_edit(spec(), connectors=[("p2", "p2")]),
                                r"connector connector-0: connector from a panel to itself"),
        "panel named Wait": (drawio_file(_with_panel(spec(), "q1", name="Wait")),
                             r"panel 'Wait' \(cell q1\): 'Wait' is reserved"),
        "duplicate cell id": (drawio_file(spec()).replace('id="q1-YuMiR"', 'id="p1"'),
                              r"duplicate cell id 'p1'"),
        "parent cycle": (_nested_panel_drawing(3).replace('id="g0" vertex="1" parent="1"',
                                                          'id="g0" vertex="1" parent="g2"'),
                         r"cell g\d: cell parents form a cycle"),
    }
    return cases, secret


CASES = ["malformed", "truncated", "not drawio", "cycle", "arrow to nowhere", "connector from nowhere",
         "nothing selected", "object with input", "panel without object", "external entity",
         "entity bomb", "not a zip", "parent cycle", "connector to itself", "panel named Wait",
         "duplicate cell id"]


@pytest.mark.parametrize("case", CASES)
def test_bad_workflow_is_one_line_naming_file_and_element(case, tmp_path, capsys):
    cases, secret = bad_inputs(tmp_path)
    text, expected = cases[case]
    path = tmp_path / "bad.drawio"
    path.write_text(text)
    build_parser()  # the sub-commands' imports (rerun, mujoco) are not the time under test
    started = time.perf_counter()
    code = main(["compile", str(path)])
    elapsed = time.perf_counter() - started
    out, err = capsys.readouterr()
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1 and "Traceback" not in err
    assert str(path) in err
    assert re.search(expected, err), err
    assert "TOP-SECRET" not in err
    assert elapsed < 1.0


def test_missing_file_is_one_line(tmp_path, capsys):
    assert main(["compile", str(tmp_path / "absent.drawio")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "absent.drawio" in err


def test_compile_json_counts_and_mdp_file(tmp_path, capsys):
    out_file = tmp_path / "mdp.json"
    out_file.write_text("previous")
    assert main(["compile", str(SHAKER), "--json", "--out", str(out_file)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert {k: summary[k] for k in ("states", "actions", "state_action_pairs", "branches")} == \
        {"states": 58, "actions": 82, "state_action_pairs": 329, "branches": 2}
    assert summary["sub_agents"] == ["YuMiR", "YuMiL", "Human"]
    full = json.loads(out_file.read_text())
    assert len(full["transitions"]) == 329 and len(full["action_vectors"]) == 82
    assert [p.name for p in tmp_path.iterdir()] == ["mdp.json"]  # no temporary file left behind


def test_failed_compile_leaves_existing_output_untouched(tmp_path, capsys):
    out_file = tmp_path / "mdp.json"
    out_file.write_text("previous")
    bad = tmp_path / "bad.drawio"
    bad.write_text("<mxfile>")
    assert main(["compile", str(bad), "--out", str(out_file)]) == 2
    assert out_file.read_text() == "previous"


def test_written_mdp_file_gets_the_usual_permissions(tmp_path, capsys):
    out_file = tmp_path / "new" / "mdp.json"
    assert main(["compile", str(SHAKER), "--out", str(out_file)]) == 0
    umask = os.umask(0)
    os.umask(umask)
    assert out_file.stat().st_mode & 0o777 == 0o666 & ~umask


def _nested_panel_drawing(depth: int) -> str:
    """A panel inside `depth` nested groups, each 1 to the right of its parent, cells listed child
    first; its loose circle sits where the panel's absolute geometry puts it."""
    groups = [f'<mxCell id="g{n}" vertex="1" parent="{f"g{n - 1}" if n else "1"}" style="group;">'
              f'<mxGeometry x="1" y="0" width="0" height="0" as="geometry"/></mxCell>' for n in range(depth)]
    cells = [
        '<mxCell id="c" value="Op" vertex="1" parent="1" style="ellipse;fillColor=#f8cecc;">'
        f'<mxGeometry x="{depth + 50}" y="40" width="20" height="20" as="geometry"/></mxCell>',
        f'<mxCell id="p" value="Press" vertex="1" parent="g{depth - 1}" style="rounded=0;">'
        '<mxGeometry x="0" y="0" width="100" height="80" as="geometry"/></mxCell>',
        *reversed(groups),
        '<mxCell id="o" value="Piece" vertex="1" parent="1" style="rounded=1;">'
        '<mxGeometry x="-300" y="0" width="100" height="40" as="geometry"/></mxCell>',
        '<mxCell id="e" edge="1" parent="1" source="o" target="p" style=""/>',
        '<mxCell id="1" parent="0"/>', '<mxCell id="0"/>',
    ]
    return f'<mxfile><diagram name="p"><mxGraphModel><root>{"".join(cells)}</root></mxGraphModel></diagram></mxfile>'


def test_deep_parent_chains_listed_child_first_resolve(write_file):
    workflow = read_workflow(write_file("deep.drawio", _nested_panel_drawing(2000)))
    assert [(p.name, p.selected) for p in workflow.panels] == [("Press", ("Op",))]
    assert compile_workflow(workflow.path).n_states == 2


@pytest.mark.parametrize("encoding, declared", [("utf-16", "UTF-16"), ("utf-16-le", "UTF-16LE"),
                                               ("utf-16-be", "UTF-16BE"), ("utf-32", "UTF-32"),
                                               ("latin-1", "ISO-8859-1")])
@pytest.mark.parametrize("compressed", [False, True])
def test_doctype_is_refused_in_any_encoding(encoding, declared, compressed, tmp_path, capsys):
    """An internal entity would otherwise be expanded into a label."""
    doctype = '<!DOCTYPE mxGraphModel [<!ENTITY n "Injected_Name">]>'
    model = doctype + model_xml(small_spec()).replace('value="Place_Cup"', 'value="&n;"')
    if compressed:  # the DOCTYPE is inside the compressed diagram; the file itself is plain
        model = f'<mxfile><diagram name="p">{compress(model)}</diagram></mxfile>'
    else:
        model = f'<mxfile><diagram name="p">{model.replace(doctype, "")}</diagram></mxfile>'
        model = doctype.replace("mxGraphModel", "mxfile") + model
    path = tmp_path / "encoded.drawio"
    path.write_bytes(f'<?xml version="1.0" encoding="{declared}"?>{model}'.encode(encoding))
    assert main(["compile", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(path) in err and "DOCTYPE" in err
    assert "Injected" not in err


def _pages(*names: str) -> str:
    """A multi-page file: page n holds small_spec with its final panel renamed Screw_<n>."""
    pages = "".join(f'<diagram id="d{n}" name="{name}">'
                    f'{model_xml(_with_panel(small_spec(), "j", name=f"Screw_{n}"))}</diagram>'
                    for n, name in enumerate(names, start=1))
    return f"<mxfile>{pages}</mxfile>"


def test_first_page_is_read_and_the_others_are_named_on_stderr(write_file, capsys):
    path = write_file("pages.drawio", _pages("Main", "Draft", "Old"))
    assert main(["compile", str(path), "--json"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["page"] == "Main"
    assert err.count("\n") == 1
    assert "read page 'Main'" in err and "'Draft', 'Old'" in err and "--page" in err
    assert "Screw_1" in compile_workflow(path).sub_actions


@pytest.mark.parametrize("page, final", [("Draft", "Screw_2"), ("3", "Screw_3"), ("1", "Screw_1")])
def test_page_option_chooses_a_page_by_name_or_number(write_file, capsys, page, final):
    path = write_file("pages.drawio", _pages("Main", "Draft", "Old"))
    assert final in compile_workflow(path, page=page).sub_actions
    assert main(["compile", str(path), "--page", page]) == 0
    assert capsys.readouterr().err == ""


def test_unknown_page_is_one_line_listing_the_pages(write_file, capsys):
    path = write_file("pages.drawio", _pages("Main", "Draft"))
    assert main(["compile", str(path), "--page", "Final"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no page 'Final'; the pages are 1 'Main', 2 'Draft'" in err
