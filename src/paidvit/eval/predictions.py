"""Per-image predictions of one domain, their scores and their CSV file.

A :class:`DomainPredictions` holds, for the N images of one domain, the predicted and
the label pose (quaternions scalar-first wxyz, translations ``t_cam_obj`` in metres) and,
when the run produced them, the pose-head residuals and log-variances (for the
σ-calibration plot) and the IoU of the box the crop was taken from. Scores come only
from :func:`paidvit.metrics.speed_score`; the official thresholds are applied on the
hardware-in-the-loop domains (lightbox, sunlamp) and not on synthetic validation.

``predictions.csv`` has a header and one row per image and box source: ``domain, boxes
(the box source: truth, mask, file), filename, entry``, the
prediction ``qw..qz, tx..tz``, the label ``qw_gt..tz_gt``, the errors ``E_t_m, E_R_deg``
and the official-rule ``e_t, e_q, score`` of the domain's protocol, then the optional
column groups ``box_iou``, ``res_*`` and ``logvar_*``. Floats are written with Python's
shortest round-trip repr, so reading the file back gives the same numbers exactly; a
non-finite value is refused at writing. Text cells (domain, file name) are CSV-quoted
and neutralised against spreadsheet formulas (a leading ``'`` before ``=``, ``+``, ``-``,
``@``; :mod:`paidvit.eval.csv_text`), which the reader removes again.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..constants import HIL_DOMAINS
from ..errors import UserError
from ..files import regular_file, write_text
from ..metrics import PoseScores, speed_score
from .csv_text import format_number, neutralise, parse_number, restore

POSE_OUTPUT_NAMES: tuple[str, ...] = ("Ux", "Uy", "Uz", *(f"r6d_{i}" for i in range(6)))
"""Names of the 9 pose-head outputs ``[Ux, Uy, Uz, r6d(6)]`` (docs/conventions.md §5)."""

_Q, _T = ("qw", "qx", "qy", "qz"), ("tx", "ty", "tz")
_POSE_COLUMNS = (*_Q, *_T, *(f"{c}_gt" for c in (*_Q, *_T)))
_ERROR_COLUMNS = ("E_t_m", "E_R_deg", "e_t", "e_q", "score")
_RES_COLUMNS = tuple(f"res_{n}" for n in POSE_OUTPUT_NAMES)
_LOGVAR_COLUMNS = tuple(f"logvar_{n}" for n in POSE_OUTPUT_NAMES)


def official_thresholds(domain: str) -> bool:
    """Whether the official zeroing thresholds apply to ``domain`` (lightbox, sunlamp)."""
    return domain in HIL_DOMAINS


@dataclass
class DomainPredictions:
    """Predictions for the N images of one domain.

    Attributes:
        domain: canonical split name (``"synthetic/validation"``, ``"lightbox"``, ...).
        filenames: N image file names; entries: ``(N,)`` int label-file entry indices.
        q_pred, q_gt: ``(N, 4)`` wxyz; t_pred, t_gt: ``(N, 3)`` ``t_cam_obj`` metres.
        residual: ``(N, 9)`` pose-head output minus its crop target, or None.
        logvar: ``(N, 9)`` predicted log-variances of the pose-head outputs, or None.
        box_iou: ``(N,)`` IoU of the crop's source box with the ground-truth box, or None.
        box_source: where the crops' boxes came from (:mod:`paidvit.eval.boxes`): ``truth``
            (oracle boxes from the labels), ``mask``, ``file``, or ``submission``.
    """

    domain: str
    filenames: list[str]
    entries: np.ndarray
    q_pred: np.ndarray
    t_pred: np.ndarray
    q_gt: np.ndarray
    t_gt: np.ndarray
    residual: np.ndarray | None = None
    logvar: np.ndarray | None = None
    box_iou: np.ndarray | None = None
    box_source: str = "truth"

    def __len__(self) -> int:
        return len(self.filenames)

    def scores(self, apply_thresholds: bool | None = None) -> PoseScores:
        """Per-image errors; ``apply_thresholds`` None = the domain's protocol."""
        if apply_thresholds is None:
            apply_thresholds = official_thresholds(self.domain)
        return speed_score(self.q_pred, self.t_pred, self.q_gt, self.t_gt, apply_thresholds)

    def distance_m(self) -> np.ndarray:
        """``‖t_gt‖`` ``(N,)`` metres."""
        return np.linalg.norm(self.t_gt, axis=1)


def concat_predictions(parts: Iterable[DomainPredictions]) -> DomainPredictions:
    """Concatenate batches of one domain; an optional array is kept if every part has it."""
    parts = list(parts)
    if not parts:
        raise ValueError("no predictions to concatenate")

    def cat(name: str) -> np.ndarray | None:
        arrays = [getattr(p, name) for p in parts]
        return None if any(a is None for a in arrays) else np.concatenate(arrays)

    return DomainPredictions(
        domain=parts[0].domain,
        filenames=[f for p in parts for f in p.filenames],
        entries=np.concatenate([p.entries for p in parts]),
        q_pred=cat("q_pred"),
        t_pred=cat("t_pred"),
        q_gt=cat("q_gt"),
        t_gt=cat("t_gt"),
        residual=cat("residual"),
        logvar=cat("logvar"),
        box_iou=cat("box_iou"),
        box_source=parts[0].box_source,
    )


_OPTIONAL = (("box_iou", ("box_iou",)), ("residual", _RES_COLUMNS), ("logvar", _LOGVAR_COLUMNS))
"""Optional column groups: the field and its columns (empty cells where a domain lacks it)."""


def _columns(predictions: list[DomainPredictions]) -> list[str]:
    cols = ["domain", "boxes", "filename", "entry", *_POSE_COLUMNS, *_ERROR_COLUMNS]
    for name, group in _OPTIONAL:
        if any(getattr(p, name) is not None for p in predictions):
            cols.extend(group)
    return cols


def _first_bad_cell(pred: DomainPredictions, table: np.ndarray, columns: Sequence[str]) -> None:
    """Raise :class:`UserError` for the first non-finite cell or zero quaternion."""
    bad = ~np.isfinite(table)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise UserError(f"{pred.domain} image {pred.filenames[i]!r}: column {columns[j]!r} is "
                        f"not finite ({table[i, j]})")  # fmt: skip
    for q in (pred.q_pred, pred.q_gt):
        zero = np.flatnonzero(~np.any(q, axis=1))
        if zero.size:
            raise UserError(f"{pred.domain} image {pred.filenames[zero[0]]!r}: the "
                            "quaternion is zero")  # fmt: skip


def check_poses(pred: DomainPredictions) -> None:
    """Raise :class:`UserError` naming the first image whose predicted or label pose holds
    a non-finite number or a zero quaternion (nothing could score or store it)."""
    table = np.concatenate([pred.q_pred, pred.t_pred, pred.q_gt, pred.t_gt], axis=1)
    _first_bad_cell(pred, table, _POSE_COLUMNS)


def _rows(pred: DomainPredictions, columns: list[str]) -> Iterable[list[object]]:
    """The CSV rows of one domain and box source (text cells neutralised, numbers checked
    finite; an optional column group these predictions lack is left empty)."""
    check_poses(pred)
    s = pred.scores()
    numeric = [pred.q_pred, pred.t_pred, pred.q_gt, pred.t_gt]
    numeric += [a[:, None] for a in (s.E_t_m, s.E_R_deg, s.e_t, s.e_q, s.score)]
    present = [True] * sum(a.shape[1] for a in numeric)
    for name, group in _OPTIONAL:
        if group[0] in columns:
            a = getattr(pred, name)
            numeric.append(np.zeros((len(pred), len(group))) if a is None
                           else a.reshape(len(pred), len(group)))  # fmt: skip
            present += [a is not None] * len(group)
    table = np.concatenate(numeric, axis=1).astype(np.float64)
    _first_bad_cell(pred, table, columns[4:])
    for name, entry, values in zip(pred.filenames, pred.entries, table, strict=True):
        cells = [neutralise(pred.domain), neutralise(pred.box_source), neutralise(name),
                 str(int(entry))]  # fmt: skip
        numbers = (format_number(v) if p else "" for v, p in zip(values, present, strict=True))
        yield [*cells, *numbers]


def write_predictions_csv(path: str | Path, predictions: Iterable[DomainPredictions]) -> Path:
    """Write every domain's and box source's per-image rows to one CSV (an optional column
    group that some of them lack is left empty in their rows).

    Text cells are quoted as CSV needs and neutralised against spreadsheet formulas
    (:mod:`paidvit.eval.csv_text`); a non-finite value is refused (:class:`UserError`
    naming the image and column) before anything is written.
    """
    path = Path(path)
    predictions = list(predictions)
    columns = _columns(predictions)
    rows = []
    for pred in predictions:
        try:
            rows.extend(_rows(pred, columns))
        except UserError as exc:
            raise UserError(f"{path}: refusing to write {exc}") from None
    text = io.StringIO(newline="")
    writer = csv.writer(text)
    writer.writerow(columns)
    writer.writerows(rows)
    return write_text(path, text.getvalue())


def _float_block(rows: list[dict[str, str]], names: tuple[str, ...], path: Path) -> np.ndarray:
    out = np.empty((len(rows), len(names)))
    for i, row in enumerate(rows):
        for j, name in enumerate(names):
            try:
                out[i, j] = parse_number(row[name])
            except (TypeError, ValueError) as exc:
                why = exc if isinstance(exc, ValueError) else "missing"
                raise UserError(f"{path}: row {row['_row']}: column {name!r} is {why}") from None
    return out


def _check_quaternions(q: np.ndarray, group: list[dict[str, str]], path: Path) -> None:
    zero = np.flatnonzero(~np.any(q, axis=1))
    if zero.size:
        raise UserError(f"{path}: row {group[zero[0]]['_row']}: the quaternion is zero")


def read_predictions_csv(path: str | Path) -> list[DomainPredictions]:
    """Read :func:`write_predictions_csv`'s file back, one :class:`DomainPredictions` per domain.

    The stored errors are not read: they are recomputed from the poses by :meth:`scores`.
    """
    path = regular_file(path, "predictions file", missing="predictions file not found")
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        header = tuple(reader.fieldnames or ())
        rows = [{**row, "_row": str(reader.line_num)} for row in reader]
    missing = [c for c in ("domain", "filename", "entry", *_POSE_COLUMNS) if c not in header]
    if missing:
        raise UserError(f"{path}: not a paidvit predictions file (no column {missing[0]!r})")
    by_domain: dict[tuple[str, str], list[dict[str, str]]] = {}
    for row in rows:  # no boxes column (older paidvit): mask boxes had a box_iou column
        source = restore(row.get("boxes") or "") or ("mask" if "box_iou" in header else "truth")
        by_domain.setdefault((restore(row["domain"] or ""), source), []).append(row)
    return [_domain_rows(domain, source, group, header, path)
            for (domain, source), group in by_domain.items()]  # fmt: skip


def _entries(group: list[dict[str, str]], path: Path) -> np.ndarray:
    values = _float_block(group, ("entry",), path)[:, 0]
    fractional = np.flatnonzero((values != np.round(values)) | (values < 0))
    if fractional.size:
        row = group[fractional[0]]
        raise UserError(f"{path}: row {row['_row']}: column 'entry' is not a label-file index")
    return values.astype(np.int64)


def _domain_rows(
    domain: str, source: str, group: list[dict[str, str]], header: tuple[str, ...], path: Path
) -> DomainPredictions:
    """One domain's rows of one box source (numbers strict, quaternions non-zero; an
    optional column group left empty in every row is absent)."""
    poses = _float_block(group, _POSE_COLUMNS, path)
    _check_quaternions(poses[:, 0:4], group, path)
    _check_quaternions(poses[:, 7:11], group, path)

    def optional(names: tuple[str, ...]) -> np.ndarray | None:
        if names[0] not in header or all(not r[names[0]] for r in group):
            return None
        return _float_block(group, names, path)

    iou = optional(("box_iou",))
    return DomainPredictions(
        domain=domain,
        filenames=[restore(r["filename"] or "") for r in group],
        entries=_entries(group, path),
        q_pred=poses[:, 0:4],
        t_pred=poses[:, 4:7],
        q_gt=poses[:, 7:11],
        t_gt=poses[:, 11:14],
        residual=optional(_RES_COLUMNS),
        logvar=optional(_LOGVAR_COLUMNS),
        box_iou=None if iou is None else iou[:, 0],
        box_source=source,
    )
