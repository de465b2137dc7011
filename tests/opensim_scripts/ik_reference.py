"""OpenSim 4.6 InverseKinematicsTool on a setup file, timed (reference for test_kinematics).

Inputs (JSON): setup (path of an IK setup), model (the .osim to use instead of the
setup's model_file), markers (the .trc), out_dir; optional time_range [t0, t1].
Outputs: time (n,), labels, q (n, nq) as written in the .mot (degrees where OpenSim
converts), in_degrees, errors (n, 3) total_squared_error / marker_error_RMS /
marker_error_max, error_labels, motion_types (per label, OpenSim enum), wall_time_s.
"""
import os
import time

import numpy as np
import opensim as osim

from refio import load_inputs, save_outputs


def read_sto(path):
    with open(path) as f:
        lines = f.read().splitlines()
    k = next(i for i, s in enumerate(lines) if s.strip().lower() == "endheader")
    header = lines[:k]
    labels = lines[k + 1].split("\t")
    data = np.array([[float(v) for v in s.split()] for s in lines[k + 2:] if s.strip()])
    return header, labels, data


inp = load_inputs()
out_dir = os.path.abspath(inp["out_dir"])
os.makedirs(out_dir, exist_ok=True)
tool = osim.InverseKinematicsTool(inp["setup"])
model = osim.Model(inp["model"])
tool.setModel(model)
tool.set_marker_file(os.path.abspath(inp["markers"]))
if "time_range" in inp:
    tool.setStartTime(float(inp["time_range"][0]))
    tool.setEndTime(float(inp["time_range"][1]))
mot = os.path.join(out_dir, "opensim_ik.mot")
tool.setOutputMotionFileName(mot)
tool.setResultsDir(out_dir)
t0 = time.perf_counter()
tool.run()
wall = time.perf_counter() - t0
header, labels, data = read_sto(mot)
err_file = os.path.join(out_dir, tool.getName() + "_ik_marker_errors.sto")
eh, elabels, edata = read_sto(err_file)
model.initSystem()
cs = model.getCoordinateSet()
mtypes = [int(cs.get(s).getMotionType()) if cs.contains(s) else -1 for s in labels[1:]]
in_deg = any(s.strip().lower() == "indegrees=yes" for s in header)
save_outputs(time=data[:, 0], labels=labels[1:], q=data[:, 1:], in_degrees=in_deg,
             errors=edata[:, 1:], error_labels=elabels[1:], motion_types=mtypes,
             wall_time_s=wall, header=header, error_header=eh)
