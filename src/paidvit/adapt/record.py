"""The ``adapted`` record of an adapted checkpoint, summarised for tables and reports."""

from __future__ import annotations

from typing import Any

SUMMARY_KEYS: tuple[str, ...] = (
    "domain", "steps", "box_source", "parameter_count", "objective", "base_checkpoint",
    "base_sha256", "base_step",
)  # fmt: skip


def adapted_summary(record: dict[str, Any] | None) -> dict[str, Any] | None:
    """The record without its lists (image and parameter names), plus the image count;
    None for a checkpoint that was not adapted."""
    if not record:
        return None
    return {"images": len(record.get("images", ())), **{k: record.get(k) for k in SUMMARY_KEYS}}


def describe_adapted(summary: dict[str, Any]) -> str:
    """One sentence: what was adapted, on what, from which base checkpoint."""
    sha = str(summary.get("base_sha256") or "")[:12]
    return (
        f"Adapted checkpoint (paidvit adapt): {summary['steps']} steps on "
        f"{summary['images']} unlabelled {summary['domain']} images "
        f"({summary['box_source']} boxes), {summary['parameter_count']} parameters updated, "
        f"objective weights {summary['objective']}; base checkpoint "
        f"{summary['base_checkpoint']} (sha256 {sha}…, step {summary['base_step']})."
    )
