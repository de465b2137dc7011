"""OpenSim 4.6 StaticOptimization (AnalyzeTool) on a DeGrooteFregly2016 rigid-tendon model.

Inputs (JSON): ``model`` (.osim with any muscle class), ``coordinates`` (IK .mot),
``external_loads`` (ExternalLoads .xml), ``force_set`` (residual/reserve actuators .xml),
``t0``, ``t1``, ``lowpass`` (Hz, as the shipped setup's 6 Hz; negative = off),
``activation_exponent`` (default 2), ``workdir`` (where the converted model, the setup
and the results go).

The model is converted with ModelProcessor + ModOpReplaceMusclesWithDeGrooteFregly2016 +
ModOpIgnoreTendonCompliance and printed to ``workdir/model_dgf.osim`` (swimopt reads the
same file). The AnalyzeTool runs from a printed setup file, timed (tool construction,
model loading and the run: what ``opensim-cmd run-tool`` does).

Outputs: ``time`` (n,), ``activation`` (n, na) and ``force`` (n, na) with ``labels``
(actuator names, OpenSim's column order), ``violation`` (n,) the norm of OpenSim's own
acceleration-constraint violation per frame and ``performance`` (n,), both parsed from
StaticOptimizationTarget::printPerformance's log line, ``wall_time_s``,
``model_dgf`` (path), ``results_dir``.
"""
import os
import re
import time as _time
from pathlib import Path

import numpy as np
import opensim as osim
from refio import load_inputs, save_outputs

inp = load_inputs()
work = Path(inp["workdir"])
work.mkdir(parents=True, exist_ok=True)
log_path = work / "so_opensim.log"
osim.Logger.removeFileSink()
osim.Logger.addFileSink(str(log_path))
osim.Logger.setLevelString("info")

# -- the converted model (outside the timed section: it is the input both tools share) --
mp = osim.ModelProcessor(inp["model"])
mp.append(osim.ModOpReplaceMusclesWithDeGrooteFregly2016())
mp.append(osim.ModOpIgnoreTendonCompliance())
model = mp.process()
model_path = work / "model_dgf.osim"
model.printToXML(str(model_path))

# -- the AnalyzeTool setup -----------------------------------------------------------
tool = osim.AnalyzeTool()
tool.setName("subject01")
tool.setModelFilename(str(model_path))
fs = osim.ArrayStr()
if inp.get("force_set"):
    fs.append(str(inp["force_set"]))
tool.setForceSetFiles(fs)
tool.setReplaceForceSet(False)
tool.setCoordinatesFileName(str(inp["coordinates"]))
tool.setLowpassCutoffFrequency(float(inp.get("lowpass", -1.0)))
if inp.get("external_loads"):
    tool.setExternalLoadsFileName(str(inp["external_loads"]))
tool.setInitialTime(float(inp["t0"]))
tool.setFinalTime(float(inp["t1"]))
results = work / "ResultsStaticOptimization"
tool.setResultsDir(str(results))
so = osim.StaticOptimization()
so.setName("StaticOptimization")
so.setStartTime(float(inp["t0"]))
so.setEndTime(float(inp["t1"]))
so.setUseModelForceSet(True)
so.setActivationExponent(float(inp.get("activation_exponent", 2.0)))
so.setUseMusclePhysiology(True)
tool.getAnalysisSet().cloneAndAppend(so)
setup = work / "setup_so.xml"
tool.printToXML(str(setup))

# -- timed run: load the tool (model, force set, data) and run ------------------------
t_start = _time.perf_counter()
runner = osim.AnalyzeTool(str(setup))
ok = runner.run()
wall = _time.perf_counter() - t_start
if not ok:
    raise RuntimeError("AnalyzeTool.run() returned false")


def read_sto(path):
    t = osim.TimeSeriesTable(str(path))
    labels = list(t.getColumnLabels())
    data = t.getMatrix().to_numpy()
    return np.asarray(t.getIndependentColumn()), labels, data


ta, labels, act = read_sto(results / "subject01_StaticOptimization_activation.sto")
tf, flabels, frc = read_sto(results / "subject01_StaticOptimization_force.sto")
# begin() and end() record the first and last frame once more: keep one row per time.
_, keep = np.unique(np.round(ta, 9), return_index=True)
_, keepf = np.unique(np.round(tf, 9), return_index=True)
frc_by_label = frc[keepf][:, [flabels.index(l) for l in labels]]

# OpenSim's own constraint violation per frame (StaticOptimizationTarget::printPerformance).
osim.Logger.removeFileSink()
perf = {}
pat = re.compile(r"time = (\S+) Performance = (\S+) Constraint violation = (\S+)")
for line in log_path.read_text().splitlines():
    m = pat.search(line)
    if m:
        perf[round(float(m.group(1)), 9)] = (float(m.group(2)), float(m.group(3)))
times = ta[keep]
violation = np.array([perf.get(round(float(t), 9), (np.nan, np.nan))[1] for t in times])
performance = np.array([perf.get(round(float(t), 9), (np.nan, np.nan))[0] for t in times])
weak = [l for l in log_path.read_text().splitlines() if "could not find a solution" in l]

save_outputs(time=times, activation=act[keep], force=frc_by_label, labels=labels,
             violation=violation, performance=performance, wall_time_s=wall,
             model_dgf=str(model_path), results_dir=str(results), failed=weak)
