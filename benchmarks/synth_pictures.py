"""Draw the pictures of docs/synth.md: the three domains, and each HIL mechanism off/on.

Usage::

    .venv/bin/python benchmarks/synth_pictures.py [--out docs/images] [--size 960x600]
        [--candidates 24]

``synth_domains.jpg``: the same corridor poses rendered in the synthetic, lightbox and
sunlamp domains. ``synth_mech_<name>.jpg``: for each entry of
:data:`paidvit.synth.mechanisms.MECHANISMS`, one image of its domain rendered without
and with the mechanism (same pose, same generator, everything else unchanged); the
pose is the one among ``--candidates`` seeded corridor poses where the mechanism moves
its statistic most (with a visibly lit target; the foil is shown on full-SO(3) poses,
which the corridor's panel-first views hide). Deterministic for a machine (the
renderer's rasteriser decides the last bits); not a benchmark, it lives here to share
the scripts' conventions.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from common import REPO_ROOT

JPEG_QUALITY = 88
PANEL_PX = 300
"""Side of a square crop panel; full frames are PANEL_PX · 16/10 wide."""
VIEWS = {"vignetting": "frame", "lens flare": "frame", "halo and glare": "frame",
         "defocus": "detail", "foil crinkles": "detail", "noise model": "detail"}  # fmt: skip
"""How a mechanism is shown: the whole frame (it acts away from the target), a 1:1 detail
of the target (pixel-scale effects) or, by default, the target's box."""
UNIFORM_POSES = {"foil crinkles"}
"""Mechanisms shown on a full-SO(3) pose (the corridor hides the body's foil under the panel)."""
MIN_FOREGROUND_GREY = 20.0
"""Candidate pictures need a visibly lit target (mean grey level of the spacecraft)."""


def _renderers(size: tuple[int, int]):
    from paidvit.synth import TangoRenderer, speedplus_camera

    camera = speedplus_camera(size)
    domains = ("synthetic", "lightbox", "sunlamp")
    return camera, {d: TangoRenderer(camera=camera, domain=d) for d in domains}


def _pose(seed: int, camera, uniform: bool = False):
    from paidvit.synth import CorridorPoseSampler, UniformPoseSampler

    sampler = UniformPoseSampler(distance_m=(3.0, 6.0)) if uniform else CorridorPoseSampler()
    return sampler.sample(np.random.default_rng(seed), camera)


def _crop(image: np.ndarray, mask: np.ndarray, view: str) -> np.ndarray:
    """A panel: the whole frame, a 1:1 detail or a square around the target (1.3× its box)."""
    if view == "frame":
        width = round(PANEL_PX * 1.6)
        return cv2.resize(image, (width, PANEL_PX), interpolation=cv2.INTER_AREA)
    ys, xs = np.nonzero(mask)
    cx, cy = (xs.min() + xs.max()) // 2, (ys.min() + ys.max()) // 2
    if view == "detail":
        half = PANEL_PX // 2
    else:
        half = int(0.65 * max(xs.max() - xs.min(), ys.max() - ys.min())) + 4
    padded = cv2.copyMakeBorder(image, half, half, half, half, cv2.BORDER_CONSTANT,
                                value=int(np.median(image)))  # fmt: skip
    square = padded[cy : cy + 2 * half, cx : cx + 2 * half]
    return cv2.resize(square, (PANEL_PX, PANEL_PX), interpolation=cv2.INTER_AREA)


def _label(panel: np.ndarray, text: str) -> np.ndarray:
    out = cv2.cvtColor(panel, cv2.COLOR_GRAY2BGR)
    (w, h), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.55, 1)
    cv2.rectangle(out, (0, 0), (w + 12, h + 14), (0, 0, 0), -1)
    cv2.putText(out, text, (6, h + 6), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (80, 230, 255), 1,
                cv2.LINE_AA)  # fmt: skip
    return out


def _pair(renderer, R, t, sample, mech, look_seed: int):
    on = renderer.render_with(R, t, sample, np.random.default_rng(look_seed))
    off = renderer.render_with(R, t, mech.without(sample), np.random.default_rng(look_seed))
    return off, on


def draw_mechanism(mech, camera, renderers, candidates: int) -> np.ndarray:
    """The without | with picture of one mechanism (BGR)."""
    from paidvit.synth import sample_domain
    from paidvit.synth.mechanisms import foreground_mean

    renderer, best = renderers[mech.domain], None
    for seed in range(candidates):
        R, t = _pose(seed, camera, uniform=mech.name in UNIFORM_POSES)
        sample = sample_domain(mech.domain, np.random.default_rng(1000 + seed))
        off, on = _pair(renderer, R, t, sample, mech, 2000 + seed)
        gain = mech.direction * (mech.statistic(on) - mech.statistic(off))
        lit = min(foreground_mean(off), foreground_mean(on)) >= MIN_FOREGROUND_GREY
        if best is None or (lit, gain) > best[:2]:
            best = (lit, gain, off, on)
    _, _, off, on = best
    view = VIEWS.get(mech.name, "target")
    panels = [_crop(r.image, on.mask, view) for r in (off, on)]
    return np.hstack([_label(panels[0], "without"), _label(panels[1], f"with {mech.name}")])


def draw_domains(camera, renderers, seeds=(3, 7, 12)) -> np.ndarray:
    """Rows of one pose each, in the three domains (BGR)."""
    from paidvit.synth import sample_domain

    rows = []
    for seed in seeds:
        R, t = _pose(seed, camera)
        panels = []
        for name, renderer in renderers.items():
            sample = sample_domain(name, np.random.default_rng(1000 + seed))
            r = renderer.render_with(R, t, sample, np.random.default_rng(2000 + seed))
            panels.append(_label(_crop(r.image, r.mask, "target"), name))
        rows.append(np.hstack(panels))
    return np.vstack(rows)


def _slug(name: str) -> str:
    return name.replace(" ", "_").replace("-", "_")


def main() -> None:
    from paidvit.synth.cli import parse_size
    from paidvit.synth.mechanisms import MECHANISMS

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default=str(REPO_ROOT / "docs" / "images"))
    parser.add_argument("--size", default="960x600", help="render size WxH")
    parser.add_argument("--candidates", type=int, default=24, help="poses tried per picture")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    camera, renderers = _renderers(parse_size(args.size))
    params = [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY]
    cv2.imwrite(str(out / "synth_domains.jpg"), draw_domains(camera, renderers), params)
    for mech in MECHANISMS:
        picture = draw_mechanism(mech, camera, renderers, args.candidates)
        path = out / f"synth_mech_{_slug(mech.name)}.jpg"
        cv2.imwrite(str(path), picture, params)
        print(path)


if __name__ == "__main__":
    main()
