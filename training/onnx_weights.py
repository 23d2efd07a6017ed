"""A shipped model folder back into PyTorch: the weights of its three ONNX graphs.

The shipped model is the resume point of training across sessions (`training.train --init
models/NAME`): checkpoints are not kept between machines, the model folder is. The
exporter names every initializer after the PyTorch parameter it holds (`convs.0.weight`
in encoder.onnx is `encoder.convs.0.weight`), so loading is a lookup by name; a linear
layer exported as a Gemm without `transB` holds its weight transposed.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from hairnet.model_folder import GRAPHS, META

from .model import HairNet, ModelConfig


def model_config(folder: str | Path) -> ModelConfig:
    """The network configuration a model folder was exported with (its model.json)."""
    meta = json.loads((Path(folder) / META).read_text())
    return ModelConfig(**meta["config"])


def _transposed_gemm_weights(graph) -> set[str]:
    """Names of initializers that a Gemm multiplies untransposed (stored as in × out)."""
    out = set()
    for node in graph.node:
        if node.op_type == "Gemm":
            trans_b = next((a.i for a in node.attribute if a.name == "transB"), 0)
            if not trans_b:
                out.add(node.input[1])
    return out


def onnx_state_dict(folder: str | Path) -> dict[str, torch.Tensor]:
    """{parameter name: fp32 tensor} read from the fp32 graphs of a model folder."""
    import onnx
    from onnx import numpy_helper

    state: dict[str, torch.Tensor] = {}
    for part in GRAPHS:  # a graph's file stem is its HairNet attribute
        graph = onnx.load(str(Path(folder) / part.file)).graph
        transposed = _transposed_gemm_weights(graph)
        for init in graph.initializer:
            array = numpy_helper.to_array(init)
            if init.name in transposed:
                array = array.T
            state[f"{part.name}.{init.name}"] = torch.from_numpy(np.array(array, np.float32))
    return state


def load_onnx_weights(model: HairNet, folder: str | Path) -> HairNet:
    """Copy the weights of a model folder's graphs into `model` (same configuration).

    Raises ValueError naming the parameters that are missing or of another shape.
    """
    state = onnx_state_dict(folder)
    own = model.state_dict()
    missing = [k for k in own if k not in state]
    wrong = [k for k in own if k in state and tuple(state[k].shape) != tuple(own[k].shape)]
    if missing or wrong:
        raise ValueError(
            f"{folder} does not hold this network's weights: missing {missing[:4]}, "
            f"other shape {wrong[:4]} (its model.json config: {model_config(folder)})"
        )
    model.load_state_dict({k: state[k] for k in own})
    return model


def from_model_folder(folder: str | Path) -> HairNet:
    """A HairNet built from a model folder's config and weights, in eval mode."""
    return load_onnx_weights(HairNet(model_config(folder)), folder).eval()
