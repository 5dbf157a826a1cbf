"""Batch export on a LocalCluster of 2 worker processes: identical outputs, reruns, failures,
a worker killed mid-run."""

import json
import os
import signal
import threading
import time

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

from pxr import Usd, UsdGeom  # noqa: E402

from facerig.batch import read_jobs, run_batch  # noqa: E402
from facerig.cli import main  # noqa: E402
from facerig.errors import FormatError  # noqa: E402
from facerig.io import write_mesh  # noqa: E402


def usd_frames(path) -> list[np.ndarray]:
    stage = Usd.Stage.Open(str(path))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/face/Mesh"))
    attr = mesh.GetPointsAttr()
    return [np.array(attr.Get(t)) for t in attr.GetTimeSamples()]


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    """A face as mesh + landmarks, the same face as a saved rig, and a broken mesh."""
    from rigs import default_face, default_landmarks
    from rigs.face import build
    d = tmp_path_factory.mktemp("batch")
    mesh = default_face(1500)
    landmarks = default_landmarks(mesh)
    write_mesh(d / "face.obj", mesh)
    (d / "face.json").write_text(json.dumps({"units": "cm", "landmarks": {
        k: list(map(float, v)) for k, v in landmarks.items()}}))
    build(mesh, landmarks).save(d / "saved.rig.json")
    (d / "broken.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    return d


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=50)
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()


def jobs_file(d, characters, shots, name="jobs.json"):
    p = d / name
    p.write_text(json.dumps({"characters": characters, "shots": shots}))
    return p


def test_jobs_file_errors_name_the_field(tmp_path):
    (tmp_path / "a.rig.json").write_text("{}")
    bad = [
        ({"characters": [], "shots": []}, "at least one"),
        ({"characters": [{"name": "a/b", "rig": "a.rig.json"}], "shots": [{"name": "s", "expressions": ["x"]}]},
         r"characters\[0\].name"),
        ({"characters": [{"name": "a", "rig": "missing.rig.json"}], "shots": [{"name": "s", "expressions": ["x"]}]},
         r"characters\[0\].rig.*not a file"),
        ({"characters": [{"name": "a", "rig": "a.rig.json"}], "shots": [{"name": "s"}]},
         r"shots\[0\]: needs exactly one"),
        ({"characters": [{"name": "a", "rig": "a.rig.json"}, {"name": "a", "rig": "a.rig.json"}],
          "shots": [{"name": "s", "expressions": ["x"]}]}, "named more than once: a"),
        ({"characters": [{"name": "a", "rig": "a.rig.json"}], "shots": [{"name": "s", "expressions": []}]},
         r"shots\[0\].expressions"),
    ]
    for data, match in bad:
        p = tmp_path / "jobs.json"
        p.write_text(json.dumps(data))
        with pytest.raises(FormatError, match=match):
            read_jobs(p)


def test_outputs_equal_facerig_pose_and_reruns_touch_nothing(project, client, tmp_path):
    shots = [{"name": "lib", "expressions": ["smile", "ah", "oo"]},
             {"name": "two", "expressions": ["neutral", "frown"]}]
    jobs = read_jobs(jobs_file(project, [{"name": "built", "mesh": "face.obj", "landmarks": "face.json"},
                                         {"name": "saved", "rig": "saved.rig.json"}], shots))
    out = tmp_path / "out"
    report = run_batch(jobs, out, client, chunk=1)
    assert report.ok and len(report.written) == 4 and not report.skipped
    for shot in shots:
        frames = usd_frames(out / "saved" / f"{shot['name']}.usdc")
        assert len(frames) == len(shot["expressions"])
        for k, expr in enumerate(shot["expressions"]):
            ref = tmp_path / f"{expr}.usda"
            assert main(["pose", str(project / "saved.rig.json"), "--expression", expr, "--out", str(ref)]) == 0
            assert np.array_equal(frames[k], usd_frames(ref)[0]), (shot["name"], expr)
        # the character rigged by the batch from its mesh poses the same as the saved rig
        assert np.array_equal(np.stack(frames), np.stack(usd_frames(out / "built" / f"{shot['name']}.usdc")))
    stamps = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()}
    again = run_batch(jobs, out, client)
    assert again.ok and not again.written and len(again.skipped) == 4
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()} == stamps
    # an edited input redoes exactly the outputs that depend on it
    jobs2 = read_jobs(jobs_file(project, [{"name": "built", "mesh": "face.obj", "landmarks": "face.json"},
                                          {"name": "saved", "rig": "saved.rig.json"}],
                                [shots[0], {"name": "two", "expressions": ["neutral", "smile"]}], "jobs2.json"))
    third = run_batch(jobs2, out, client)
    assert sorted(p.name for p in third.written) == ["two.usdc", "two.usdc"] and len(third.skipped) == 2


def test_bad_character_fails_alone(project, client, tmp_path, capsys):
    jobs = jobs_file(project, [{"name": "broken", "mesh": "broken.obj", "landmarks": "face.json"},
                               {"name": "saved", "rig": "saved.rig.json"}],
                     [{"name": "lib", "expressions": ["smile"]},
                      {"name": "typo", "expressions": ["smiel"]}], "jobs_bad.json")
    out = tmp_path / "out"
    report = run_batch(read_jobs(jobs), out, client)
    assert [p.parent.name + "/" + p.name for p in report.written] == ["saved/lib.usdc"]
    assert set(report.failed) == {"broken/lib", "broken/typo", "saved/typo"}
    assert "character 'broken'" in report.failed["broken/lib"]
    assert "smiel" in report.failed["saved/typo"]
    assert not list((out / "broken").glob("*.usdc")) if (out / "broken").exists() else True
    # the command line says the same and exits non-zero
    code = main(["batch", str(jobs), "--out", str(tmp_path / "cli"), "--workers", "1", "--quiet"])
    err = capsys.readouterr().err
    assert code == 1 and "failed: broken/lib" in err and "1 written" in err


def test_killed_worker_still_gives_complete_outputs(project, client, tmp_path):
    names = ["smile", "ah", "oo", "frown", "ee", "funnel", "sneer", "snarl"] * 4
    jobs = read_jobs(jobs_file(project, [{"name": "saved", "rig": "saved.rig.json"}],
                               [{"name": "long", "expressions": names}], "jobs_kill.json"))
    pids = client.run(os.getpid)  # worker address -> process id
    killed = threading.Event()

    def kill_soon():
        # as soon as a worker is posing a chunk of this shot, kill its process outright
        deadline = time.time() + 60
        while time.time() < deadline:
            for addr, keys in client.processing().items():
                if any("pose_chunk" in str(k) for k in keys) and addr in pids:
                    time.sleep(0.2)
                    os.kill(pids[addr], signal.SIGKILL)
                    killed.set()
                    return
            time.sleep(0.01)

    threading.Thread(target=kill_soon, daemon=True).start()
    report = run_batch(jobs, tmp_path / "out", client, chunk=1)
    assert killed.is_set()
    assert report.ok, report.failed
    frames = usd_frames(tmp_path / "out" / "saved" / "long.usdc")
    assert len(frames) == len(names)
    from rigs.face import load
    rig = load(project / "saved.rig.json")
    for k in (0, 9, len(names) - 1):
        assert np.array_equal(frames[k], rig.pose_expression(names[k]).astype(np.float32))
    assert not list((tmp_path / "out").rglob("*.tmp"))


def test_scheduler_option_runs_on_dask_processes_we_start(project, tmp_path):
    import socket
    import subprocess
    import sys
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard"], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address,
                                       "--nworkers", "1", "--nthreads", "1", "--no-dashboard"], env=env,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from distributed import Client
        with Client(address, timeout=60) as c:
            c.wait_for_workers(1, timeout=60)
        jobs = jobs_file(project, [{"name": "saved", "rig": "saved.rig.json"}],
                         [{"name": "lib", "expressions": ["smile", "ah"]}], "jobs_remote.json")
        assert main(["batch", str(jobs), "--out", str(tmp_path / "out"), "--scheduler", address, "--quiet"]) == 0
        assert len(usd_frames(tmp_path / "out" / "saved" / "lib.usdc")) == 2
    finally:
        for p in reversed(procs):
            p.terminate()
            p.wait(timeout=30)


def test_unreachable_scheduler_is_a_clear_error(project, capsys):
    jobs = jobs_file(project, [{"name": "saved", "rig": "saved.rig.json"}],
                     [{"name": "lib", "expressions": ["smile"]}], "jobs_unreachable.json")
    code = main(["batch", str(jobs), "--out", "/tmp/never", "--scheduler", "tcp://127.0.0.1:9",
                 "--connect-timeout", "2"])
    assert code == 1 and "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in capsys.readouterr().err
