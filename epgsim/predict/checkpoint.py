"""One self-describing checkpoint file per trained predictor.

The file is ``torch.save`` of a plain dict::

    {"format": "epgsim-predictor", "format_version": 1,
     "model_class": "EPGMGCN" | "VLSTM", "config": {...ModelConfig / VLSTMConfig fields...},
     "state_dict": {...}, "extra": {...}}

so `load` rebuilds the model from the file alone. ``extra`` is free metadata (training data,
epochs, metrics, ...) restricted to plain Python values (dict / list / tuple / str / int /
float / bool / None) so that the file loads with ``torch.load(weights_only=True)`` -- nothing in
a checkpoint is ever executed. Every problem with a file raises `CheckpointError` naming it.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import torch

from epgsim.predict.baselines import VLSTM, VLSTMConfig
from epgsim.predict.model import EPGMGCN, ModelConfig

FORMAT = "epgsim-predictor"
FORMAT_VERSION = 1
MODELS = {"EPGMGCN": (ModelConfig, EPGMGCN), "VLSTM": (VLSTMConfig, VLSTM)}


class CheckpointError(Exception):
    """A checkpoint that cannot be used; the message starts with the file's path."""

    def __init__(self, path: str | Path, reason: str):
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")


def _check_plain(value, where: str = "extra") -> None:
    if value is None or isinstance(value, (str, int, float, bool)):
        return
    if isinstance(value, dict):
        for k, v in value.items():
            if not isinstance(k, str):
                raise TypeError(f"{where}: keys must be str, got {k!r}")
            _check_plain(v, f"{where}.{k}")
        return
    if isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _check_plain(v, f"{where}[{i}]")
        return
    raise TypeError(f"{where}: {type(value).__name__} is not a plain value (dict, list, str, number, bool, None)")


def save(path: str | Path, model: torch.nn.Module, config, extra: dict | None = None) -> Path:
    """Write ``model`` (its config must equal ``config``) and ``extra`` to ``path`` atomically
    (a temporary file in the same folder, then a rename). Returns the path."""
    path = Path(path)
    name = next((n for n, (_, cls) in MODELS.items() if type(model) is cls), None)
    if name is None:
        raise TypeError(f"cannot checkpoint a {type(model).__name__}; known: {sorted(MODELS)}")
    config_cls = MODELS[name][0]
    if not isinstance(config, config_cls) or model.config != config:
        raise ValueError(f"config does not match the model's own config ({model.config!r})")
    extra = {} if extra is None else extra
    if not isinstance(extra, dict):
        raise TypeError("extra must be a dict")
    _check_plain(extra)
    payload = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "model_class": name,
        "config": config.to_dict(),
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "extra": extra,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(payload, f)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


#: the largest weight magnitude a checkpoint may hold (the shipped one's is about 1.3)
MAX_ABS_WEIGHT = 1e4


def load(path: str | Path, map_location: str | torch.device = "cpu"):
    """-> (model in eval mode, config, extra). Raises `CheckpointError` for a missing,
    corrupt or truncated file, another format or format version, an unknown model class, a bad
    config, or a state dict that does not fit the config."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(path, "no such checkpoint file")
    try:
        payload = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as e:  # torch raises several types for damaged files
        raise CheckpointError(path, f"not a readable checkpoint (corrupt or truncated?): "
                                    f"{type(e).__name__}: {e}") from e
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(path, f"not an {FORMAT} checkpoint")
    version = payload.get("format_version")
    if version != FORMAT_VERSION:
        raise CheckpointError(path, f"format version {version!r}, this code reads version {FORMAT_VERSION}")
    missing = {"model_class", "config", "state_dict", "extra"} - set(payload)
    if missing:
        raise CheckpointError(path, f"missing entries {sorted(missing)}")
    name = payload["model_class"]
    if name not in MODELS:
        raise CheckpointError(path, f"unknown model class {name!r}; known: {sorted(MODELS)}")
    config_cls, model_cls = MODELS[name]
    try:
        config = config_cls.from_dict(dict(payload["config"]))
    except (TypeError, ValueError) as e:
        raise CheckpointError(path, f"bad {config_cls.__name__}: {e}") from e
    model = model_cls(config)
    try:
        model.load_state_dict(payload["state_dict"], strict=True)
    except (RuntimeError, TypeError, AttributeError) as e:
        raise CheckpointError(path, f"state dict does not fit the config {config!r}: {e}") from e
    bad = [k for k, v in model.state_dict().items()
           if v.is_floating_point() and not bool(torch.isfinite(v).all() and v.abs().max() <= MAX_ABS_WEIGHT)]
    if bad:
        raise CheckpointError(path, f"weights that are not finite or beyond +/-{MAX_ABS_WEIGHT:g} (a damaged file?): "
                                    f"{', '.join(bad[:3])}{' ...' if len(bad) > 3 else ''}")
    model.to(map_location).eval()
    return model, config, payload["extra"]


#: The trained checkpoint that ships with epgsim (``--checkpoint default``).
DEFAULT_CHECKPOINT = Path(__file__).resolve().parent.parent / "checkpoints" / "default.pt"
#: the shipped checkpoints by name: ``default``, and ``family`` (the default fine-tuned on the
#: family of roads scenarios/families/default.yaml: better on free flow and highway-env, a little
#: worse on the default scenario; results/benchmarks/accuracy_matrix.md)
SHIPPED = {"default": DEFAULT_CHECKPOINT, "family": DEFAULT_CHECKPOINT.parent / "family.pt"}


def resolve(name: str | Path) -> Path:
    """A shipped checkpoint's name (`SHIPPED`: ``default``, ``family``) -> its file; anything else
    is a path."""
    return SHIPPED.get(str(name), Path(name))


def trained_on(extra: dict, depth: int = 0) -> str:
    """What a checkpoint was trained on, in one line (its ``extra``, `epgsim.predict.train`): the
    data's scenario or family, content hash and size, and, for a fine-tune, what it started from."""
    d = extra.get("data") or {}
    if d.get("ngsim"):
        what = f"real NGSIM CSV {d.get('path')}"
    elif d.get("family"):
        what = f"family {d.get('scenario')} ({d.get('scenario_path')}: {', '.join(d['family'])})"
    elif d.get("scenario"):
        what = f"scenario {d.get('scenario')} ({d.get('scenario_path')})"
    else:
        what = str(d.get("path", "unrecorded data"))
    text = f"{extra.get('model_name', 'a model')} trained on {what}, data {str(d.get('content_hash', '?'))[:12]}"
    if d.get("windows"):
        text += f", {d['windows']} windows"
    init = extra.get("init_record")
    if init and depth < 3:
        text += f"; fine-tuned from {trained_on(init, depth + 1)}"
    return text

