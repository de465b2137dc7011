"""Input/output for OpenSim reference scripts run by tests/conftest.py::run_opensim.

Never import casadi or swimopt here: these scripts run in a process that has opensim.
"""
import json
import os
from pathlib import Path

import numpy as np

_DIR = Path(os.environ.get("SWIMOPT_IO_DIR", "."))


def load_inputs() -> dict:
    out = dict(np.load(_DIR / "inputs.npz", allow_pickle=False))
    out.update(json.loads((_DIR / "inputs.json").read_text()))
    return out


def save_outputs(**values) -> None:
    arrays = {k: np.asarray(v) for k, v in values.items()
              if isinstance(v, (np.ndarray, list, tuple)) and not _is_str_list(v)}
    plain = {k: v for k, v in values.items() if k not in arrays}
    np.savez(_DIR / "outputs.npz", **arrays)
    (_DIR / "outputs.json").write_text(json.dumps(plain))


def _is_str_list(v) -> bool:
    return isinstance(v, (list, tuple)) and any(isinstance(x, str) for x in v)
