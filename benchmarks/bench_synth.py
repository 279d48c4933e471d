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
rasterisation and OpenCV: the images/s *per core*; with one worker it also prints images
per CPU-second of this process (what an idle core would give, on a busy machine).

``--mechanisms`` measures instead what each HIL mechanism
(:data:`paidvit.synth.mechanisms.MECHANISMS`) costs: for ``n`` corridor poses of the
mechanism's domain, the renderer's CPU time per image (render, remap, lens and sensor)
with the mechanism on and off, interleaved pose by pose, at the first ``--sizes`` entry.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from paidvit.synth import generate_dataset
from paidvit.synth.cli import parse_size
from paidvit.synth.renderer import configure_worker_threads


def _run(root: Path, size: tuple[int, int], n: int, workers: int):
    return generate_dataset(
        root, n_train=n, n_val=0, n_lightbox=n, n_sunlamp=n, size=size, seed=0,
        workers=workers, progress=False,
    )  # fmt: skip


def _render_ms(renderer, R, t, sample, seed: int) -> float:
    """Process CPU milliseconds of one render (steadier than wall time on shared cores)."""
    t0 = time.process_time()
    renderer.render_with(R, t, sample, np.random.default_rng(seed))
    return 1e3 * (time.process_time() - t0)


def mechanism_costs(size: tuple[int, int], n: int) -> None:
    """Print each mechanism's cost per image (CPU ms, median of on − off over ``n`` poses)."""
    from paidvit.synth import CorridorPoseSampler, TangoRenderer, sample_domain, speedplus_camera
    from paidvit.synth.mechanisms import MECHANISMS

    camera = speedplus_camera(size)
    renderers = {d: TangoRenderer(camera=camera, domain=d) for d in ("lightbox", "sunlamp")}
    poses = [CorridorPoseSampler().sample(np.random.default_rng(i), camera) for i in range(n)]
    for domain, renderer in renderers.items():  # warm-up: GL context, programs, maps
        _render_ms(renderer, *poses[0], sample_domain(domain, np.random.default_rng(0)), 0)
    for mech in MECHANISMS:
        renderer, on, off = renderers[mech.domain], [], []
        for i, (R, t) in enumerate(poses):
            sample = sample_domain(mech.domain, np.random.default_rng(100 + i))
            pair = ((on, sample), (off, mech.without(sample)))
            for times, s in pair if i % 2 else pair[::-1]:  # alternate the order
                times.append(_render_ms(renderer, R, t, s, 200 + i))
        cost = np.median(np.subtract(on, off))
        print(f"{mech.domain:<8} {mech.name:<24} on {np.median(on):6.1f} ms, "
              f"off {np.median(off):6.1f} ms, cost {cost:+6.1f} ms per image")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", nargs="+", default=["1920x1200", "640x400"])
    parser.add_argument("--n", type=int, default=40, help="timed images per domain")
    parser.add_argument("--workers", nargs="+", type=int, default=[1])
    parser.add_argument(
        "--one-core", action="store_true",
        help="pin this process to CPU 0 with single-threaded llvmpipe, OpenCV and torch",
    )  # fmt: skip
    parser.add_argument(
        "--mechanisms", action="store_true", help="time each HIL mechanism on and off instead"
    )
    args = parser.parse_args()
    if args.one_core:
        os.sched_setaffinity(0, {0})
        configure_worker_threads()
    cores = len(os.sched_getaffinity(0))
    print(f"cpu cores used: {cores} of {os.cpu_count()}, load average {os.getloadavg()[0]:.1f}")
    if args.mechanisms:
        mechanism_costs(parse_size(args.sizes[0]), args.n)
        return
    with tempfile.TemporaryDirectory() as tmp:
        for text in args.sizes:
            size = parse_size(text)
            t0 = time.perf_counter()
            _run(Path(tmp) / f"warm-{text}", size, 1, 1)
            setup_s = time.perf_counter() - t0
            for workers in args.workers:
                cpu0 = time.process_time()
                s = _run(Path(tmp) / f"{text}-{workers}", size, args.n, workers)
                cpu = time.process_time() - cpu0
                stages = ", ".join(f"{k} {v:.1f}" for k, v in s.stage_ms.items())
                per_cpu = f"{s.images / cpu:.1f} images per CPU-second; " if workers == 1 else ""
                print(
                    f"{text} workers={workers}: {s.images} images in {s.seconds:.1f} s = "
                    f"{s.images_per_second:.1f} images/s; {per_cpu}per image ({stages}) ms; "
                    f"warm-up incl. one-off setup {setup_s:.1f} s"
                )


if __name__ == "__main__":
    main()
