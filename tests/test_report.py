"""Report rendering: the same blocks give matching Markdown and a self-contained HTML page."""

import base64

from stackguide.report.document import Bullets, Code, Document, Figure, Heading, Paragraph, Table

# a 1x1 PNG
PNG = base64.b64decode(
    "iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mNk+M9QDwADhgGAWjR9awAAAABJRU5ErkJggg==")


def test_blocks_render_to_markdown_and_self_contained_html(tmp_path):
    (tmp_path / "fig.png").write_bytes(PNG)
    doc = Document("Study").add(
        Heading("Claims"), Paragraph("Koopman `median` is **half** of <baseline>"),
        Bullets(["one", "two | three"]),
        Table(["planner", "ms"], [["koopman", "1.2"], ["a|b", "3"]], caption="Times"),
        Figure("fig.png", "Fig. 1"), Code("dvc repro"))
    md = doc.to_markdown()
    assert md.startswith("# Study\n\n## Claims\n")
    assert "| planner | ms |\n|---|---|\n| koopman | 1.2 |\n| a\\|b | 3 |" in md
    assert "![Fig. 1](fig.png)" in md and "```\ndvc repro\n```" in md
    page = doc.to_html(tmp_path)
    assert "<code>median</code> is <strong>half</strong> of &lt;baseline&gt;" in page
    assert f"data:image/png;base64,{base64.b64encode(PNG).decode()}" in page
    assert "src=\"fig.png\"" not in page  # nothing refers to files next to the page
    assert page.count("<tr>") == 3
