"""The exported crop → pose graph: interface, parity with PyTorch, and the command."""

from __future__ import annotations

import copy
import json
import shutil

import numpy as np
import onnx
import pytest
import torch

from paidvit.cli import main
from paidvit.export import INPUT_NAMES, ParityError, check_parity, example_inputs, ort_session
from tests.inference.checkpoints import CONFIGS


def test_graph_interface_has_a_dynamic_batch(exported):
    path = exported[1]
    proto = onnx.load(str(path))
    names = [i.name for i in proto.graph.input]
    assert names == list(INPUT_NAMES)
    outputs = [o.name for o in proto.graph.output]
    assert outputs == ["R_cam_obj", "t_cam_obj", "pose_logvar"]
    for value in (*proto.graph.input, *proto.graph.output):
        batch_dim = value.type.tensor_type.shape.dim[0]
        assert batch_dim.dim_param and not batch_dim.HasField("dim_value"), value.name
    assert proto.opset_import[0].version >= 17
    meta = {p.key: json.loads(p.value) for p in proto.metadata_props}
    assert meta["img_size"] == 64 and len(meta["mean"]) == 3 and meta["pad"] == 1.2
    assert meta["rotation_target"] == "apparent" and meta["weights"] == "model"


def test_recovery_is_plain_arithmetic(exported):
    """Gram–Schmidt and the unrolled undistortion: no loops, branches or decompositions."""
    ops = {node.op_type for node in onnx.load(str(exported[1])).graph.node}
    assert not ops & {"Loop", "If", "Scan", "SVD", "Einsum"}, ops


def test_parity_with_pytorch(exported):
    model, path, _ = exported
    report = check_parity(path, model, batch_sizes=(1, 3, 8), seed=10)
    assert report.ok and report.worst <= 1e-4, report.summary()
    assert sorted(report.max_abs) == [1, 3, 8]
    assert set(report.max_abs[8]) == {"R_cam_obj", "t_cam_obj", "pose_logvar"}


def test_graph_outputs_are_a_pose(exported):
    path = exported[1]
    args = example_inputs(4, 64, seed=3)
    R, t, logvar = ort_session(path, threads=1).run(
        None, {n: a.numpy() for n, a in zip(INPUT_NAMES, args, strict=True)}
    )
    np.testing.assert_allclose(
        np.swapaxes(R, 1, 2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-5
    )
    np.testing.assert_allclose(np.linalg.det(R), 1, atol=1e-5)
    assert (t[:, 2] > 0).all() and logvar.shape == (4, 9)


def test_parity_check_catches_a_different_graph(exported):
    model, path, _ = exported
    other = copy.deepcopy(model)
    with torch.no_grad():
        other.pose_head.out.bias[2] += 0.01  # 1 % in depth
    with pytest.raises(ParityError, match="FAILED"):
        check_parity(path, other, batch_sizes=(2,))
    report = check_parity(path, other, batch_sizes=(1,), raise_on_failure=False)
    assert not report.ok and report.worst > 1e-4


def test_export_command_reports_parity(exported):
    printed = exported[2]
    assert "wrote" in printed and "opset 17" in printed
    assert "parity ok" in printed and "batch 1" in printed and "batch 4" in printed


def test_export_command_fails_loudly_on_a_parity_failure(
    exported, export_ckpt, tmp_path, capsys, monkeypatch
):
    import paidvit.export.onnx_export as onnx_export
    import paidvit.export.parity as parity

    def reuse_export(model, path, **kwargs):  # the session's export stands in (fast)
        shutil.copy(exported[1], path)
        return path

    monkeypatch.setattr(onnx_export, "export_onnx", reuse_export)
    monkeypatch.setattr(parity, "ort_session", _session_with_noise(parity.ort_session))
    code = main(["export", "--checkpoint", str(export_ckpt), "--out", str(tmp_path / "m.onnx")])
    err = capsys.readouterr().err
    assert code == 1 and "parity FAILED" in err and "kept for inspection" in err
    assert (tmp_path / "m.onnx").is_file()


def _session_with_noise(make_session):
    """An ort_session whose outputs are off by 1e-3 (a graph that lost precision)."""

    def make(*args, **kwargs):
        session = make_session(*args, **kwargs)

        class Noisy:
            def get_outputs(self):
                return session.get_outputs()

            def run(self, names, feeds):
                return [o + 1e-3 for o in session.run(names, feeds)]

        return Noisy()

    return make


def test_export_errors(export_ckpt, tmp_path, capsys):
    code = main(
        ["export", "--checkpoint", str(export_ckpt), "--out", str(tmp_path / "no" / "m.onnx")]
    )
    assert code == 2 and "output folder not found" in capsys.readouterr().err
    code = main(["export", "--checkpoint", str(tmp_path / "none.pt"), "--out", "x.onnx"])
    assert code == 2 and "checkpoint not found" in capsys.readouterr().err
    code = main(["export", "--checkpoint", str(export_ckpt), "--out", "x.onnx", "--opset", "13"])
    assert code == 2 and "--opset must be in 17..20" in capsys.readouterr().err


def test_model_without_nll_has_two_outputs(tmp_path):
    from paidvit.config import load_config
    from paidvit.export import export_onnx
    from paidvit.models import build_model

    cfg = load_config(
        CONFIGS / "g0.yaml",
        [
            "model.backbone.name=vit_tiny_patch16_224",
            "model.backbone.pretrained=false",
            "model.backbone.img_size=32",
        ],
    )
    model = build_model(cfg.model).eval()
    path = export_onnx(model, tmp_path / "g0.onnx")
    assert [o.name for o in onnx.load(str(path)).graph.output] == ["R_cam_obj", "t_cam_obj"]
    assert check_parity(path, model, batch_sizes=(1, 2)).ok
