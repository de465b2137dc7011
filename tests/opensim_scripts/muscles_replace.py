"""OpenSim 4.6: DeGrooteFregly2016Muscle::replaceMuscles on Millard2012 / Thelen2003.

Inputs (JSON): ``muscles`` = list of {"cls", "name", "set": {setter: value},
"curves": {"FiberForceLengthCurve"|"TendonForceLengthCurve": strain}}, ``out_path``
(where the synthetic model is written), ``models`` = further .osim paths. Output
``converted`` = {model path: {muscle name: {DGF property: value}}}; the converted
synthetic model is written to ``out_path + ".dgf.osim"``.
"""
import opensim as osim
from refio import load_inputs, save_outputs

osim.Logger.setLevelString("error")
inp = load_inputs()

model = osim.Model()
model.setName("replace_reference")
body = osim.Body("body", 1.0, osim.Vec3(0), osim.Inertia(1))
model.addBody(body)
model.addJoint(osim.SliderJoint("slider", model.getGround(), body))
for spec in inp["muscles"]:
    m = getattr(osim, spec["cls"])()
    m.setName(spec["name"])
    for key, value in spec["set"].items():
        getattr(m, key)(value)
    for curve, strain in spec.get("curves", {}).items():
        getattr(m, "upd_" + curve)().set_strain_at_one_norm_force(strain)
    m.addNewPathPoint("o", model.getGround(), osim.Vec3(0))
    m.addNewPathPoint("i", body, osim.Vec3(0.3, 0, 0))
    model.addForce(m)
model.finalizeConnections()
model.printToXML(inp["out_path"])

PROPS = ["max_isometric_force", "optimal_fiber_length", "tendon_slack_length",
         "pennation_angle_at_optimal", "max_contraction_velocity",
         "activation_time_constant", "deactivation_time_constant",
         "activation_dynamics_smoothing", "active_force_width_scale", "fiber_damping",
         "passive_fiber_strain_at_one_norm_force", "tendon_strain_at_one_norm_force",
         "ignore_passive_fiber_force", "ignore_tendon_compliance",
         "ignore_activation_dynamics", "default_activation",
         "default_normalized_tendon_force", "tendon_compliance_dynamics_mode",
         "appliesForce"]
converted = {}
for path in [inp["out_path"]] + list(inp.get("models", [])):
    m = osim.Model(path)
    osim.DeGrooteFregly2016Muscle.replaceMuscles(m)
    muscles = m.getMuscles()
    table = {}
    for i in range(muscles.getSize()):
        d = osim.DeGrooteFregly2016Muscle.safeDownCast(muscles.get(i))
        row = {k: getattr(d, "get_" + k)() for k in PROPS}
        row.update(min_control=d.getMinControl(), max_control=d.getMaxControl(),
                   cls=d.getConcreteClassName())
        table[d.getName()] = row
    converted[path] = table
    if path == inp["out_path"]:
        m.printToXML(path + ".dgf.osim")  # the converted model, for the DGF parser
save_outputs(converted=converted)
