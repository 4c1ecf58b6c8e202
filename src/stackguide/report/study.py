"""The study's report: its sections (``report.sections``) in order, from the loaded ``Inputs``."""

from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure

from stackguide.report.document import Document
from stackguide.report.inputs import LEAD_PAPER_LIKE, LEAD_RS, Inputs, ReportConfig
from stackguide.report.sections import (
    ablation,
    claims,
    geodesic,
    headline,
    intro,
    mechanism,
    model_buys,
    multi_follower,
    no_guidance,
    paper_starts,
    peer,
    planning,
    prediction,
    random_starts,
    reproduce,
    robustness,
    table1,
    timing,
)

__all__ = ["Inputs", "ReportConfig", "build"]


def build(cfg: ReportConfig, inp: Inputs, out: Path) -> tuple[Document, dict]:
    """Write the figures into out/figures and return the document and its numbers."""
    figs = out / "figures"
    figs.mkdir(parents=True, exist_ok=True)

    def save(fig: Figure, name: str) -> str:
        fig.savefig(figs / name, dpi=110, metadata={"Software": None})
        return f"figures/{name}"

    buys = {f"{world}, {kind}": (study["results"], study["settings"]["models"]["seed"])
            for world, studies in (("paper world", inp.studies), ("cluttered world",
                                                                  inp.cluttered))
            for name, kind in ((LEAD_RS, "hard starts"), (LEAD_PAPER_LIKE, "paper-like starts"))
            for study in [studies[name]]}
    buys_blocks, buys_numbers = model_buys.section(buys, inp.bounds)
    sections = [headline.section(inp, cfg, save), (buys_blocks, {"model_buys": buys_numbers}),
                mechanism.section(inp, cfg), claims.section(inp, cfg), table1.section(inp),
                prediction.section(inp, save), paper_starts.section(inp, cfg, save),
                (planning.section(inp, cfg, save, figs), {}), timing.section(inp, cfg),
                peer.section(inp),
                random_starts.section(inp, cfg, save), no_guidance.section(inp),
                robustness.section(inp), multi_follower.section(inp, cfg, save, figs),
                geodesic.section(inp, cfg, save), ablation.section(inp),
                (reproduce.section(), {})]
    numbers: dict = {"profile": cfg.profile}
    for _, recorded in sections:
        numbers.update(recorded)
    doc = Document("Stackelberg-Koopman trajectory guidance: the study")
    doc.add(*intro.section(inp, cfg, numbers))
    for blocks, _ in sections:
        doc.add(*blocks)
    return doc, numbers
