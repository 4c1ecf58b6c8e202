"""Section "Beyond the paper: ablation koopman vs koopman_paper", from metrics/ablation.csv."""

from __future__ import annotations

from stackguide.report.document import Heading, Paragraph, Table
from stackguide.report.formatting import num
from stackguide.report.inputs import Inputs


def _cell(v: object) -> str:
    return num(v) if isinstance(v, float) else str(v)


def section(inp: Inputs) -> tuple[list, dict]:
    """The fast Koopman preset against the authors' protocol: the table; the numbers, its rows."""
    ab = inp.ablation
    blocks = [Heading("Beyond the paper: ablation koopman vs koopman_paper"), Paragraph(
        "The fast preset (state-space rollout loss, least-squares initial A, B, full-batch "
        "L-BFGS) against the authors' protocol (lifted one-step loss, SGD, 1000 epochs), same "
        "data, architecture and seeds. Source: `metrics/ablation.csv` (stage `ablation`)."),
        Table(list(ab.columns), [[_cell(v) for v in row] for row in ab.itertuples(index=False)])]
    return blocks, {"ablation": ab.to_dict(orient="records")}
