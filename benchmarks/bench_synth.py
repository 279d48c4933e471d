"""Images per second of the synthetic generator, by stage, the real pipeline end to end.

Usage::

    .venv/bin/python benchmarks/bench_synth.py [--sizes 1920x1200 640x400] [--n 40]
                                               [--workers 1 2]

For each size it runs :func:`paidvit.synth.generate_dataset` into a temporary folder:
first a warm-up of one image per domain (the process's one-off setup: GL context,
shaders, textures, distortion map), then the timed run of ``n`` images per domain
(synthetic train, lightbox, sunlamp), JPEG and PNG encoding and writing included. The
stage breakdown is the generator's own per-image timing (``SynthSummary.stage_ms``).
With ``--workers 2`` the worker processes' start-up (spawn, imports, setup) is inside
the timed run. ``--one-core`` pins the process to one CPU with single-threaded
rasterisation and OpenCV: the images/s *per core*.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from paidvit.synth import generate_dataset
from paidvit.synth.cli import parse_size
from paidvit.synth.renderer import configure_worker_threads


def _run(root: Path, size: tuple[int, int], n: int, workers: int):
    return generate_dataset(
        root, n_train=n, n_val=0, n_lightbox=n, n_sunlamp=n, size=size, seed=0,
        workers=workers, progress=False,
    )  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", nargs="+", default=["1920x1200", "640x400"])
    parser.add_argument("--n", type=int, default=40, help="timed images per domain")
    parser.add_argument("--workers", nargs="+", type=int, default=[1])
    parser.add_argument(
        "--one-core", action="store_true",
        help="pin this process to CPU 0 with single-threaded llvmpipe, OpenCV and torch",
    )  # fmt: skip
    args = parser.parse_args()
    if args.one_core:
        os.sched_setaffinity(0, {0})
        configure_worker_threads()
    cores = len(os.sched_getaffinity(0))
    print(f"cpu cores used: {cores} of {os.cpu_count()}, load average {os.getloadavg()[0]:.1f}")
    with tempfile.TemporaryDirectory() as tmp:
        for text in args.sizes:
            size = parse_size(text)
            t0 = time.perf_counter()
            _run(Path(tmp) / f"warm-{text}", size, 1, 1)
            setup_s = time.perf_counter() - t0
            for workers in args.workers:
                s = _run(Path(tmp) / f"{text}-{workers}", size, args.n, workers)
                stages = ", ".join(f"{k} {v:.1f}" for k, v in s.stage_ms.items())
                print(
                    f"{text} workers={workers}: {s.images} images in {s.seconds:.1f} s = "
                    f"{s.images_per_second:.1f} images/s; per image ({stages}) ms; "
                    f"warm-up incl. one-off setup {setup_s:.1f} s"
                )


if __name__ == "__main__":
    main()
