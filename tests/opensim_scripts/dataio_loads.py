"""DATAIO reference: OpenSim 4.6 reads ExternalLoads XML files and evaluates the forces.

Inputs: files (list of XML paths), model (path), times (k,). For each file: the
ExternalForce properties and, with the model, getForceAtTime / getPointAtTime /
getTorqueAtTime at the times (OpenSim builds the interpolating functions when the
loads are connected to a model).
"""
import numpy as np
import opensim as osim
from refio import load_inputs, save_outputs

inp = load_inputs()
times = np.asarray(inp["times"], float)
out = {}
for k, path in enumerate(inp["files"]):
    el = osim.ExternalLoads(path, True)
    out[f"e{k}_datafile"] = el.getDataFileName()
    out[f"e{k}_name"] = el.getName()
    props = []
    for i in range(el.getSize()):
        f = el.get(i)
        props.append([f.getName(), f.get_applied_to_body(), f.get_force_expressed_in_body(),
                      f.get_point_expressed_in_body(),
                      f.get_force_identifier() if f.appliesForce() else "",
                      f.get_point_identifier() if f.specifiesPoint() else "",
                      f.get_torque_identifier() if f.appliesTorque() else "",
                      "true" if f.get_appliesForce() else "false"])
    out[f"e{k}_props"] = [";".join(p) for p in props]
    if inp.get("model"):
        model = osim.Model(inp["model"])
        model.addModelComponent(el)
        model.initSystem()
        for i in range(el.getSize()):
            f = osim.ExternalForce.safeDownCast(el.get(i))
            for kind, getter in (("force", f.getForceAtTime), ("point", f.getPointAtTime),
                                 ("torque", f.getTorqueAtTime)):
                out[f"e{k}_{i}_{kind}"] = np.array([[getter(float(t))[j] for j in range(3)]
                                                    for t in times])
save_outputs(**out)
