"""OpenSim 4.6 check of the exported default swimmer: the model loads, and gives marker
positions, muscle-tendon lengths and body masses at given states.

Inputs (refio): model (path of the .osim), names (coordinate names of the q columns),
q (N, n) consistent coordinate values (coupled ones included).
Outputs: coordinates (OpenSim order), markers, muscles, bodies (names), marker_pos
(N, nm, 3), lengths (N, nmus), masses (nb,), coms (nb, 3), total_mass, n_actuators.
"""
import numpy as np
import opensim as osim
from refio import load_inputs, save_outputs

inp = load_inputs()
model = osim.Model(str(inp["model"]))
cs = model.getCoordinateSet()
for i in range(cs.getSize()):
    cs.get(i).set_locked(False)
    cs.get(i).set_clamped(False)
state = model.initSystem()
names = [str(n) for n in inp["names"]]
coords = [cs.get(n) for n in names]
ms = model.getMarkerSet()
mus = model.getMuscles()
bs = model.getBodySet()
Q = np.asarray(inp["q"], float)
mpos = np.zeros((Q.shape[0], ms.getSize(), 3))
lmt = np.zeros((Q.shape[0], mus.getSize()))
for r in range(Q.shape[0]):
    for c, v in zip(coords, Q[r]):
        c.setValue(state, float(v), False)
    model.realizePosition(state)
    for k in range(ms.getSize()):
        p = ms.get(k).getLocationInGround(state)
        mpos[r, k] = [p.get(0), p.get(1), p.get(2)]
    for k in range(mus.getSize()):
        lmt[r, k] = mus.get(k).getGeometryPath().getLength(state)
masses = np.array([bs.get(k).getMass() for k in range(bs.getSize())])
coms = np.array([[bs.get(k).getMassCenter().get(i) for i in range(3)]
                 for k in range(bs.getSize())])
save_outputs(coordinates=[cs.get(i).getName() for i in range(cs.getSize())],
             markers=[ms.get(k).getName() for k in range(ms.getSize())],
             muscles=[mus.get(k).getName() for k in range(mus.getSize())],
             bodies=[bs.get(k).getName() for k in range(bs.getSize())],
             marker_pos=mpos, lengths=lmt, masses=masses, coms=coms,
             total_mass=float(model.getTotalMass(state)),
             n_actuators=int(model.getActuators().getSize()))
