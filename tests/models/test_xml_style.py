"""MJCF house style: 2-space indents and Menagerie's top-level element order.

The checker is deliberately small and line based: it knows the nesting depth from the tags
seen so far and demands that every line starting a tag be indented by two spaces per level,
that a wrapped tag's continuation lines be indented two more than the tag, and that the
children of ``<mujoco>`` come in the canonical order.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET

import pytest

from models_xml import ROBOTS, robot_xml, scene_xml

TOP_LEVEL_ORDER: tuple[str, ...] = (
    "include",
    "compiler",
    "option",
    "size",
    "statistic",
    "visual",
    "default",
    "asset",
    "worldbody",
    "contact",
    "equality",
    "tendon",
    "actuator",
    "sensor",
    "keyframe",
)
_OPEN = re.compile(r"<(?![/!?])")
_CLOSE = re.compile(r"</|/>")


def style_errors(text: str) -> list[str]:
    """Style problems of an MJCF document, as ``"line N: ..."`` strings (empty = clean)."""
    errors: list[str] = []
    depth = 0
    in_tag = False  # inside a tag wrapped over several lines
    for n, line in enumerate(text.splitlines(), start=1):
        if line != line.rstrip():
            errors.append(f"line {n}: trailing whitespace")
        body = line.lstrip(" ")
        indent = len(line) - len(body)
        if body.startswith("\t") or "\t" in line[:indent]:
            errors.append(f"line {n}: tab in indentation")
        if not body:
            continue
        if in_tag:
            if indent != 2 * depth:
                errors.append(f"line {n}: continuation indented {indent}, expected {2 * depth}")
        elif body.startswith("<"):
            expected = 2 * (depth - 1) if body.startswith("</") else 2 * depth
            if indent != expected:
                errors.append(f"line {n}: indented {indent}, expected {expected}")
        depth += len(_OPEN.findall(body)) - len(_CLOSE.findall(body))
        # A line that opens a tag without finishing it leaves us inside the tag.
        last_lt, last_gt = body.rfind("<"), body.rfind(">")
        if last_lt > last_gt:
            in_tag = True
        elif in_tag and last_gt >= 0:
            in_tag = False
    if depth != 0:
        errors.append(f"unbalanced tags: depth {depth} at end of file")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        return [*errors, f"not well-formed XML: {exc}"]
    if root.tag != "mujoco":
        errors.append(f"root element is <{root.tag}>, expected <mujoco>")
    rank = -1
    for child in root:
        tag = str(child.tag)
        if tag not in TOP_LEVEL_ORDER:
            errors.append(f"unexpected top-level element <{tag}>")
            continue
        r = TOP_LEVEL_ORDER.index(tag)
        if r < rank:
            errors.append(f"<{tag}> after <{TOP_LEVEL_ORDER[rank]}>: order is {TOP_LEVEL_ORDER}")
        rank = max(rank, r)
    return errors


GOOD = """<mujoco model="ok">
  <compiler angle="radian"/>
  <default>
    <default class="a">
      <geom group="2"/>
    </default>
  </default>
  <worldbody>
    <body name="b">
      <geom name="g" type="box" size="0.1 0.1 0.1"
        pos="0 0 1"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="m" joint="j"/>
  </actuator>
</mujoco>
"""


def test_checker_accepts_good_snippet() -> None:
    assert style_errors(GOOD) == []


@pytest.mark.parametrize(
    ("bad", "message"),
    [
        (GOOD.replace('    <body name="b">', '   <body name="b">'),
         "line 9: indented 3, expected 4"),
        (GOOD.replace('      <geom group="2"/>', '    <geom group="2"/>'),
         "line 5: indented 4, expected 6"),
        (GOOD.replace('        pos="0 0 1"/>', '      pos="0 0 1"/>'),
         "line 11: continuation indented 6, expected 8"),
        (GOOD.replace("  <compiler", "\t<compiler"), "line 2: tab in indentation"),
        (GOOD.replace('<compiler angle="radian"/>', '<compiler angle="radian"/> '),
         "line 2: trailing whitespace"),
        (GOOD.replace('  <compiler angle="radian"/>\n', "").replace(
            "  <actuator>", '  <compiler angle="radian"/>\n  <actuator>'),
         "<compiler> after <worldbody>"),
        (GOOD.replace("  <worldbody>", "  <keyframe/>\n  <worldbody>"),
         "<worldbody> after <keyframe>"),
        (GOOD.replace("    </body>\n", ""), "not well-formed XML"),
    ],
)
def test_checker_flags_bad_snippets(bad: str, message: str) -> None:
    errors = style_errors(bad)
    assert any(message in e for e in errors), errors


@pytest.mark.parametrize("robot", ROBOTS)
def test_shipped_models_follow_house_style(robot: str) -> None:
    for path in (robot_xml(robot), scene_xml(robot)):
        errors = style_errors(path.read_text(encoding="utf-8"))
        assert not errors, f"{path}:\n" + "\n".join(errors)
