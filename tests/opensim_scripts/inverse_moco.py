"""OpenSim 4.6 MocoInverse on Gait2392 subject01 (issue #6 acceptance (a)).

Runs ``benchmarks/moco_inverse_reference.py`` (the reference script, runnable alone) in
this OpenSim process. Inputs (JSON): ``out`` (folder for the converted model, the
solution tables and timing.json). Outputs: ``objective``, ``iterations``, ``status``,
``n_variables``, ``model_dgf`` (path), ``solve_wall_time_s``.
"""
import json
import runpy
import sys
from pathlib import Path

from refio import load_inputs, save_outputs

inp = load_inputs()
bench = Path(__file__).resolve().parents[2] / "benchmarks" / "moco_inverse_reference.py"
mod = runpy.run_path(str(bench))
rc = mod["main"](["--out", inp["out"]])
if rc != 0:
    sys.exit(rc)
info = json.loads((Path(inp["out"]) / "timing.json").read_text())
save_outputs(objective=info["objective"], iterations=info["iterations"],
             status=info["status"], n_variables=info["n_variables"],
             model_dgf=info["model_dgf"], solve_wall_time_s=info["solve_wall_time_s"])
