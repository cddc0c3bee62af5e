"""ONNX export parity (fp32 vs PyTorch) and int8 vs fp32 agreement on a small network."""

from pathlib import Path

import numpy as np
import onnx
import pytest
import torch

from edge_runtime.perception.segmenter import open_session
from trainer.segmenter.export import HEADING_NAME, LOGITS_NAME, PARITY_ATOL, export_onnx, parity
from trainer.segmenter.model import ModelConfig, Segmenter
from trainer.segmenter.quantize import QuantSettings, quantize

INT8_LOGIT_TOL = 0.1
"""int8 vs fp32: largest mean absolute logit difference, relative to the logits' spread."""


def _model(upsample: str = "nearest") -> Segmenter:
    torch.manual_seed(0)
    model = Segmenter(ModelConfig(width=64, height=48, channels=(8, 8, 16, 16), upsample=upsample))
    model.train()
    with torch.no_grad():  # non-trivial BatchNorm statistics, so folding them is tested
        for _ in range(5):
            model(torch.randn(8, 3, 48, 64) * 2 + 0.5)
    return model.eval()


@pytest.mark.parametrize("upsample", ["nearest", "deconv"])
def test_fp32_onnx_matches_pytorch(tmp_path: Path, upsample: str) -> None:
    model = _model(upsample)
    path = tmp_path / "m.onnx"
    export_onnx(model, path)
    graph = onnx.load(str(path)).graph
    assert not [n for n in graph.node if n.op_type == "BatchNormalization"]  # folded
    assert [o.name for o in graph.output] == [LOGITS_NAME, HEADING_NAME]
    x = np.random.default_rng(0).standard_normal((4, 3, 48, 64)).astype(np.float32)
    assert parity(model, path, x) < PARITY_ATOL


def test_flip_averaged_export_matches_pytorch_and_is_mirror_symmetric(tmp_path: Path) -> None:
    model = _model()
    path = tmp_path / "m.onnx"
    export_onnx(model, path, flip_average=True)
    x = np.random.default_rng(2).standard_normal((2, 3, 48, 64)).astype(np.float32)
    assert parity(model, path, x, flip_average=True) < PARITY_ATOL
    session = open_session(path, 1)
    logits, heading = session.run(None, {"image": x[:1]})
    m_logits, m_heading = session.run(None, {"image": np.ascontiguousarray(x[:1, :, :, ::-1])})
    np.testing.assert_allclose(m_logits, logits[..., ::-1], atol=1e-4)  # a mirrored image
    np.testing.assert_allclose(m_heading, heading * [1.0, -1.0], atol=1e-4)  # mirrored answer


def test_int8_agrees_with_fp32(tmp_path: Path) -> None:
    model = _model()
    fp32, int8 = tmp_path / "m.onnx", tmp_path / "m.int8.onnx"
    export_onnx(model, fp32)
    rng = np.random.default_rng(1)
    calib = rng.standard_normal((16, 3, 48, 64)).astype(np.float32)
    quantize(fp32, int8, calib, QuantSettings())
    ops = {n.op_type for n in onnx.load(str(int8)).graph.node}
    assert {"QuantizeLinear", "DequantizeLinear"} <= ops
    a, b = open_session(fp32, 1), open_session(int8, 1)
    for x in rng.standard_normal((4, 1, 3, 48, 64)).astype(np.float32):
        la, ha = a.run(None, {"image": x})
        lb, hb = b.run(None, {"image": x})
        spread = float(la.max() - la.min())
        assert float(np.abs(la - lb).mean()) < INT8_LOGIT_TOL * spread
        assert float(np.abs(ha - hb).max()) < INT8_LOGIT_TOL * max(1.0, float(np.abs(ha).max()))
