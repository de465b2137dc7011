"""OpenSim 4.6: are DGF activation constants shared by all muscles of a process?

Inputs: ``params`` (JSON list of dicts of DGF activation properties), arrays ``e`` and
``a``. Builds model 1 with one rigid-tendon DGF muscle per parameter dict, then model 2
(in the same process) with only the last dict. Outputs ``adot1`` (n_states, n_muscles)
and ``adot2`` (n_states,).
"""
import numpy as np
import opensim as osim
from refio import load_inputs, save_outputs

osim.Logger.setLevelString("error")
inp = load_inputs()


def build(param_list):
    model = osim.Model()
    model.set_gravity(osim.Vec3(0))
    for i, params in enumerate(param_list):
        body = osim.Body(f"b{i}", 1.0, osim.Vec3(0), osim.Inertia(1))
        model.addBody(body)
        joint = osim.SliderJoint(f"j{i}", model.getGround(), body)
        model.addJoint(joint)
        m = osim.DeGrooteFregly2016Muscle()
        m.setName(f"m{i}")
        m.set_ignore_tendon_compliance(True)
        for key, value in params.items():
            getattr(m, "set_" + key)(value)
        m.addNewPathPoint("o", model.getGround(), osim.Vec3(0))
        m.addNewPathPoint("i", body, osim.Vec3(0))
        model.addForce(m)
    state = model.initSystem()
    for i in range(len(param_list)):
        model.getCoordinateSet().get(i).setValue(state, 0.3)
    return model, state


def derivatives(model, state):
    muscles = model.getMuscles()
    out = []
    for e, a in zip(inp["e"], inp["a"]):
        for i in range(muscles.getSize()):
            muscles.get(i).setActivation(state, float(a))
        model.realizeVelocity(state)
        controls = model.getControls(state)
        for i in range(muscles.getSize()):
            controls.set(i, float(e))
        model.setControls(state, controls)
        model.realizeAcceleration(state)
        out.append([muscles.get(i).getStateVariableDerivativeValue(state, "activation")
                    for i in range(muscles.getSize())])
    return np.array(out)


adot1 = derivatives(*build(inp["params"]))
adot2 = derivatives(*build(inp["params"][-1:]))[:, 0]
save_outputs(adot1=adot1, adot2=adot2)
