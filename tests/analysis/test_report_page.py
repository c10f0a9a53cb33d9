"""The report's page: a template apart from the code, every value escaped unless the code marks it safe."""

from __future__ import annotations

from analysis.report import TEMPLATES, _readme_assumptions


def test_the_tables_escape_their_cells():
    macro = TEMPLATES.get_template("macros.html").module.table
    html = str(macro(["a <b>"], [["x & y", "<script>"]]))
    assert "<th>a &lt;b&gt;</th>" in html and "<td>x &amp; y</td><td>&lt;script&gt;</td>" in html


def test_the_assumptions_come_from_the_readme_with_their_emphasis():
    items = _readme_assumptions()
    assert len(items) >= 5  # the README numbers each assumption and departure
    assert any("<b>" in item for item in items) and not any("**" in item for item in items)
