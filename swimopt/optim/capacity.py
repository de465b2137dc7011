"""Muscle capacity, honest reserves, and where the joint moments come from.

Three diagnostics of a static optimisation (or any motion with muscles):

:func:`capacity_from_frames` (and :func:`swimopt.optim.static.muscle_capacity`)
    For every *actuated* coordinate (one on which some muscle produces a generalized
    force) and frame, the largest positive and negative generalized force the muscles
    can produce at the frame's fibre lengths and velocities (rigid tendon), beside the
    required net moment.
:func:`reserve_check`
    How much of each actuated coordinate's net moment the reserves (every non-muscle
    actuator acting on it) carried: per joint the RMS ratio (the measure the dynamic
    kinds report, :func:`reserve_ratios`) and the frames where a reserve exceeds 5 % of
    the joint's net moment -- OpenSim's "model appears too weak" made quantitative.
:func:`moment_decomposition`
    The net moments split into the inertia of the segments, gravity, each group of
    external loads (for a swimmer: the SWUM terms added mass, normal and tangential
    drag, buoyancy) and the passive elements. Inverse dynamics is affine in the
    external wrenches and, at zero velocity and acceleration, reduces to the gravity
    term, so ``ID(q, u, u', W) = [ID(q, u, u', 0) - ID(q, 0, 0, 0)] + ID(q, 0, 0, 0)
    + sum_g [ID(q, 0, 0, W_g) - ID(q, 0, 0, 0)]`` exactly.

Two envelopes, and why both are stored
--------------------------------------
``capacity/max_positive|max_negative`` (:class:`Capacity`) are per coordinate *in
isolation*: the extremes of one coordinate's muscle moment with the other coordinates'
moments left free (OpenSim's "maximum isometric moment" at zero velocity; validated
against OpenSim). A required moment outside them needs a reserve at that coordinate
whatever the muscles do elsewhere, but inside them it may still be impossible jointly:
a biarticular muscle cannot give its full moment at the hip while the knee needs the
opposite one. :func:`joint_capacity_of` therefore solves, per frame, the LP over all
actuated coordinates at once (activations in their bounds, muscle moments plus passive
forces plus reserves equal the required moments) for the reserves the muscles need
(:class:`JointCapacity`), and stores ``capacity/joint_max_positive|joint_max_negative``,
the *conditional* envelope: coordinate j's muscle moment range while every other
coordinate gets its required moment less that LP's reserve there. With it the flags
mean what they say: the required moment lies in the conditional envelope at every
frame the muscles can do without reserves, its distance from it is that LP's reserve
at j (exactly, by the LP's optimality), and it lies outside the envelope widened by the
5 % flag threshold exactly at the *beyond capacity* flags. A criterion's flag where the
LP needs no reserve above the threshold is the *criterion's choice*: reserves are priced
finitely, so a criterion (power:3 pricing large activations steeply) may prefer a small
reserve to a muscle the LP would use.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from scipy import sparse
from scipy.optimize import linprog
from scipy.sparse.csgraph import connected_components

from ..core.errors import ConfigError, SolveError
from ..model.model import BodyLoad, Model
from ..results.result import Series

__all__ = ["RESERVE_THRESHOLD", "Capacity", "capacity_from_frames", "capacity_of",
           "JointCapacity", "joint_capacity_of", "joint_capacity_from_frames",
           "reserve_scale",
           "check_of", "reserve_moments", "reserve_ratios", "ReserveCheck", "reserve_check",
           "too_weak_message", "time_intervals", "moment_decomposition",
           "capacity_series", "reserve_entries", "check_max_reserve_ratio"]

#: A reserve above this fraction of its joint's net moment flags the frame.
RESERVE_THRESHOLD = 0.05


@dataclass(frozen=True)
class Capacity:
    """Generalized-force envelope of the muscles over the actuated coordinates.

    coordinates : names of the actuated coordinates (a subset of the frames' balanced
        coordinates, in their order); columns : their indices among those
    max_positive, max_negative, required : (N, k) N m or N; ``required`` is what
        muscles and reserves must supply (inverse dynamics minus passive elements)
    """

    time: np.ndarray
    coordinates: tuple[str, ...]
    columns: tuple[int, ...]
    max_positive: np.ndarray
    max_negative: np.ndarray
    required: np.ndarray

    def outside(self, margin: np.ndarray | float = 0.0) -> np.ndarray:
        """(N, k) bool: the required moment beyond the envelope widened by ``margin``."""
        return ((self.required > self.max_positive + margin) |
                (self.required < self.max_negative - margin))


def _actuated(A: np.ndarray, m: int) -> list[int]:
    """Columns of the balanced coordinates on which some muscle acts: a generalized
    force per unit activation above 1e-8 of the largest one (a free base's rotations
    pick up rounding-level moment arms, ~1e-12 N m, from muscles that span two of its
    descendants)."""
    if m == 0:
        return []
    a = np.abs(A[:, :, :m]).max(axis=(0, 2))
    return [j for j in range(a.size) if a[j] > 1e-8 * a.max()]


def _bound(v, N: int, m: int) -> np.ndarray:
    v = np.asarray(v, float)
    return np.broadcast_to(v[..., :m] if v.ndim == 1 else v[:, :m], (N, m))


def capacity_from_frames(sf) -> Capacity:
    """Muscle capacity at the frames ``sf`` (a :class:`swimopt.optim.static.SOFrames` of
    :func:`swimopt.optim.static.build_recruitment_frames`).

    With a rigid tendon each muscle's tendon force is affine in its activation,
    ``F_i = a_i F_active,i + F_passive,i`` (``F_active`` = ``force_per_control``, the
    force at a = 1 minus the force at a = 0, at the frame's l_MT and v_MT; ``F_passive``
    the passive fibre force, 0 in OpenSim mode or when ignored), and its generalized
    force on coordinate j is ``r_ij F_i``. Over the box ``a_min <= a_i <= 1`` the
    extremes of ``sum_i r_ij F_i`` are therefore, per coordinate j and frame::

        max_positive_j = sum_i r_ij F_passive,i + sum_i max(r_ij F_active,i a_min,i,
                                                            r_ij F_active,i)
        max_negative_j = sum_i r_ij F_passive,i + sum_i min(r_ij F_active,i a_min,i,
                                                            r_ij F_active,i)

    the exact optimum of the LP "max / min the moment about j" for that coordinate in
    isolation (the other coordinates' moments left free): what OpenSim users compute
    as the "maximum isometric moment" (at zero velocity) of a joint. Reserves and other
    actuators are not counted. Coordinates no muscle acts on are left out.
    """
    fr = sf.frames
    return capacity_of(fr.time, fr.coordinates, fr.A, fr.n_muscles, fr.lb, fr.ub, sf.tau,
                       fr.b)


def capacity_of(time, coordinates: Sequence[str], A: np.ndarray, n_muscles: int, lb, ub,
                tau: np.ndarray, b: np.ndarray) -> Capacity:
    """:func:`capacity_from_frames` on the arrays of the per-frame equilibrium
    ``A x = b`` (:class:`swimopt.optim.recruitment.RecruitmentFrames` layout: A (N, k, nx),
    muscles first; lb, ub (nx,) or (N, nx); tau (N, k) the required moments; b = tau
    minus the passive fibre forces' moments), e.g. a
    :class:`swimopt.optim.inverse.InverseData`'s."""
    A = np.asarray(A, float)
    N, m = A.shape[0], int(n_muscles)
    cols = _actuated(A, m)
    Am = A[:, cols, :m]                                            # r_ij F_active,i
    lo = _bound(lb, N, m)[:, None, :] * Am
    hi = _bound(ub, N, m)[:, None, :] * Am
    # sum_i r_ij F_passive,i: b = tau - R F_passive (build_recruitment_frames)
    pas = (np.asarray(tau, float) - np.asarray(b, float))[:, cols]
    return Capacity(time=np.asarray(time, float),
                    coordinates=tuple(coordinates[j] for j in cols),
                    columns=tuple(cols),
                    max_positive=pas + np.maximum(lo, hi).sum(axis=2),
                    max_negative=pas + np.minimum(lo, hi).sum(axis=2),
                    required=np.asarray(tau, float)[:, cols])


#: Reserves (as fractions of their joint's moment scale, :func:`reserve_scale`) up to
#: this are "none" in :class:`JointCapacity`: ten times HiGHS's default primal
#: feasibility tolerance (1e-7) on the LP's rows, which are scaled to that measure.
_LP_ZERO = 1e-6


def reserve_scale(net: np.ndarray) -> np.ndarray:
    """(N, k) the moment a reserve is measured against: ``max(|net|, RMS(net))`` per
    coordinate (RMS over the frames; see :class:`ReserveCheck`), floored at 1e-9 N m
    (a coordinate whose required moment is identically zero)."""
    net = np.atleast_2d(np.asarray(net, float))
    rms = np.sqrt(np.mean(net ** 2, axis=0))
    return np.maximum(np.maximum(np.abs(net), rms), 1e-9)


@dataclass(frozen=True)
class JointCapacity:
    """Whether the muscles can produce all actuated coordinates' required moments of a
    frame at once (:func:`joint_capacity_of`).

    coordinates, columns : as :class:`Capacity`; time (N,) s
    required : (N, k) N m or N, what muscles and reserves must supply
    reserve : (N, k) the reserves the joint LP needs (required minus the muscle and
        passive moments at its optimum), N m or N; 0 at every coordinate of a frame
        the muscles can do alone
    scale : (N, k) :func:`reserve_scale` of ``required``, the flags' measure
    threshold : fraction of ``scale`` above which a reserve is "beyond capacity"
    max_positive, max_negative : (N, k) the conditional envelope: coordinate j's muscle
        moment range (passive forces included) over the activations that give every
        other coordinate k its ``required - reserve``. ``required`` lies inside it where
        ``reserve`` is 0 and is ``|reserve|`` away from it elsewhere.
    """

    time: np.ndarray
    coordinates: tuple[str, ...]
    columns: tuple[int, ...]
    required: np.ndarray
    reserve: np.ndarray
    scale: np.ndarray
    threshold: float
    max_positive: np.ndarray
    max_negative: np.ndarray

    def beyond(self, threshold: float | None = None) -> np.ndarray:
        """(N, k) bool: the joint LP needs a reserve above ``threshold`` (default: its
        own) times the joint's moment scale: the muscles cannot produce the frame's
        moments there, whatever the criterion."""
        th = self.threshold if threshold is None else float(threshold)
        return np.abs(self.reserve) > (th + _LP_ZERO) * self.scale

    @property
    def feasible(self) -> np.ndarray:
        """(N,) bool: frames the muscles can do without any reserve."""
        return ~(np.abs(self.reserve) > _LP_ZERO * self.scale).any(axis=1)

    @property
    def total(self) -> np.ndarray:
        """(N,) sum over the coordinates of |reserve|, N m or N."""
        return np.abs(self.reserve).sum(axis=1)

    def distance(self) -> np.ndarray:
        """(N, k) how far ``required`` lies outside [max_negative, max_positive] (0
        inside), N m or N."""
        return np.maximum(np.maximum(self.required - self.max_positive,
                                     self.max_negative - self.required), 0.0)

    def summary(self) -> dict:
        """JSON-able: frames the muscles can do alone, the largest total reserve, and per
        coordinate beyond capacity its frames, times and the reserve needed."""
        bey = self.beyond()
        out = []
        for j, c in enumerate(self.coordinates):
            rows = np.flatnonzero(bey[:, j])
            if rows.size:
                out.append({"coordinate": c, "n_frames": int(rows.size),
                            "times": [float(self.time[i]) for i in rows],
                            "intervals": [list(iv) for iv in
                                          time_intervals(self.time, bey[:, j])],
                            "peak_reserve": float(np.abs(self.reserve[rows, j]).max()),
                            "peak_fraction": float((np.abs(self.reserve[rows, j])
                                                    / self.scale[rows, j]).max())})
        return {"threshold": self.threshold,
                "n_jointly_feasible_frames": int(self.feasible.sum()),
                "n_beyond_capacity_frames": int(bey.any(axis=1).sum()),
                "max_total_reserve": float(self.total.max()) if self.total.size else 0.0,
                "beyond_capacity": out}


#: HiGHS (scipy.optimize.linprog) options of the capacity LPs. No presolve: each LP is
#: a stack of small independent blocks, which presolve cannot shrink and only delays
#: (measured with it: 1.3-1.5x the time on the Gait2392 and swimmer frames).
_HIGHS = {"presolve": False}


def _linprog(c, where: str, **kw):
    res = linprog(c, method="highs", options=_HIGHS, **kw)
    if res.status != 0:
        raise SolveError(f"the muscle-capacity LP failed: {res.message}", where=where,
                         hint="the frame's moment arms and activation bounds must be "
                         "finite")
    return res


def _block_diagonal(M: np.ndarray) -> sparse.csc_array:
    """(F k, F m) sparse block-diagonal matrix of the F blocks M (F, k, m)."""
    F, k, m = M.shape
    n, i, c = np.nonzero(M)
    return sparse.csc_array((M[n, i, c], (n * k + i, n * m + c)), shape=(F * k, F * m))


def _where(time: np.ndarray) -> str:
    return (f"t = {time[0]:.6g} s" if time.size == 1 else
            f"t = {time[0]:.6g}-{time[-1]:.6g} s")


def _least_reserve(M: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                   threshold: float, where: str) -> np.ndarray:
    """The activations a* (F, m) of :func:`joint_capacity_of`'s least-reserve LP (and,
    where a reserve exceeds ``threshold``, its lexicographic re-solve) at F frames.

    M (F, k, m) and b (F, k) are scaled to the flag measure (rows divided by the scale).
    The frames' LPs share no variable, so they are solved as one block-diagonal LP
    (variables ordered a, r+, r-, e over all frames): its optimum is every frame's own
    optimum, to HiGHS's tolerances, which hold per row and column, i.e. per frame.
    """
    F, k, m = M.shape
    Fk = F * k
    I = sparse.eye_array(Fk, format="csc")
    zero = np.zeros(F * m)
    free = np.full(2 * Fk, np.inf)
    # min sum |r~|, r~ = r+ - r- (reserve / scale): the muscles alone iff 0
    A0 = sparse.hstack([_block_diagonal(M), I, -I], format="csc")
    bounds0 = np.c_[np.r_[lo.ravel(), np.zeros(2 * Fk)], np.r_[hi.ravel(), free]]
    x = _linprog(np.r_[zero, np.ones(2 * Fk)], where, A_eq=A0, b_eq=b.ravel(),
                 bounds=bounds0).x
    a = x[:F * m].reshape(F, m)
    r = (x[F * m:F * m + Fk] - x[F * m + Fk:]).reshape(F, k)
    hard = np.flatnonzero(np.abs(r).max(axis=1, initial=0.0) > threshold)
    if hard.size:
        # some reserve above the threshold: first minimise the reserve *beyond* the
        # threshold, e >= |r~| - threshold, so a frame is called beyond capacity only
        # if no allocation keeps every reserve within it; then, at that excess, the
        # least total reserve (lexicographic, two LPs)
        H = hard.size
        Hk = H * k
        I = sparse.eye_array(Hk, format="csc")
        Z = sparse.csc_array((Hk, Hk))
        A1_eq = sparse.hstack([_block_diagonal(M[hard]), I, -I, Z], format="csc")
        A1_ub = sparse.hstack([sparse.csc_array((Hk, H * m)), I, I, -I], format="csc")
        bounds1 = np.c_[np.r_[lo[hard].ravel(), np.zeros(3 * Hk)],
                        np.r_[hi[hard].ravel(), np.full(3 * Hk, np.inf)]]
        b1 = b[hard].ravel()
        c1 = np.r_[np.zeros(H * m + 2 * Hk), np.ones(Hk)]
        e = _linprog(c1, where, A_eq=A1_eq, b_eq=b1, A_ub=A1_ub,
                     b_ub=np.full(Hk, threshold), bounds=bounds1).x[H * m + 2 * Hk:]
        # each frame's least excess, the block's own optimum
        excess = e.reshape(H, k).sum(axis=1)
        per_frame = sparse.kron(sparse.eye_array(H), np.ones((1, k)), format="csc")
        A2_ub = sparse.vstack([A1_ub, sparse.hstack(
            [sparse.csc_array((H, H * m + 2 * Hk)), per_frame])], format="csc")
        b2_ub = np.r_[np.full(Hk, threshold), excess + 1e-9]
        c2 = np.r_[np.zeros(H * m), np.ones(2 * Hk), np.zeros(Hk)]
        a[hard] = _linprog(c2, where, A_eq=A1_eq, b_eq=b1, A_ub=A2_ub, b_ub=b2_ub,
                           bounds=bounds1).x[:H * m].reshape(H, m)
    return np.clip(a, lo, hi)


class _Envelope:
    """The conditional envelope's LPs of :func:`joint_capacity_of` as block-diagonal
    LPs: per frame one block per coordinate j and sense (max, min), ``M_j a`` over the
    box subject to ``M_i a = target_i`` for the other coordinates i of j's component.

    The components are those of the coordinates linked by a muscle acting on both (at
    any frame): a muscle of another component has no moment on j and its rows involve
    none of j's muscles, so leaving them out (the activations a* satisfy them) changes
    neither the optimum nor its value. The blocks share no variable, so the stacked LP's
    optimum is every block's own optimum (HiGHS's tolerances hold per row and column,
    i.e. per block).
    """

    def __init__(self, M: np.ndarray):
        _, k, m = M.shape
        on = (M != 0).any(axis=0)                                    # (k, m)
        link = on.astype(float) @ on.T.astype(float)
        _, comp = connected_components(sparse.csr_array(link), directed=False)
        # per block (j, sense), in one frame's stack: its rows (coordinates R), columns
        # (muscles C), objective (flat indices of M_j's entries, signed) and the
        # entries of M[R][:, C] (flat indices into M, row and column in the stack)
        rows, cols, obj, sign, ent_i, ent_r, ent_c = [], [], [], [], [], [], []
        nr = nc = 0
        for j in range(k):
            R = np.flatnonzero((comp == comp[j]) & (np.arange(k) != j))
            C = np.flatnonzero(on[comp == comp[j]].any(axis=0))
            for sense in (-1.0, 1.0):                    # max M_j a = -min -M_j a; min
                rows.append(R)
                cols.append(C)
                obj.append(j * m + C)
                sign.append(np.full(C.size, sense))
                ent_i.append((R[:, None] * m + C[None, :]).ravel())
                ent_r.append(np.repeat(nr + np.arange(R.size), C.size))
                ent_c.append(np.tile(nc + np.arange(C.size), R.size))
                nr += R.size
                nc += C.size
        self.shape = (nr, nc)                                        # one frame's
        self.rows, self.cols = np.concatenate(rows), np.concatenate(cols)
        self.obj, self.sign = np.concatenate(obj), np.concatenate(sign)
        self.starts = np.cumsum([0] + [C.size for C in cols])[:-1]
        self.ent_i, self.ent_r = np.concatenate(ent_i), np.concatenate(ent_r)
        self.ent_c = np.concatenate(ent_c)
        self.k, self.m = k, m

    def solve(self, M: np.ndarray, target: np.ndarray, lo: np.ndarray, hi: np.ndarray,
              where: str) -> tuple[np.ndarray, np.ndarray]:
        """Max and min (F, k) of ``M_j a`` at F frames (M (F, k, m), target (F, k))."""
        F = M.shape[0]
        nr, nc = self.shape
        flat = M.reshape(F, -1)
        val = flat[:, self.ent_i]
        keep = val != 0
        f = np.arange(F)[:, None]
        A = sparse.csc_array((val[keep], ((f * nr + self.ent_r)[keep],
                                          (f * nc + self.ent_c)[keep])),
                             shape=(F * nr, F * nc))
        c = (self.sign * flat[:, self.obj]).ravel()
        bounds = np.c_[lo[:, self.cols].ravel(), hi[:, self.cols].ravel()]
        x = _linprog(c, where, A_eq=A, b_eq=target[:, self.rows].ravel(),
                     bounds=bounds).x
        v = np.add.reduceat((c * x).reshape(F, nc), self.starts, axis=1)
        v = v.reshape(F, self.k, 2)
        return -v[:, :, 0], v[:, :, 1]


#: Frames per stacked LP, least reserve and envelope (measured fastest; larger stacks
#: cost more per simplex iteration than they save in per-call overhead).
_LEAST_RESERVE_FRAMES = 64
_ENVELOPE_FRAMES = 4


def _located(solve, start: int, stop: int):
    """``solve(slice(start, stop))``; when that stacked LP fails, the frames one at a
    time: the error then names the first failing frame's time, and when every frame
    solves alone (the stack failed numerically, e.g. at HiGHS's iteration limit) their
    results are returned (arrays, or tuples of arrays, stacked along the frames)."""
    try:
        return solve(slice(start, stop))
    except SolveError:
        parts = [solve(slice(n, n + 1)) for n in range(start, stop)]
    if isinstance(parts[0], tuple):
        return tuple(np.concatenate(p, axis=0) for p in zip(*parts))
    return np.concatenate(parts, axis=0)


def joint_capacity_of(time, coordinates: Sequence[str], A: np.ndarray, n_muscles: int,
                      lb, ub, tau: np.ndarray, b: np.ndarray,
                      threshold: float = RESERVE_THRESHOLD) -> JointCapacity:
    """Per frame, can the muscles produce every actuated coordinate's required moment
    at once? (arrays as :func:`capacity_of`.)

    For frame n, with ``M = A[n, cols, :m]`` (generalized force per unit activation)
    and ``s`` = :func:`reserve_scale`, the LP (scipy.optimize.linprog, HiGHS)::

        min sum_j (r+_j + r-_j)   s.t.  M a / s + r+ - r- = b / s,
                                        lb <= a <= ub,  r+, r- >= 0

    gives the least total reserve, as fractions of each joint's moment scale (the
    measure of the flags, so that a reserve of 0.3 N m on knee rotation, net moment
    3 N m, is not traded 1:1 against one on the hip at 100 N m); 0 iff the muscles do
    the frame alone. When a reserve there exceeds ``threshold``, the frame is solved
    again lexicographically: first the least reserve beyond the threshold
    (``sum_j max(0, |r~_j| - threshold)``), then at that the least total. A coordinate is
    *beyond capacity* (:meth:`JointCapacity.beyond`) where this optimum still needs a
    reserve above the threshold: no activation pattern keeps every reserve of the frame
    within it. The reserves are ``b - M a*`` at the optimum's activations.

    The conditional envelope at j maximises / minimises ``M_j a`` (plus the passive
    moment) over the box with ``M_k a = M_k a*`` for every k != j (2k LPs). Since the
    objective is strictly increasing in each |r_j|, any activation giving coordinate j
    a moment nearer its requirement while the others keep theirs would improve the
    optimum: the required moment's distance from that envelope is |r_j| exactly.

    The LPs of different frames (and the envelope's 2k LPs of a frame) share no
    variable, so they are stacked into block-diagonal LPs, one HiGHS call for the
    least-reserve LPs of up to 64 frames (and one per lexicographic stage) and one per
    4 frames for the envelopes (:class:`_Envelope`), which is what makes this fast:
    a single small LP costs HiGHS far less than scipy's per-call set-up. The optimum of
    a stack is each block's own optimum. Given a*, the envelope is unique in value even
    where its optimal activations are not; where the least-reserve LP has tied optima
    (degenerate frames), which a* HiGHS returns may depend on the frames that share
    its stack.
    """
    A = np.asarray(A, float)
    N, m = A.shape[0], int(n_muscles)
    cols = _actuated(A, m)
    k = len(cols)
    tau = np.asarray(tau, float)
    req = tau[:, cols]
    pas = (tau - np.asarray(b, float))[:, cols]
    s = reserve_scale(req) if k else np.zeros((N, 0))
    lo, hi = _bound(lb, N, m), _bound(ub, N, m)
    time = np.asarray(time, float)
    th = float(threshold)
    res, top, bot = np.zeros((N, k)), np.zeros((N, k)), np.zeros((N, k))
    if k and N:
        Am = A[:, cols, :m]
        M = Am / s[:, :, None]                       # rows scaled to the flag measure
        bs = (req - pas) / s
        a = np.empty((N, m))
        for n0 in range(0, N, _LEAST_RESERVE_FRAMES):
            n1 = min(N, n0 + _LEAST_RESERVE_FRAMES)
            a[n0:n1] = _located(lambda f: _least_reserve(M[f], bs[f], lo[f], hi[f], th,
                                                         _where(time[f])), n0, n1)
        res = req - pas - np.einsum("nkm,nm->nk", Am, a)
        target = np.einsum("nkm,nm->nk", M, a)       # the others' muscle moments
        env = _Envelope(M)
        for n0 in range(0, N, _ENVELOPE_FRAMES):
            n1 = min(N, n0 + _ENVELOPE_FRAMES)
            t_, b_ = _located(lambda f: env.solve(M[f], target[f], lo[f], hi[f],
                                                  _where(time[f])), n0, n1)
            top[n0:n1] = pas[n0:n1] + t_ * s[n0:n1]
            bot[n0:n1] = pas[n0:n1] + b_ * s[n0:n1]
    return JointCapacity(time, tuple(coordinates[j] for j in cols), tuple(cols), req, res,
                         s, th, top, bot)


def joint_capacity_from_frames(sf, threshold: float = RESERVE_THRESHOLD) -> JointCapacity:
    """:func:`joint_capacity_of` at the frames ``sf`` (as :func:`capacity_from_frames`)."""
    fr = sf.frames
    return joint_capacity_of(fr.time, fr.coordinates, fr.A, fr.n_muscles, fr.lb, fr.ub,
                             sf.tau, fr.b, threshold)


# ---------------------------------------------------------------------------------
# reserves
# ---------------------------------------------------------------------------------
def reserve_moments(sf, x: np.ndarray) -> np.ndarray:
    """(N, k) generalized force of every non-muscle actuator (reserves, coordinate,
    point and torque actuators) on the balanced coordinates at controls ``x``
    (N, nx)."""
    m = sf.frames.n_muscles
    return np.einsum("nka,na->nk", np.asarray(sf.frames.A)[:, :, m:],
                     np.asarray(x)[:, m:])


def reserve_ratios(reserve: np.ndarray, net: np.ndarray, names: Sequence[str]
                   ) -> tuple[dict[str, float], float, float]:
    """Reserve RMS over net-moment RMS per coordinate, their maximum (the worst joint)
    and the ratio of all coordinates pooled (sqrt of summed mean squares).

    reserve, net : (N, k) reserve generalized forces and net moments (N m or N) of the
    coordinates ``names``. A coordinate with zero net moment gets NaN.
    """
    reserve, net = np.atleast_2d(reserve), np.atleast_2d(net)
    ratio, num, den = {}, 0.0, 0.0
    for j, s in enumerate(names):
        res_rms = float(np.sqrt(np.mean(reserve[:, j] ** 2)))
        mom_rms = float(np.sqrt(np.mean(net[:, j] ** 2)))
        ratio[s] = res_rms / mom_rms if mom_rms > 0 else math.nan
        num += res_rms ** 2
        den += mom_rms ** 2
    finite = [v for v in ratio.values() if math.isfinite(v)]
    return (ratio, max(finite) if finite else 0.0,
            math.sqrt(num / den) if den > 0 else 0.0)


def time_intervals(time: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """Runs of consecutive True frames as (first time, last time), s."""
    idx = np.flatnonzero(np.asarray(mask, bool))
    out = []
    if idx.size:
        starts = [idx[0]] + [b for a, b in zip(idx[:-1], idx[1:]) if b != a + 1]
        ends = [a for a, b in zip(idx[:-1], idx[1:]) if b != a + 1] + [idx[-1]]
        out = [(float(time[a]), float(time[b])) for a, b in zip(starts, ends)]
    return out


def _excess(reserve: np.ndarray, net: np.ndarray, threshold: float) -> np.ndarray:
    """(N, k) ``|reserve| > threshold max(|net|, RMS(net))`` (see :class:`ReserveCheck`)."""
    rms = np.sqrt(np.mean(net ** 2, axis=0))
    return np.abs(reserve) > threshold * np.maximum(np.abs(net), rms)


def _runs_of(time: np.ndarray, mask: np.ndarray) -> dict:
    rows = np.flatnonzero(mask)
    return {"n_frames": int(rows.size), "times": [float(time[i]) for i in rows],
            "intervals": [list(iv) for iv in time_intervals(time, mask)]}


@dataclass(frozen=True)
class ReserveCheck:
    """How much the reserves carried on the actuated coordinates.

    coordinates : actuated coordinate names; time (N,) s
    reserve, net : (N, k) reserve generalized force and required net moment, N m or N
    ratio : per coordinate reserve RMS / net-moment RMS; ratio_max (worst joint),
        ratio_all (pooled)
    excess : (N, k) bool, ``|reserve| > threshold max(|net|, RMS(net))``: the reserve
        exceeds the threshold fraction of the joint's net moment at the frame, or, where
        the net moment passes through zero, of its RMS over the motion (otherwise any
        rounding-level reserve at a zero crossing would flag)
    needed : (N, k) or None, the reserves the muscles cannot avoid
        (:attr:`JointCapacity.reserve`); with it each flag is of one of two kinds:
        *beyond capacity* (:attr:`beyond_capacity`: the joint LP needs a reserve above
        the threshold there too, the muscles cannot produce the frame's moments) or the
        *criterion's choice* (:attr:`criterion_choice`: the muscles could keep it within
        the threshold, the criterion preferred the reserve)
    """

    time: np.ndarray
    coordinates: tuple[str, ...]
    reserve: np.ndarray
    net: np.ndarray
    ratio: Mapping[str, float]
    ratio_max: float
    ratio_all: float
    excess: np.ndarray
    threshold: float = RESERVE_THRESHOLD
    needed: np.ndarray | None = None

    def beyond(self, threshold: float | None = None) -> np.ndarray | None:
        """(N, k) bool: the muscles cannot keep the reserve within ``threshold``
        (default: the check's) at the frame and coordinate, whatever the criterion
        (``|needed| > threshold max(|net|, RMS(net))``, as :meth:`JointCapacity.beyond`);
        None without ``needed``. For another threshold than the joint LP's own this
        reads that LP's allocation, which minimised the reserve beyond its own."""
        if self.needed is None:
            return None
        th = self.threshold if threshold is None else float(threshold)
        return np.abs(self.needed) > (th + _LP_ZERO) * reserve_scale(self.net)

    @property
    def beyond_capacity(self) -> np.ndarray | None:
        """(N, k) bool: the flags where the model is too weak (None without ``needed``)."""
        b = self.beyond()
        return None if b is None else self.excess & b

    @property
    def criterion_choice(self) -> np.ndarray | None:
        """(N, k) bool: the flags the muscles could have avoided (None without
        ``needed``)."""
        b = self.beyond()
        return None if b is None else self.excess & ~b

    @property
    def muscle_feasible(self) -> np.ndarray:
        """(N,) bool: frames where no reserve exceeds the threshold."""
        return ~self.excess.any(axis=1)

    @property
    def worst(self) -> str | None:
        fin = {k: v for k, v in self.ratio.items() if math.isfinite(v)}
        return max(fin, key=fin.get) if fin else None

    def flagged(self, threshold: float | None = None) -> list[dict]:
        """Per coordinate with frames over ``threshold`` (default: the check's): its
        name, RMS ratio, peak per-frame ratio, frame count, times and intervals (s).
        With ``needed`` also ``kind`` ("beyond capacity", "criterion's choice" or
        "both"), ``beyond_capacity`` (frames, times, intervals, and ``needed``: the
        largest reserve the muscles cannot avoid there) and ``criterion_choice``
        (frames, times, intervals, ``peak_reserve``: the largest reserve the criterion
        chose)."""
        ex = self.excess if threshold is None else _excess(self.reserve, self.net,
                                                           threshold)
        bey = self.beyond(threshold)
        out = []
        for j, c in enumerate(self.coordinates):
            rows = np.flatnonzero(ex[:, j])
            if not rows.size:
                continue
            with np.errstate(divide="ignore", invalid="ignore"):
                per = np.abs(self.reserve[rows, j]) / np.abs(self.net[rows, j])
            out.append({"coordinate": c, "reserve_ratio": float(self.ratio[c]),
                        # None where the net moment is 0 at every flagged frame
                        "peak_frame_ratio": float(np.nanmax(np.where(np.isfinite(per), per,
                                                                      np.nan)))
                        if np.isfinite(per).any() else None,
                        "peak_reserve": float(np.abs(self.reserve[rows, j]).max()),
                        "n_frames": int(rows.size),
                        "times": [float(self.time[i]) for i in rows],
                        "intervals": [list(iv) for iv in
                                      time_intervals(self.time, ex[:, j])]})
            if bey is None:
                continue
            hard, soft = ex[:, j] & bey[:, j], ex[:, j] & ~bey[:, j]
            out[-1]["kind"] = ("both" if hard.any() and soft.any() else
                               "beyond capacity" if hard.any() else "criterion's choice")
            out[-1]["beyond_capacity"] = dict(
                _runs_of(self.time, hard),
                needed=float(np.abs(self.needed[hard, j]).max()) if hard.any() else 0.0)
            out[-1]["criterion_choice"] = dict(
                _runs_of(self.time, soft),
                peak_reserve=float(np.abs(self.reserve[soft, j]).max()) if soft.any()
                else 0.0)
        return out

    def summary(self) -> dict:
        """JSON-able: ratio_max, worst joint, per-joint ratios, flagged joints with
        times, and the muscle-feasible frame count."""
        return {"reserve_ratio_max": self.ratio_max, "reserve_ratio_all": self.ratio_all,
                "worst_coordinate": self.worst, "threshold": self.threshold,
                "reserve_ratio": {k: (v if math.isfinite(v) else None)
                                  for k, v in self.ratio.items()},
                "n_flagged_frames": int((~self.muscle_feasible).sum()),
                "n_muscle_feasible_frames": int(self.muscle_feasible.sum()),
                **({} if self.needed is None else {
                    "n_beyond_capacity_frames": int(self.beyond_capacity.any(axis=1).sum()),
                    "n_criterion_choice_frames": int(self.criterion_choice.any(axis=1)
                                                     .sum())}),
                "flagged": self.flagged()}


def reserve_check(sf, x: np.ndarray, threshold: float = RESERVE_THRESHOLD,
                  joint: JointCapacity | None = None) -> ReserveCheck:
    """:class:`ReserveCheck` of the solution ``x`` (N, nx) on the frames ``sf``: the
    reserves are every non-muscle actuator's generalized force on an actuated
    coordinate (:func:`reserve_moments`), the net moment the required one (``sf.tau``);
    the ratio is that of :func:`reserve_ratios`. With ``joint`` (the frames'
    :func:`joint_capacity_from_frames`) the flags are classified."""
    fr = sf.frames
    return check_of(fr.time, fr.coordinates, fr.A, fr.n_muscles, sf.tau, x, threshold,
                    joint)


def check_of(time, coordinates: Sequence[str], A: np.ndarray, n_muscles: int,
             tau: np.ndarray, x: np.ndarray, threshold: float = RESERVE_THRESHOLD,
             joint: JointCapacity | None = None) -> ReserveCheck:
    """:func:`reserve_check` on the arrays of ``A x = b`` (as :func:`capacity_of`) and
    the controls x (N, nx), muscles first."""
    A = np.asarray(A, float)
    m = int(n_muscles)
    cols = _actuated(A, m)
    names = tuple(coordinates[j] for j in cols)
    res = np.einsum("nka,na->nk", A[:, :, m:], np.asarray(x, float)[:, m:])[:, cols]
    net = np.asarray(tau, float)[:, cols]
    ratio, rmax, rall = reserve_ratios(res, net, names)
    if joint is not None and (joint.coordinates != names or joint.reserve.shape != res.shape):
        raise ValueError("the joint capacity is of other frames or coordinates")
    return ReserveCheck(np.asarray(time, float), names, res, net, ratio, rmax, rall,
                        _excess(res, net, threshold), threshold,
                        None if joint is None else joint.reserve)


def check_max_reserve_ratio(value, where: str) -> float:
    """``value`` as a reserve-ratio limit in (0, 1], else a ConfigError at ``where``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{value!r} is not a number", where=where,
                          expected="a reserve ratio in (0, 1], e.g. 0.05") from None
    if isinstance(value, bool) or not (0.0 < v <= 1.0):
        raise ConfigError(f"reserve ratio {value!r} is outside (0, 1]", where=where,
                          expected="a reserve RMS / net-moment RMS limit in (0, 1], "
                          "e.g. 0.05")
    return v


def too_weak_message(check: ReserveCheck, limit: float) -> str | None:
    """A warning when some joint's reserve RMS ratio exceeds ``limit`` (OpenSim's "model
    appears too weak"): the joints, their ratios and the times where the reserve
    exceeds ``limit`` times the joint's net moment (as :attr:`ReserveCheck.excess`),
    with the check's ``needed`` split into the times beyond the muscles' capacity (the
    model is too weak there) and the criterion's choice (the muscles could; the size of
    the reserves it chose); None when every joint is within."""
    over = [c for c in check.coordinates
            if math.isfinite(check.ratio[c]) and check.ratio[c] > limit]
    if not over:
        return None

    def times(intervals):
        return ", ".join(f"{a:.3f}" if a == b else f"{a:.3f}-{b:.3f}" for a, b in intervals)

    parts, weak = [], False
    for f in check.flagged(limit):
        if f["coordinate"] not in over:
            continue
        head = (f"{f['coordinate']} (reserve RMS {f['reserve_ratio']:.1%} of the net "
                f"moment, peak {f['peak_reserve']:.3g}")
        if "kind" not in f:
            parts.append(f"{head}; t = {times(f['intervals'])} s)")
            continue
        hard, soft = f["beyond_capacity"], f["criterion_choice"]
        kinds = []
        if hard["n_frames"]:
            weak = True
            kinds.append(f"beyond the muscles' capacity at t = {times(hard['intervals'])} s"
                         f" (the muscles cannot avoid reserves up to {hard['needed']:.3g})")
        if soft["n_frames"]:
            kinds.append(f"the criterion's choice at t = {times(soft['intervals'])} s (the "
                         "muscles could, the criterion preferred reserves up to "
                         f"{soft['peak_reserve']:.3g})")
        parts.append(f"{head}; " + "; ".join(kinds) + ")")
    if check.needed is None or weak:
        lead = "the muscles are too weak: reserves exceed"
    else:
        lead = ("the criterion preferred reserves the muscles could have avoided: "
                "reserves exceed")
    return f"{lead} {limit:g} of the net moment on " + "; ".join(parts)


def capacity_series(cap: Capacity, prefix: str = "",
                    joint: JointCapacity | None = None) -> dict[str, Series]:
    """``<prefix>capacity/max_positive|max_negative|required`` (frames x actuated
    coordinates, N m or N: the per-coordinate envelope of :class:`Capacity`) and with
    ``joint`` ``<prefix>capacity/joint_max_positive|joint_max_negative`` (the
    conditional envelope of :class:`JointCapacity`, the one the flags are consistent
    with: see the module docstring) and ``<prefix>capacity/joint_reserve`` (the reserves
    the muscles cannot avoid)."""
    out = {f"{prefix}capacity/{k}": Series(getattr(cap, k), cap.coordinates, "N m or N")
           for k in ("max_positive", "max_negative", "required")}
    if joint is not None:
        if joint.coordinates != cap.coordinates:
            raise ValueError("the joint capacity is of other coordinates")
        for key, v in (("joint_max_positive", joint.max_positive),
                       ("joint_max_negative", joint.max_negative),
                       ("joint_reserve", joint.reserve)):
            out[f"{prefix}capacity/{key}"] = Series(v, cap.coordinates, "N m or N")
    return out


def reserve_entries(check: ReserveCheck, prefix: str = "",
                    limit: float | None = None) -> tuple[dict, dict, dict, str | None]:
    """What a result stores of a :class:`ReserveCheck` under ``prefix``.

    Returns (series, scalars, solver, warning): series ``<prefix>reserve_moments``
    (N m or N) and ``<prefix>reserve_excess`` (1 at the flagged frames) over the
    actuated coordinates; scalars ``<prefix>reserve_ratio_max``,
    ``<prefix>reserve_ratio_all``, ``<prefix>n_reserve_frames`` (frames with any
    flag), ``<prefix>n_muscle_feasible``; with the check's ``needed`` also the series
    ``<prefix>reserve_beyond_capacity`` (1 at the flags beyond the muscles' capacity;
    the other flags are the criterion's choice) and the scalars
    ``<prefix>n_beyond_capacity_frames``, ``<prefix>n_criterion_choice_frames``
    (frames with a flag of that kind); solver ``<prefix>reserves``
    (:meth:`ReserveCheck.summary`, joints and times); the :func:`too_weak_message`
    for ``limit`` (None without a limit or within it).
    """
    series = {f"{prefix}reserve_moments": Series(check.reserve, check.coordinates,
                                                 "N m or N"),
              f"{prefix}reserve_excess": Series(check.excess.astype(float),
                                                check.coordinates, "1")}
    scalars = {f"{prefix}reserve_ratio_max": (float(check.ratio_max), "1"),
               f"{prefix}reserve_ratio_all": (float(check.ratio_all), "1"),
               f"{prefix}n_reserve_frames": (float((~check.muscle_feasible).sum()), "1"),
               f"{prefix}n_muscle_feasible": (float(check.muscle_feasible.sum()), "1")}
    if check.needed is not None:
        hard, soft = check.beyond_capacity, check.criterion_choice
        series[f"{prefix}reserve_beyond_capacity"] = Series(hard.astype(float),
                                                            check.coordinates, "1")
        scalars[f"{prefix}n_beyond_capacity_frames"] = (float(hard.any(axis=1).sum()), "1")
        scalars[f"{prefix}n_criterion_choice_frames"] = (float(soft.any(axis=1).sum()), "1")
    summary = check.summary()
    warning = too_weak_message(check, limit) if limit is not None else None
    if limit is not None:
        summary["max_reserve_ratio"] = limit
        summary["warning"] = warning
    return series, scalars, {f"{prefix}reserves": summary}, warning


# ---------------------------------------------------------------------------------
# where the moments come from
# ---------------------------------------------------------------------------------
def moment_decomposition(model: Model, Q: np.ndarray, U: np.ndarray, A: np.ndarray,
                         load_groups: Mapping[str, list[list[BodyLoad]]] | None = None,
                         passive: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The inverse-dynamics generalized forces split by origin.

    Parameters
    ----------
    model : Model; Q, U, A : (N, n_coordinates) full q, u, u'
    load_groups : name -> per-frame BodyLoad lists (e.g. one group per SWUM term); the
        groups together must be all the external loads
    passive : (N, n_independent) generalized forces the passive elements apply, or None

    Returns
    -------
    dict
        ``inertia`` (segment inertia, Coriolis and centrifugal terms), ``gravity``, one
        entry per load group and (if given) ``passive`` (minus the elements' forces),
        each (N, n_independent) N m or N over ``model.independent_coordinates``; their
        sum is the net moment the actuators supply (``ID(q, u, u', all loads) -
        passive``), exactly up to rounding (inverse dynamics is affine in the loads).
    """
    Q, U, A = (np.atleast_2d(np.asarray(v, float)) for v in (Q, U, A))
    z = np.zeros_like(Q)

    def tau(u, a, loads=None):
        return np.atleast_2d(model.inverse_dynamics(Q, u, a, loads, reduced=True))

    gravity = tau(z, z)
    out = {"inertia": tau(U, A) - gravity, "gravity": gravity}
    for name, loads in (load_groups or {}).items():
        out[name] = tau(z, z, loads) - gravity
    if passive is not None:
        out["passive"] = -np.asarray(passive, float)
    return out
