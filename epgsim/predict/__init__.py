"""Trajectory predictors: EPG-MGCN (the paper's model), constant velocity and V-LSTM.

Torch is used only inside this package; everything that leaves it through `Predictor.predict`
is numpy. The names below are imported lazily, so ``import epgsim.predict.graphs`` (pure numpy)
does not load torch.

    graphs       the four adjacency builders (numpy reference), normalisation, hops
    model        ModelConfig, EPGMGCN
    baselines    constant_velocity_kalman (numpy), VLSTMConfig, VLSTM
    base         Predictor, TorchPredictor, ConstantVelocityPredictor, collate, to_torch,
                 displacement_loss, masked_ade, masked_fde
    checkpoint   save, load, CheckpointError
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "ModelConfig": "model", "EPGMGCN": "model", "ABLATION_ROWS": "model",
    "constant_velocity_kalman": "baselines", "VLSTMConfig": "baselines", "VLSTM": "baselines",
    "Predictor": "base", "TorchPredictor": "base", "ConstantVelocityPredictor": "base",
    "collate": "base", "to_torch": "base", "window_arrays": "base", "as_plans": "base",
    "displacement_loss": "base", "masked_ade": "base", "masked_fde": "base",
    "CheckpointError": "checkpoint",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"epgsim.predict.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'epgsim.predict' has no attribute {name!r}")
