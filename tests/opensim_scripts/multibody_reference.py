"""OpenSim 4.6 reference for tests/test_osim.py: inverse dynamics (every ForceSet element
disabled, gravity on), marker positions and body poses at given states.

Inputs: model (path), names (coordinate names of q/u/udot columns), q, u, udot (N, n),
optional moment_arms (bool: also Muscle::computeMomentArm for every coordinate), optional
loads (list of {body, force, point, torque, force_in_ground, point_in_ground}: constant
PrescribedForces applied during the inverse dynamics).
Outputs: coordinates (OpenSim's coordinate order), locked, motion_types, markers, bodies,
muscles, forces, lengths (N, n_muscles) muscle-tendon lengths, moment_arms (N, nm, n),
tau (N, n) per column of the inputs, marker_pos (N, nm, 3), body_R (N, nb, 3, 3),
body_p (N, nb, 3).
"""
import numpy as np
import opensim as osim
from refio import load_inputs, save_outputs

inp = load_inputs()
model = osim.Model(inp["model"])
fs = model.getForceSet()
for i in range(fs.getSize()):
    fs.get(i).set_appliesForce(False)
# Optional constant PrescribedForces (kept enabled): the inverse dynamics then balances
# them, so the test can check swimopt's external loads.
for k, ld in enumerate(inp.get("loads", [])):
    pf = osim.PrescribedForce(f"load_{k}", model.getBodySet().get(ld["body"]))
    pf.setForceIsInGlobalFrame(bool(ld["force_in_ground"]))
    pf.setPointIsInGlobalFrame(bool(ld["point_in_ground"]))
    c = [osim.Constant(float(v)) for v in ld["force"] + ld["point"] + ld["torque"]]
    pf.setForceFunctions(c[0], c[1], c[2])
    pf.setPointFunctions(c[3], c[4], c[5])
    pf.setTorqueFunctions(c[6], c[7], c[8])
    model.addForce(pf)
# Locked coordinates would ignore setValue; inverse dynamics ignores constraints anyway.
cs = model.getCoordinateSet()
locked = [bool(cs.get(i).get_locked()) for i in range(cs.getSize())]
for i in range(cs.getSize()):
    cs.get(i).set_locked(False)
s = model.initSystem()
names = list(inp["names"])
coords = [cs.get(n) for n in names]
nu = s.getNU()
# u index of every coordinate: light up its speed and see which entry of u moves
uidx = []
for c in coords:
    s.setU(osim.Vector(nu, 0.0))
    c.setSpeedValue(s, 1.0)
    u = np.array([s.getU().get(k) for k in range(nu)])
    uidx.append(int(np.argmax(np.abs(u))))
solver = osim.InverseDynamicsSolver(model)
Q, U, A = inp["q"], inp["u"], inp["udot"]
N = Q.shape[0]
markers = model.getMarkerSet()
bodies = model.getBodySet()
tau = np.zeros((N, len(names)))
mpos = np.zeros((N, markers.getSize(), 3))
bR = np.zeros((N, bodies.getSize(), 3, 3))
bp = np.zeros((N, bodies.getSize(), 3))
muscles = model.getMuscles()
lmt = np.zeros((N, muscles.getSize()))
want_ma = bool(inp.get("moment_arms", False))
ma = np.zeros((N, muscles.getSize(), len(names)))
for k in range(N):
    for i, c in enumerate(coords):
        c.setValue(s, float(Q[k, i]), False)
    uv = osim.Vector(nu, 0.0)
    for i in range(len(names)):
        uv.set(uidx[i], float(U[k, i]))
    s.setU(uv)
    model.realizeVelocity(s)
    ud = osim.Vector(nu, 0.0)
    for i in range(len(names)):
        ud.set(uidx[i], float(A[k, i]))
    t = solver.solve(s, ud)
    for i in range(len(names)):
        tau[k, i] = t.get(uidx[i])
    for j in range(markers.getSize()):
        r = markers.get(j).getLocationInGround(s)
        mpos[k, j] = [r.get(0), r.get(1), r.get(2)]
    for j in range(muscles.getSize()):
        lmt[k, j] = muscles.get(j).getLength(s)
        if want_ma:
            for i, c in enumerate(coords):
                ma[k, j, i] = muscles.get(j).computeMomentArm(s, c)
    for j in range(bodies.getSize()):
        X = bodies.get(j).getTransformInGround(s)
        R = X.R()
        p = X.p()
        bR[k, j] = [[R.get(a, b) for b in range(3)] for a in range(3)]
        bp[k, j] = [p.get(0), p.get(1), p.get(2)]
save_outputs(
    coordinates=[cs.get(i).getName() for i in range(cs.getSize())],
    locked=[int(x) for x in locked],
    motion_types=[str(cs.get(i).getMotionType()) for i in range(cs.getSize())],
    markers=[markers.get(j).getName() for j in range(markers.getSize())],
    bodies=[bodies.get(j).getName() for j in range(bodies.getSize())],
    muscles=[muscles.get(j).getName() for j in range(muscles.getSize())],
    forces=[fs.get(i).getName() for i in range(fs.getSize())],
    lengths=lmt, moment_arms=ma, tau=tau, marker_pos=mpos, body_R=bR, body_p=bp)
