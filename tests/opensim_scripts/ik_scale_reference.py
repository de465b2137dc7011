"""OpenSim 4.6 ScaleTool on a setup file (reference for test_scaling).

Inputs (JSON): setup, scaled_model, placed_model (the setup's output models) and
optionally ours_model (swimopt's scaled model, to check that OpenSim loads it). Outputs: wall_time_s and, for the final (marker-placed)
model written by the MarkerPlacer, muscle names, muscle-tendon lengths at the default
pose (m), optimal fibre and tendon slack lengths, body masses; the output files
themselves are read by the test.
"""
import time

import numpy as np
import opensim as osim

from refio import load_inputs, save_outputs

inp = load_inputs()
tool = osim.ScaleTool(inp["setup"])
t0 = time.perf_counter()
ok = tool.run()
wall = time.perf_counter() - t0
out = {"wall_time_s": wall, "ok": bool(ok)}
models = [("scaled", inp["scaled_model"]), ("placed", inp["placed_model"])]
if "ours_model" in inp:   # swimopt's written model, loaded by OpenSim
    models.append(("ours", inp["ours_model"]))
for key, path in models:
    m = osim.Model(path)
    s = m.initSystem()
    ms = m.getMuscles()
    out[f"{key}_muscles"] = [ms.get(i).getName() for i in range(ms.getSize())]
    out[f"{key}_lmt"] = np.array([ms.get(i).getLength(s) for i in range(ms.getSize())])
    out[f"{key}_lopt"] = np.array([ms.get(i).getOptimalFiberLength()
                                   for i in range(ms.getSize())])
    out[f"{key}_lts"] = np.array([ms.get(i).getTendonSlackLength()
                                  for i in range(ms.getSize())])
    out[f"{key}_total_mass"] = m.getTotalMass(s)
save_outputs(**out)
