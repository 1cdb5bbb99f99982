"""Sweep: seeds, atomic result files, resume after interruption, Dask = processes, grid files."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import uuid
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from chargedgas.study import presets, sweep
from chargedgas.study.sweep import PointSpec
from chargedgas.theory import g_chs_model

HERE = Path(__file__).resolve().parent


class FakeResult:
    def __init__(self, d):
        self.d = d

    def to_dict(self):
        return dict(self.d)


def fake_point(packing_fraction, coupling, n_particles=500, seed=0, target_error=0.03,
               max_wall_seconds=600.0, time_step=None, ewald_accuracy=1e-4, mts=None,
               progress=False):
    """Stand-in for run_state_point: g = model · (1 + target_error · ε), ε from the seed.

    Writes one file per *completed* call into $CG_COUNT_DIR; kills its own process (SIGKILL)
    once, at the packing fraction in $CG_CRASH_NU, if $CG_CRASH_MARK does not exist yet;
    sleeps $CG_SLEEP seconds.
    """
    crash_nu, mark = os.environ.get("CG_CRASH_NU"), os.environ.get("CG_CRASH_MARK")
    if crash_nu and float(crash_nu) == packing_fraction and mark and not os.path.exists(mark):
        Path(mark).touch()
        os.kill(os.getpid(), signal.SIGKILL)
    time.sleep(float(os.environ.get("CG_SLEEP", "0")))
    rng = np.random.default_rng(seed)
    g = float(g_chs_model(packing_fraction, coupling)) * (1 + target_error * rng.normal())
    d = {"packing_fraction": packing_fraction, "coupling_target": coupling,
         "coupling": coupling, "n_particles": n_particles, "seed": seed}
    for e in ("collisions", "virial", "structure"):
        d[f"g_contact_{e}"] = g
        d[f"g_contact_{e}_error"] = target_error * g
    cdir = os.environ.get("CG_COUNT_DIR")
    if cdir:
        Path(cdir, f"{packing_fraction}_{coupling}_{uuid.uuid4().hex}").touch()
    return FakeResult(d)


def calls(cdir):
    return sorted(p.name.rsplit("_", 1)[0] for p in Path(cdir).iterdir())


@pytest.fixture
def env(tmp_path, monkeypatch):
    cdir = tmp_path / "counts"
    cdir.mkdir()
    monkeypatch.setenv("CG_COUNT_DIR", str(cdir))
    # spawned workers must find this module
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH",
                                                                                 "")]))
    return cdir


POINTS = sweep.grid_points([0.02, 0.05, 0.1], [2.0, 8.0], n_particles=64)


def test_seeds_deterministic_and_distinct():
    s = [sweep.point_seed(p, 0) for p in POINTS]
    assert s == [sweep.point_seed(p, 0) for p in POINTS]
    assert len(set(s)) == len(s)
    assert s != [sweep.point_seed(p, 1) for p in POINTS]
    # the seed does not depend on the target error or on the other points of the grid
    p = POINTS[3]
    q = PointSpec(p.packing_fraction, p.coupling, n_particles=64, target_error=0.5)
    assert sweep.point_seed(q, 0) == s[3]


def test_resume_without_recomputing(tmp_path, env):
    out = tmp_path / "run"
    with ThreadPoolExecutor(2) as ex:
        r1 = sweep.run_sweep(POINTS[:3], out, point_function=fake_point, executor=ex,
                             progress=False)
        assert len(r1.computed) == 3 and r1.complete
        r2 = sweep.run_sweep(POINTS, out, point_function=fake_point, executor=ex,
                             progress=False)
    assert sorted(r2.skipped) == sorted(p.key for p in POINTS[:3])
    assert len(r2.computed) == 3
    assert len(calls(env)) == len(POINTS)  # every point ran exactly once
    rec = json.loads((out / "points" / f"{POINTS[0].key}.json").read_text())
    assert rec["seed"] == sweep.point_seed(POINTS[0], 0)
    assert rec["version"] and rec["wall_seconds"] >= 0 and rec["spec"] == POINTS[0].to_dict()
    assert not list((out / "points").glob(".*.tmp"))
    flat = sweep.load_results(out)
    assert len(flat) == len(POINTS) and {"tag", "key", "g_contact_collisions"} <= set(flat[0])


def test_killed_worker_then_resume(tmp_path, env, monkeypatch):
    """A worker process dies (SIGKILL) mid-sweep: finished points are kept, the failure is
    reported, and a second run computes only what is missing."""
    out = tmp_path / "run"
    monkeypatch.setenv("CG_CRASH_NU", "0.1")
    monkeypatch.setenv("CG_CRASH_MARK", str(tmp_path / "crashed"))
    r1 = sweep.run_sweep(POINTS, out, point_function=fake_point, jobs=1, progress=False)
    assert (tmp_path / "crashed").exists()
    assert r1.failed and not r1.complete
    done_before = set(r1.computed)
    assert len(done_before) + len(r1.failed) == len(POINTS)
    r2 = sweep.run_sweep(POINTS, out, point_function=fake_point, jobs=1, progress=False)
    assert r2.complete
    assert set(r2.skipped) == done_before and not set(r2.computed) & done_before
    assert len(calls(env)) == len(POINTS)


def test_kill_9_of_the_sweep_loses_nothing(tmp_path, env):
    """kill -9 of the whole sweep process while it runs: every result file written before is
    intact and is not recomputed; the resumed sweep equals an uninterrupted one."""
    out = tmp_path / "run"
    script = textwrap.dedent(f"""
        import sys; sys.path.insert(0, {str(HERE)!r})
        from concurrent.futures import ThreadPoolExecutor
        from chargedgas.study import sweep
        from test_sweep import POINTS, fake_point
        with ThreadPoolExecutor(1) as ex:
            sweep.run_sweep(POINTS, {str(out)!r}, point_function=fake_point, executor=ex,
                            progress=False)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], env={**os.environ, "CG_SLEEP": "0.4"})
    pdir = out / "points"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(list(pdir.glob("*.json"))) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    before = {p.stem for p in pdir.glob("*.json")}
    assert 2 <= len(before) < len(POINTS)
    with ThreadPoolExecutor(2) as ex:
        r = sweep.run_sweep(POINTS, out, point_function=fake_point, executor=ex, progress=False)
    assert set(r.skipped) == before and not set(r.computed) & before and r.complete
    ref = tmp_path / "ref"
    with ThreadPoolExecutor(2) as ex:
        r_ref = sweep.run_sweep(POINTS, ref, point_function=fake_point, executor=ex,
                                progress=False)
    g = [x["result"]["g_contact_collisions"] for x in r.records]
    assert g == [x["result"]["g_contact_collisions"] for x in r_ref.records]


def _real_point_function():
    try:
        from chargedgas.statepoint import run_state_point
    except ImportError:
        return None
    return run_state_point


def test_dask_equals_processes(tmp_path, env):
    """Same seeds, same numbers on a Dask LocalCluster and on local processes.  Uses the real
    run_state_point at a tiny size when it exists (target error loose, cap generous, so the
    run stops on the error target and not on wall time), else the stand-in."""
    distributed = pytest.importorskip("distributed")
    real = _real_point_function()
    if real is None:
        pts, fn = POINTS[:2], fake_point
    else:
        pts = [PointSpec(0.1, 1.0, n_particles=64, target_error=0.15, max_wall_seconds=300.0),
               PointSpec(0.1, 2.0, n_particles=64, target_error=0.15, max_wall_seconds=300.0)]
        fn = None
    r_proc = sweep.run_sweep(pts, tmp_path / "proc", seed=3, point_function=fn, jobs=2,
                             progress=False)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        r_dask = sweep.run_sweep(pts, tmp_path / "dask", seed=3, point_function=fn,
                                 scheduler=cluster.scheduler_address, progress=False)
    assert r_proc.complete and r_dask.complete
    keys = ("g_contact_collisions", "g_contact_virial", "coupling", "seed")
    for a, b in zip(r_proc.records, r_dask.records, strict=True):
        assert [a["result"][k] for k in keys] == [b["result"][k] for k in keys]


GOOD = """
seed = 4
n_particles = 256
[[grid]]
packing_fraction = [0.02, 0.05]
coupling = [2, 4]
[[point]]
packing_fraction = 0.05
coupling = 2
n_particles = 1000
tag = "finite_size"
"""


def test_grid_file(tmp_path):
    f = tmp_path / "g.toml"
    f.write_text(GOOD)
    pts, meta = sweep.load_grid_file(f)
    assert meta["seed"] == 4 and len(pts) == 5
    assert pts[-1].n_particles == 1000 and pts[0].n_particles == 256


@pytest.mark.parametrize("text, message", [
    ("[[grid]\npacking_fraction = 1", "not valid TOML"),
    ("seed = 1", "no \\[\\[grid\\]\\]"),
    ("foo = 1\n[[grid]]\npacking_fraction = [0.1]\ncoupling = [1]", "unknown keys \\['foo'\\]"),
    ("[[grid]]\ncoupling = [1]", "'packing_fraction' is required"),
    ("[[grid]]\npacking_fraction = [0.9]\ncoupling = [1]", "packing_fraction must be in"),
    ("[[grid]]\npacking_fraction = [0.1]\ncoupling = [-1]", "coupling must be ≥ 0"),
    ("[[grid]]\npacking_fraction = ['a']\ncoupling = [1]", "must be numbers"),
    ("[[grid]]\npacking_fraction = []\ncoupling = [1]", "empty list"),
    ("[[grid]]\npacking_fraction = [0.1]\ncoupling = [1]\ntarget_error = 2", "target_error"),
    ("[[grid]]\npacking_fraction = [0.1]\ncoupling = [1]\nn_particles = 1.5", "n_particles"),
    ("[[grid]]\npacking_fraction = [0.1, 0.1]\ncoupling = [1]", "duplicate"),
    ("[[point]]\npacking_fraction = [0.1, 0.2]\ncoupling = 1", "one packing_fraction"),
    ("seed = -3\n[[grid]]\npacking_fraction = [0.1]\ncoupling = [1]", "seed must be"),
])
def test_bad_grid_files(tmp_path, text, message):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ValueError, match=message):
        sweep.load_grid_file(f)


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        sweep.load_grid_file(tmp_path / "missing.toml")
    with pytest.raises(ValueError, match="no state points"):
        sweep.run_sweep([], tmp_path)
    with pytest.raises(ValueError, match="jobs"):
        sweep.run_sweep(POINTS[:1], tmp_path, jobs=0, point_function=fake_point)
    with pytest.raises(ValueError, match="unknown preset"):
        presets.preset_points("huge")


def test_presets():
    q = presets.preset_points("quick")
    assert len(q) == 12 and {p.target_error for p in q} == {0.03}
    f = presets.full(auto_time_step=lambda nu, g, n: 0.01)
    grid = [p for p in f if p.tag == "grid"]
    assert len(grid) == 3 * 8 * 7 + 5 * 2 + 2 * 6
    assert [p.target_error for p in grid if (p.packing_fraction, p.coupling) == (0.01, 8.0)] \
        == [0.02] * 3
    assert {p.replica for p in grid if p.packing_fraction <= 0.2 and p.coupling <= 8} \
        == {0, 1, 2}
    assert {p.replica for p in grid if p.coupling > 8} == {0}
    assert len([p for p in presets.full(replicas=1) if p.tag == "grid"]) == 8 * 7 + 5 * 2 + 2 * 6
    with pytest.raises(ValueError, match="replicas"):
        presets.full(replicas=0)
    assert {p.tag for p in f} == {"grid", "finite_size", "time_step"}
    assert len({p.key for p in f}) == len(f)


def test_reproduce_writes_outputs(tmp_path, env):
    """The analysis chain on the quick grid (stand-in points, HNC off for speed): points.csv,
    fit.json with the documented top level, figures, report.md."""
    import csv

    from chargedgas.study import report

    out = tmp_path / "quick"
    with ThreadPoolExecutor(2) as ex:
        res = report.reproduce(presets.quick(), out, executor=ex, point_function=fake_point,
                               progress=False, parameters={"preset": "quick"}, hnc=False)
    fit = json.loads((out / "fit.json").read_text())
    for k in ("c0", "c1", "constrained_a"):
        assert {"value", "error", "error_stat"} <= set(fit[k])
    for k in ("covariance", "chi2_dof", "z_score", "protocols", "systematic", "version",
              "parameters", "paper"):
        assert k in fit
    with open(out / "points.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 12 and "g_contact_virial_error" in rows[0]
    assert all((out / f).is_file() for f in fit["figures"].values())
    text = (out / "report.md").read_text()
    assert "c0" in text and "2.40 ± 0.15" in text
    assert res["sweep"]["computed"] == 12


def test_cli_bad_arguments(tmp_path, capsys):
    from chargedgas import cli

    assert cli.main(["reproduce", "--preset", "nonsense", "--out", str(tmp_path)]) == 2
    assert "must be one of" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text("seed = 1\n")
    assert cli.main(["reproduce", "--preset", str(bad), "--out", str(tmp_path)]) == 2
    assert cli.main(["reproduce", "--jobs", "0", "--out", str(tmp_path)]) == 2


@pytest.mark.slow
def test_quick_preset_reproduces_the_paper(tmp_path):
    """The quick preset with the real state points, 2 local processes: under 5 minutes
    (JIT compile included when the numba cache is cold), the primary protocol's c0 and c1
    within ±0.3 of the paper and a within ±0.15 of 1.20 (the acceptance bounds of issue 5)."""
    pytest.importorskip("chargedgas.statepoint")
    from chargedgas.study import report

    t0 = time.perf_counter()
    res = report.reproduce(presets.quick(), tmp_path / "quick", jobs=2, progress=False,
                           parameters={"preset": "quick"})
    wall = time.perf_counter() - t0
    fit = res["fit"]
    assert res["sweep"]["failed"] == {}
    assert abs(fit["c0"]["value"] - 2.40) < 0.3, fit["c0"]
    assert abs(fit["c1"]["value"] - 1.44) < 0.3, fit["c1"]
    assert abs(fit["constrained_a"]["value"] - 1.20) < 0.15, fit["constrained_a"]
    assert wall < 300.0, wall


def test_compare_runs_of_independent_repeats():
    """Repeats with other seeds pair up; Σz² over many pairs of honest errors ~ χ²(n)
    (400 pairs: within 3.5 √(2n) of n); a repeat with the same seed is not a repeat."""
    from chargedgas.study import report

    def recs(replica):
        out = []
        for nu in np.linspace(0.02, 0.3, 20):
            for g in np.linspace(1.0, 8.0, 20):
                spec = PointSpec(float(nu), float(g), replica=replica, target_error=0.02)
                d = fake_point(spec.packing_fraction, spec.coupling, target_error=0.02,
                               seed=sweep.point_seed(spec, 0)).to_dict()
                # error from the model value, so z is exactly standard normal
                d["g_contact_collisions_error"] = 0.02 * float(g_chs_model(nu, g))
                out.append(d)
        return out

    a, b = recs(0), recs(1)
    c = report.compare_runs(a, b)
    assert c["n_pairs"] == 400
    assert abs(c["chi2"] - 400) < 3.5 * np.sqrt(800)
    assert report.compare_runs(a, a)["n_pairs"] == 0


def test_combine_replicas_keeps_each_point_once(tmp_path):
    """studies/combine_replicas.py: two replicas of a grid are pooled (all points, each once);
    the same sweep given twice adds nothing; one key with two different results is an error."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "combine_replicas", HERE.parent / "studies" / "combine_replicas.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    r1 = [PointSpec(p.packing_fraction, p.coupling, n_particles=64, replica=1) for p in POINTS]
    with ThreadPoolExecutor(2) as ex:
        sweep.run_sweep(POINTS, tmp_path / "a", point_function=fake_point, executor=ex,
                        progress=False)
        sweep.run_sweep(r1, tmp_path / "b", point_function=fake_point, executor=ex,
                        progress=False)
    recs = mod.combined_records([tmp_path / "a", tmp_path / "b", tmp_path / "a"])
    assert len(recs) == 2 * len(POINTS)
    assert sorted(r["replica"] for r in recs) == [0] * len(POINTS) + [1] * len(POINTS)
    # a clash: the same key with another value
    f = sorted((tmp_path / "a" / "points").glob("*.json"))[0]
    (tmp_path / "c" / "points").mkdir(parents=True)
    doc = json.loads(f.read_text())
    doc["result"]["g_contact_collisions"] *= 1.5
    (tmp_path / "c" / "points" / f.name).write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="different results"):
        mod.combined_records([tmp_path / "a", tmp_path / "c"])
    with pytest.raises(ValueError, match="no points"):
        mod.combined_records([tmp_path / "nothing"])


def _threads_point(packing_fraction, coupling, **kw):
    import numba

    return {"threads": numba.get_num_threads()}


def test_run_point_sets_the_numba_threads_of_each_point():
    # the Ewald default (ChargedOptions.ewald_threads = None) takes numba's count: a sweep
    # point must get its share of the cores explicitly, 1 on external executors
    import numba

    prev = numba.get_num_threads()
    try:
        rec = sweep._run_point(_threads_point, POINTS[0].to_dict(), 0)
        assert rec["result"]["threads"] == 1
        rec = sweep._run_point(_threads_point, POINTS[0].to_dict(), 0, 2)
        assert rec["result"]["threads"] == min(2, numba.config.NUMBA_NUM_THREADS)
    finally:
        numba.set_num_threads(prev)
