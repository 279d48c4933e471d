"""The HTML report: valid PNGs, every reference resolves inside the report, nothing online."""

from __future__ import annotations

from html.parser import HTMLParser
from pathlib import Path

from PIL import Image

from paidvit.eval.cases import CASE_KINDS
from paidvit.eval.report import slug

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
DOMAINS = ("synthetic/validation", "lightbox", "sunlamp")


class _Refs(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.refs: list[str] = []
        self.tags: set[str] = set()

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.add(tag)
        self.refs += [v for k, v in attrs if k in ("src", "href") and v]


def _parse(path: Path) -> _Refs:
    parser = _Refs()
    parser.feed(path.read_text(encoding="utf-8"))
    return parser


def test_report_references_resolve_to_valid_pngs(evaluation):
    report = evaluation / "report" / "index.html"
    parser = _parse(report)
    assert "script" not in parser.tags and "link" not in parser.tags
    assert parser.refs, "the report shows no figure"
    for ref in parser.refs:
        assert "://" not in ref and not ref.startswith("/"), ref  # offline, relative
        path = (report.parent / ref).resolve()
        assert path.is_relative_to(report.parent.resolve()) and path.is_file(), ref
        data = path.read_bytes()
        assert data.startswith(PNG_SIGNATURE) and len(data) > 5_000, ref
        with Image.open(path) as image:
            image.verify()
        with Image.open(path) as image:
            assert min(image.size) >= 200 and image.getextrema() != ((255, 255),) * 4, ref


def test_report_has_the_issue_figures(evaluation):
    refs = set(_parse(evaluation / "report" / "index.html").refs)
    expected = {
        f"figures/{name}.png" for name in ("errors_hist", "errors_cdf", "errors_vs_distance")
    }
    for domain in DOMAINS:
        expected.add(f"figures/calibration_{slug(domain)}.png")  # NLL is on in G3
        for kind in CASE_KINDS:
            expected |= {f"figures/{slug(domain)}_{kind}_overlay.png",
                         f"figures/{slug(domain)}_{kind}_maps.png"}  # fmt: skip
    assert expected <= refs
    text = (evaluation / "report" / "index.html").read_text(encoding="utf-8")
    for words in ("Results per domain", "ground truth solid", "PAUP attention", "Grad-CAM"):
        assert words in text
