"""An adversarial sweep of every command: faults in, outcomes counted.

    python benchmarks/reliability_sweep.py --out runs/sweep [--only REGEX] [--write-docs]

Builds a small world (``sweep/world.py``: a synthetic SPEED+ root, a one-epoch tiny run,
its evaluation, submission and crop cache, faulty checkpoints), then runs every case of
``sweep/catalogue.py`` — one fault against one command: each argument, each file the
command reads, each place it writes, signals, a second writer, a full disk (a 2 MB tmpfs
mounted under OUT; needs root, else those cases are skipped and counted as such) — in a
forked child, and classifies how it ended (``sweep/runner.py``: handled, traceback,
wrong, hang, crash). Writes ``OUT/sweep.json`` (every case) and ``OUT/sweep.md`` (the
counts and every case not handled); ``--write-docs`` puts the summary into
docs/reliability.md.
"""

from __future__ import annotations

import argparse
import collections
import datetime as dt
import json
import logging
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

from sweep.cases import FullDisk  # noqa: E402
from sweep.catalogue import all_cases  # noqa: E402
from sweep.runner import OUTCOMES, Result, run_case  # noqa: E402
from sweep.world import REPO, build_world  # noqa: E402

LOG = logging.getLogger("sweep")
DOC = REPO / "docs" / "reliability.md"
START, END = "<!-- sweep:start -->", "<!-- sweep:end -->"


def _mount_tmpfs(folder: Path) -> bool:
    folder.mkdir(parents=True, exist_ok=True)
    if os.path.ismount(folder):
        return True
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(folder)],
                          capture_output=True)  # fmt: skip
    return done.returncode == 0


def _bad_checkpoints(world: Path) -> None:
    if (world / "ckpts" / "pickle-payload.pt").exists():
        return
    code = (
        "import sys, pathlib; from sweep.cases import write_bad_checkpoints as w; "
        "w(pathlib.Path(sys.argv[1]))"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(__file__).parent), *sys.path]))
    subprocess.run([sys.executable, "-c", code, str(world)], check=True, env=env)


def _preload() -> None:
    """Import what the commands import, once, so that each forked case starts in
    milliseconds (no tensor operation runs here: the children get fresh thread pools)."""
    import importlib

    import timm  # noqa: F401 (torch, torchvision and triton before any EGL context)

    from paidvit.cli import COMMAND_MODULES

    for name in (
        *COMMAND_MODULES,
        "paidvit.train.loop",
        "paidvit.eval.evaluation",
        "paidvit.eval.report",
        "paidvit.eval.kelvins",
        "paidvit.inference.predictor",
        "paidvit.synth",
        "paidvit.export.onnx_export",
        "paidvit.data.dataset",
    ):
        try:
            importlib.import_module(name)
        except ImportError as exc:
            LOG.info("preload: %s not imported (%s)", name, exc)


def summarise(results: list[dict]) -> str:
    by_cmd: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    by_fault: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    for r in results:
        by_cmd[r["command"]][r["outcome"]] += 1
        by_fault[r["fault"]][r["outcome"]] += 1
    total = collections.Counter(r["outcome"] for r in results)
    lines = [f"{len(results)} cases: " + ", ".join(f"{total[o]} {o}" for o in OUTCOMES) + "."]
    if total["sweep error"]:
        lines[0] += f" {total['sweep error']} could not be prepared (listed below)."
    lines.append("")
    for title, table in (("command", by_cmd), ("fault class", by_fault)):
        lines += [f"| {title} | cases | " + " | ".join(OUTCOMES) + " |",
                  "| --- | --- |" + " --- |" * len(OUTCOMES)]  # fmt: skip
        for key in sorted(table):
            row = table[key]
            lines.append(f"| {key} | {sum(row.values())} | "
                         + " | ".join(str(row[o]) for o in OUTCOMES) + " |")  # fmt: skip
        lines.append("")
    rest = [r for r in results if r["outcome"] != "handled"]
    if rest:
        lines += ["Every case not handled:", "", "| command | case | outcome | what happened |",
                  "| --- | --- | --- | --- |"]  # fmt: skip
        for r in rest:
            what = r["reason"].replace("|", "\\|").replace("\n", " ")[:160]
            lines.append(f"| {r['command']} | {r['name']} | {r['outcome']} | {what} |")
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=REPO / "runs" / "sweep")
    parser.add_argument("--only", help="regex on 'command: case' (default: every case)")
    parser.add_argument("--write-docs", action="store_true")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    world = build_world(args.out / "world")
    _bad_checkpoints(world)
    full = FullDisk(args.out / "tmpfs") if _mount_tmpfs(args.out / "tmpfs") else None
    _preload()
    cases = all_cases(full)
    if args.only:
        cases = [c for c in cases if re.search(args.only, f"{c.command}: {c.name}")]
    results = []
    for i, case in enumerate(cases):
        try:
            res = run_case(case, world, args.out / "cases" / f"{i:04d}")
        except Exception as exc:  # noqa: BLE001 - the sweep's own preparation failed
            res = Result(rc=None, stderr="", seconds=0.0, outcome="sweep error", reason=repr(exc))
        finally:
            if full is not None:  # free the tmpfs for the next full-disk case
                shutil.rmtree(args.out / "tmpfs" / f"{i:04d}", ignore_errors=True)
        LOG.info("%4d/%d %-8s %s: %s (%.1f s)", i + 1, len(cases), res.outcome, case.command,
                 case.name, res.seconds)  # fmt: skip
        results.append({"command": case.command, "fault": case.fault, "name": case.name,
                        "outcome": res.outcome, "reason": res.reason, "rc": res.rc,
                        "seconds": round(res.seconds, 2)})  # fmt: skip
    summary = summarise(results)
    if full is None:
        summary += "\nThe full-disk cases were skipped (mounting a tmpfs needs root).\n"
    stamp = dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    summary += (f"\nMeasured {stamp}; command: `python benchmarks/reliability_sweep.py --out "
                f"runs/sweep --write-docs`.\n")  # fmt: skip
    (args.out / "sweep.json").write_text(json.dumps(results, indent=1))
    (args.out / "sweep.md").write_text(summary)
    print(summary)
    if args.write_docs:
        text = DOC.read_text(encoding="utf-8")
        block = f"{START}\n{summary}{END}"
        text = re.sub(f"{START}.*?{END}", lambda m: block, text, flags=re.S)
        DOC.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
