"""Lifecycle of `swimopt run` and of result files: SIGINT, SIGTERM and SIGKILL at every
phase (build, solve, staging, commit), leftovers of dead processes, damaged files.

The signals are sent while the child sleeps at a phase through the test-only hook
``SWIMOPT_TEST_PAUSE=phase`` (swimopt.core.lifecycle.pause_for_test), so each case is
deterministic; one case interrupts real computation (SWUM slices) instead.
"""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from swimopt.core import lifecycle
from swimopt.cli.main import main
from swimopt.core.errors import FileFormatError
from swimopt.results.result import Result, Series, atomic_path, integrity

GLIDE = """[problem]
name = "g"
kind = "glide_drag"

[glide_drag]
speeds = [{speeds}]
divl = {divl}
"""

# Wall-clock bound from the signal to the child's exit. The requirement is 2 s; the
# test machine is shared (2 cores, load ~5), where Python's own shutdown (casadi,
# h5py) has been measured at up to ~1 s, so the bound is the requirement itself.
EXIT_WITHIN_S = 2.0


def _snapshot(folder: Path) -> dict:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def _problem(tmp_path: Path, name="g.toml", speeds="1.0, 2.0", divl=10) -> Path:
    path = tmp_path / name
    path.write_text(GLIDE.format(speeds=speeds, divl=divl))
    return path


def _start(problem: Path, out: Path, env_extra: dict) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1", **env_extra)
    return subprocess.Popen(
        [sys.executable, "-m", "swimopt", "run", str(problem), "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
        cwd=problem.parent,
        # a background job inherits SIGINT ignored; give the child the default
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _wait_for(proc: subprocess.Popen, marker: str) -> str:
    seen = []
    for line in proc.stderr:
        seen.append(line)
        if marker in line:
            return "".join(seen)
    proc.wait(timeout=60)
    raise AssertionError(f"the child ended before {marker!r}:\n{''.join(seen)}")


def _no_leftover(out: Path) -> None:
    hidden = [p for p in out.rglob("*") if p.name.startswith(".")]
    assert not hidden, hidden


@pytest.fixture(scope="module")
def earlier(tmp_path_factory):
    """A folder holding a finished run (the earlier results) and its snapshot."""
    tmp = tmp_path_factory.mktemp("earlier")
    out = tmp / "out"
    assert main(["run", str(_problem(tmp)), "--out", str(out)]) == 0
    return out, _snapshot(out)


def _copy(earlier, tmp_path) -> Path:
    import shutil

    out = tmp_path / "out"
    shutil.copytree(earlier[0], out)
    return out


PHASES = ("build", "solve", "staging")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("phase", PHASES)
def test_signal_at_each_phase_keeps_earlier_results(earlier, tmp_path, phase, sig):
    out = _copy(earlier, tmp_path)
    # a different problem, so that its result could not be mistaken for the earlier
    problem = _problem(tmp_path, "h.toml", speeds="1.5")
    pause = phase
    env = {"SWIMOPT_TEST_PAUSE": pause, "SWIMOPT_TEST_PAUSE_S": "60"}
    if phase == "solve":
        # the "solve" phase is real work: signal while the SWUM slices run
        env = {}
        problem = _problem(tmp_path, "h.toml",
                           speeds=", ".join(f"{0.05 * k:.2f}" for k in range(1, 41)),
                           divl=200)
    proc = _start(problem, out, env)
    _wait_for(proc, "glide drag of" if phase == "solve" else f"test pause at {pause}")
    if phase == "solve":
        time.sleep(1.0)          # inside casadi's symbolic construction and numerics
    t0 = time.monotonic()
    proc.send_signal(sig)
    proc.wait(timeout=120)
    elapsed = time.monotonic() - t0
    err = proc.stderr.read()
    assert proc.returncode == 128 + sig, err
    assert elapsed < EXIT_WITHIN_S, (elapsed, err)
    assert "Traceback" not in err and "Exception ignored" not in err, err
    assert f"interrupted; earlier results are intact ({signal.Signals(sig).name})" in err
    after = _snapshot(out)
    assert {k: v for k, v in after.items() if not k.startswith("failed/")} == earlier[1]
    report = (out / "failed" / "report.txt").read_text()
    assert f"interrupted ({signal.Signals(sig).name})" in report
    _no_leftover(out)
    # a new run afterwards: completes, leaves nothing behind, drops the failure report
    assert main(["run", str(problem if phase != "solve" else _problem(tmp_path, "k.toml")),
                 "--out", str(out)]) == 0
    assert not (out / "failed").exists()
    _no_leftover(out)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_while_moving_into_place_completes_the_new_results(earlier, tmp_path, sig):
    """During the moves the signal is held back: the folder then holds the complete new
    results (never a mixture), and the exit status still reports the signal."""
    out = _copy(earlier, tmp_path)
    proc = _start(_problem(tmp_path, "h.toml", speeds="1.5"), out,
                  {"SWIMOPT_TEST_PAUSE": "commit", "SWIMOPT_TEST_PAUSE_S": "60"})
    _wait_for(proc, "test pause at commit")
    t0 = time.monotonic()
    proc.send_signal(sig)
    proc.wait(timeout=120)
    elapsed = time.monotonic() - t0
    err = proc.stderr.read()
    assert proc.returncode == 128 + sig, err
    assert elapsed < EXIT_WITHIN_S, (elapsed, err)
    assert "Traceback" not in err, err
    assert "new results" in err
    r = Result.load(out / "solution.h5")
    np.testing.assert_array_equal(r.series["speed"].values[:, 0], [1.5])
    assert integrity(out / "solution.h5") == "verified"
    # the report belongs to the same run as the solution
    assert (out / "report.html").read_bytes() != earlier[1]["report.html"]
    _no_leftover(out)


@pytest.mark.parametrize("phase", PHASES + ("commit",))
def test_sigkill_at_each_phase_then_a_new_run_cleans_up(earlier, tmp_path, phase):
    out = _copy(earlier, tmp_path)
    if phase == "solve":        # killed in the middle of real work
        problem = _problem(tmp_path, "h.toml", speeds="0.5, 1.0, 1.5", divl=200)
        proc = _start(problem, out, {})
        _wait_for(proc, "glide drag of")
        time.sleep(1.0)
    else:
        problem = _problem(tmp_path, "h.toml", speeds="1.5")
        proc = _start(problem, out, {"SWIMOPT_TEST_PAUSE": phase,
                                     "SWIMOPT_TEST_PAUSE_S": "60"})
        _wait_for(proc, f"test pause at {phase}")
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    after = _snapshot(out)
    if phase in ("build", "solve"):
        assert after == earlier[1]                 # nothing written yet
    elif phase == "staging":
        # the staged files are left in the dead run's staging folder, the results intact
        assert {k: v for k, v in after.items() if not k.startswith(".staging-")} == \
            earlier[1]
        assert (out / f".staging-{proc.pid}" / "solution.h5").is_file()
    else:
        # killed between two moves: solution.h5 is whole (new), it verifies
        assert integrity(out / "solution.h5") == "verified"
    # a new run removes what the dead process left and writes whole results
    assert main(["run", str(_problem(tmp_path, "k.toml")), "--out", str(out)]) == 0
    _no_leftover(out)
    assert integrity(out / "solution.h5") == "verified"
    assert Result.load(out / "solution.h5").series["speed"].values.shape == (2, 1)


# ------------------------------------------------------------------ leftovers
def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_remove_stale_keeps_leftovers_of_live_processes(tmp_path):
    dead, live = _dead_pid(), os.getppid()
    assert not lifecycle.pid_alive(dead) and lifecycle.pid_alive(live)
    for pid in (dead, live):
        (tmp_path / f".staging-{pid}").mkdir()
        (tmp_path / f".staging-{pid}" / f".solution.h5.tmp-{pid}").write_text("x")
        (tmp_path / f".report.html.tmp-{pid}").write_text("x")
        (tmp_path / f".figures-old-{pid}").mkdir()
    (tmp_path / "solution.h5").write_text("keep")
    (tmp_path / ".hidden").write_text("keep")          # not a leftover's name
    removed = lifecycle.remove_stale(tmp_path)
    assert sorted(p.name for p in removed) == sorted(
        [f".staging-{dead}", f".report.html.tmp-{dead}", f".figures-old-{dead}"])
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == sorted([".hidden", "solution.h5", f".staging-{live}",
                           f".report.html.tmp-{live}", f".figures-old-{live}"])


def test_atomic_path_removes_its_dead_temporaries(tmp_path):
    dead = _dead_pid()
    (tmp_path / f".a.txt.tmp-{dead}").write_text("half")
    (tmp_path / f".b.txt.tmp-{dead}").write_text("other file's")
    with atomic_path(tmp_path / "a.txt") as tmp:
        tmp.write_text("whole")
    assert sorted(p.name for p in tmp_path.iterdir()) == [f".b.txt.tmp-{dead}", "a.txt"]


@pytest.fixture
def default_sigint():
    """Python's own SIGINT handler for the test: a suite started as a background job
    without job control (``cmd &`` in a script) inherits SIGINT ignored, which
    lifecycle.guard deliberately leaves alone (measured: both in-process tests below
    failed in such a run); the caller's disposition is restored afterwards."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


@pytest.mark.usefixtures("default_sigint")
def test_check_and_deferred_in_process():
    """The handler records the signal; check() raises it as Interrupted with the
    signal's number; inside deferred() it is held until the block ends."""
    with lifecycle.guard():
        lifecycle.check()
        with pytest.raises(lifecycle.Interrupted) as info:
            with lifecycle.deferred():
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(0.05)           # the handler runs, records, does not raise
                assert lifecycle.received() == signal.SIGTERM
                done = True
        assert done and info.value.signum == signal.SIGTERM
        assert lifecycle.exit_code() == 143
    # outside the guard the default dispositions are back
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


@pytest.mark.usefixtures("default_sigint")
def test_signal_inside_a_finaliser_is_recorded_not_lost(capfd):
    """A signal that arrives while a finaliser runs (casadi objects run Python code in
    __del__) is recorded instead of raised there, where Python would print "Exception
    ignored ..." and lose it; the next check() raises it."""
    class Slow:
        def __del__(self):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)                # the handler runs inside __del__

    with lifecycle.guard():
        obj = Slow()
        del obj
        assert lifecycle.received() == signal.SIGINT
        with pytest.raises(lifecycle.Interrupted):
            lifecycle.check()
    assert "Exception ignored" not in capfd.readouterr().err
    lifecycle.check()                       # outside the guard: nothing pending


def test_frame_building_stops_between_frames(shared):
    """The static-optimisation frames evaluate the muscle geometry one frame per thread
    per call and check for a recorded signal between the calls: a signal recorded
    during the third call stops the build before the fourth (ten frames of the main
    job's swimmer took ~15 s in one call on a loaded machine, one frame ~1.5 s).
    Gait2392 from ../shared."""
    import dataclasses

    from swimopt.optim import static
    from swimopt.model.load import load_model
    from swimopt.io.storage import read_storage

    d = shared / "data" / "opensim-models/Pipelines/Gait2392_Simbody"
    model = load_model(d / "OutputReference" / "subject01_simbody.osim")
    table = read_storage(d / "subject01_walk1_ik.mot")
    kin, Q, U, A, _ = static.kinematics_from_table(model, table, t0=0.9, t1=1.3)
    fn = static.prepare(model)
    calls = []

    class Counted:
        """fn.geometry, counting the mapped calls (frames per call)."""

        def class_name(self):
            return fn.geometry.class_name()

        def map(self, k, *args):
            mapped = fn.geometry.map(k, *args)

            def call(q):
                calls.append(k)
                if len(calls) == 3:
                    lifecycle._state.signum = signal.SIGTERM   # as the handler records it
                return mapped(q)
            return call

    fn_counted = dataclasses.replace(fn, geometry=Counted())
    n = len(kin.time)
    assert n > 24          # more than three calls even with 8 threads
    with lifecycle.guard():
        with pytest.raises(lifecycle.Interrupted) as info:
            static.build_frames_in_chunks(model, kin.time, Q, U, A, None, chunk=n,
                                          functions=fn_counted)
    assert len(calls) == 3 and sum(calls) < n and info.value.signum == signal.SIGTERM
    # and without a signal the per-call evaluation is the one batched map, bit for bit
    lmt, ma = fn.geometry.map(n)(Q.T)
    lmt_b, ma_b = static.muscle_geometry(model, fn, Q)
    nm, nc = len(model.muscle_records), len(model.coordinates)
    assert np.array_equal(np.array(lmt).T, lmt_b)
    assert np.array_equal(np.array(ma).reshape(nm, n, nc).transpose(1, 0, 2), ma_b)


# ------------------------------------------------------------------ damaged files
def _result():
    t = np.linspace(0, 1, 200)
    return Result(kind="k", name="n", time=t,
                  series={"x": Series(np.column_stack([np.sin(t), np.cos(t)]),
                                      ("a", "b"), "1")},
                  scalars={"peak": (0.8414709848, "1")},
                  provenance={"problem_text": "speeds = [1.0]\n"})


def _flip(path: Path, needle: bytes, offset: int = 0) -> None:
    data = bytearray(path.read_bytes())
    i = data.find(needle)
    assert i >= 0 and data.find(needle, i + 1) < 0, "needle must occur once"
    data[i + offset] ^= 0x01
    path.write_bytes(bytes(data))


def test_flipped_bytes_are_detected(tmp_path):
    r = _result()
    path = r.save(tmp_path / "solution.h5")
    assert integrity(path) == "verified"
    good = path.read_bytes()
    cases = {
        # inside a series' values (the Fletcher-32 filter and the digest)
        "series": (np.ascontiguousarray(r.series["x"].values).tobytes()[800:816], 3),
        # inside a scalar (no filter on 0-d data: the digest)
        "scalar": (np.float64(0.8414709848).tobytes(), 2),
        # inside an attribute's text
        "attribute": (b"speeds = [1.0]", 10),
    }
    for what, (needle, offset) in cases.items():
        path.write_bytes(good)
        _flip(path, needle, offset)
        with pytest.raises(FileFormatError, match="solution.h5") as info:
            Result.load(path)
        assert "damaged" in str(info.value), what
        assert "\n" not in str(info.value)


def test_files_without_digest_still_load(tmp_path):
    """Results written before digests existed (the committed results/) load, marked
    legacy; a file whose digest was removed is the same case."""
    import h5py

    path = _result().save(tmp_path / "solution.h5")
    with h5py.File(path, "a") as f:
        del f.attrs["content_sha256"]
    assert integrity(path) == "legacy"
    assert Result.load(path).scalars["peak"][0] == pytest.approx(0.8414709848)
    root = Path(__file__).resolve().parent.parent / "results"
    for p in sorted(root.glob("*/solution.h5"))[:2]:
        assert integrity(p) in ("legacy", "verified")
        Result.load(p)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_other_commands_stop_without_half_written_file(earlier, tmp_path, sig):
    """Every command runs under the same guard: `swimopt report` signalled with its
    file written to the temporary but not yet moved into place (the hook "replace" of
    swimopt.results.result.atomic_path) exits 130/143 and leaves neither file nor temporary."""
    out = tmp_path / "rep" / "report.html"
    env = dict(os.environ, PYTHONUNBUFFERED="1", SWIMOPT_TEST_PAUSE="replace",
               SWIMOPT_TEST_PAUSE_S="60")
    proc = subprocess.Popen([sys.executable, "-m", "swimopt", "report",
                             str(earlier[0] / "solution.h5"), "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, cwd=tmp_path,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    seen = _wait_for(proc, "test pause at replace")
    tmp = Path(seen.strip().splitlines()[-1].split("test pause at replace ", 1)[1])
    assert tmp.is_file() and tmp.name.endswith(f".tmp-{proc.pid}")   # the first file written
    t0 = time.monotonic()
    proc.send_signal(sig)
    proc.wait(timeout=60)
    elapsed = time.monotonic() - t0
    err = proc.stderr.read()
    assert proc.returncode == 128 + sig and elapsed < EXIT_WITHIN_S, (elapsed, err)
    assert "Traceback" not in err, err
    assert not out.exists() and not tmp.exists()
    assert not [p for p in out.parent.rglob("*") if p.name.startswith(".")]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_during_ipopt_iterations(tmp_path, sig):
    """A collocation kind interrupted while Ipopt iterates (the solve phase of a
    collocation problem: the signal lands in Ipopt's C++ or in its iteration callback)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from test_inverse import pendulum_xml
    from swimopt.io.storage import Table, write_storage

    (tmp_path / "pendulum.osim").write_text(pendulum_xml())
    t = np.linspace(-0.2, 1.2, 1401)
    write_storage(tmp_path / "fast.mot", Table(t, ["q"], (3.0 * np.sin(2 * np.pi * 6 * t))
                                               [:, None], False, "fast", {}))
    problem = tmp_path / "inv.toml"
    problem.write_text('[problem]\nname = "p"\nkind = "muscle_redundancy"\n\n'
                       '[muscle_redundancy]\nmodel = "pendulum.osim"\n'
                       'coordinates = "fast.mot"\nt0 = 0.0\nt1 = 1.0\n'
                       'mesh_interval = 0.005\nmax_iterations = 3000\n')
    out = tmp_path / "out"
    proc = _start(problem, out, {})
    _wait_for(proc, "iter    3")
    t0 = time.monotonic()
    proc.send_signal(sig)
    proc.wait(timeout=120)
    elapsed = time.monotonic() - t0
    err = proc.stderr.read()
    assert proc.returncode == 128 + sig and elapsed < EXIT_WITHIN_S, (elapsed, err[-2000:])
    assert "Traceback" not in err and "Exception ignored" not in err, err[-2000:]
    assert not (out / "solution.h5").exists()
    assert f"interrupted ({signal.Signals(sig).name})" in \
        (out / "failed" / "report.txt").read_text()
    _no_leftover(out)


@pytest.mark.slow
@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_main_job_stops_within_2_s_while_building_frames(tmp_path, sig, status):
    """The main job (problems/breaststroke_kick.toml), signalled after its tenth frame
    of muscle geometry, exits with 130 / 143 within 2 s, with no traceback and nothing
    half-written (the frames are evaluated one per thread per call, the signal checked
    between the calls)."""
    problem = Path(__file__).resolve().parent.parent / "problems" / "breaststroke_kick.toml"
    out = tmp_path / "out"
    proc = _start(problem, out, {})
    try:
        _wait_for(proc, "frames 10/")
        t0 = time.monotonic()
        proc.send_signal(sig)
        rest = proc.communicate(timeout=60)[1]
        elapsed = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == status, rest
    assert elapsed < 2.0, elapsed
    assert "Traceback" not in rest and "Exception ignored" not in rest, rest
    assert not (out / "solution.h5").exists()
    _no_leftover(out)
