"""jaxhand track-many: a study found, configured, tracked on a cluster, skipped and resumed.

The cluster is a LocalCluster of two single-threaded worker processes, shared by the file; the
study three 3-frame synthetic recordings, one with a truncated depth PNG, at a small setting of
the thesis's configuration (each worker compiles it once). Results are compared with
``track_recording`` in this process byte for byte, but for quality.csv's timings and run.json.
The workers' compilation cache is a temporary folder (the suite's own is off).
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import pytest
from result_files import result_files

from jaxhand import study
from jaxhand.cli import main
from jaxhand.run import track_recording
from jaxhand.study import StudyConfig, find_recordings, read_study_config, track_many
from jaxhand.synth import make_recording

SMALL = StudyConfig(thesis=True, hypotheses=(4, 2, 9))
"""As ``jaxhand track --thesis --hypotheses 4,2,9``: short to compile."""
SMALL_TOML = '[tracker]\nthesis = true\nhypotheses = "4,2,9"\n'


def _result_files(out):
    return result_files(out, listing=True)


def _summary(out_root):
    with (out_root / "summary.csv").open(newline="") as f:
        return {r["name"]: r for r in csv.DictReader(f)}


# ---------------------------------------------------------------------------------------------
# finding recordings and reading the config: no cluster


def test_recordings_are_found_in_a_folder_and_named_by_their_path(tmp_path):
    root = tmp_path / "study"
    for d in ("a/depth", "subject1/session1/depth", "subject1/session2/depth", ".trash/depth",
              "notes", "old_result", "out"):  # fmt: skip
        (root / d).mkdir(parents=True)
    (root / "b.npz").write_bytes(b"")
    (root / "study.toml").write_text(SMALL_TOML)
    (root / "notes" / "readme.txt").write_text("not a recording")
    (root / "old_result" / "run.json").write_text("{}")  # a result of jaxhand track: left out
    found = find_recordings(root, exclude=[root / "out"])
    assert [r.name for r in found] == ["a", "b", "notes", "subject1/session1", "subject1/session2"]
    by = {r.name: r for r in found}
    assert by["a"].path == str(root / "a") and by["a"].problem is None
    assert by["b"].path == str(root / "b.npz") and by["b"].problem is None
    assert by["notes"].problem.startswith("not a recording: ") and "notes" in by["notes"].problem
    # a name is the path under ROOT: two recordings of one name are refused
    (root / "a.npz").write_bytes(b"")
    with pytest.raises(ValueError, match="both would be tracked into OUTROOT/a/"):
        find_recordings(root)
    with pytest.raises(ValueError, match="is itself a recording"):
        find_recordings(root / "a")
    with pytest.raises(ValueError, match="is a recording, not a study"):
        find_recordings(root / "b.npz")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="holds no recordings"):
        find_recordings(tmp_path / "empty")
    assert study.local_workers()[0] >= 1 and study.local_workers()[1] > 0


def test_recordings_are_read_from_a_list(tmp_path):
    root = tmp_path / "data"
    for d in ("s01/session1/depth", "s02/session1/depth"):
        (root / d).mkdir(parents=True)
    (tmp_path / "elsewhere" / "s03" / "depth").mkdir(parents=True)
    (root / "s02" / "session1" / "camera.json").write_text("{}")
    (root / "s02" / "session1" / "depth" / "000000.png").write_bytes(b"")
    listing = root / "recordings.txt"
    listing.write_text(
        "# subject 1 and 2, the first session\n\ns01/session1\n"
        f"{root / 's02' / 'session1' / 'depth'}\n"  # its depth/ folder: the recording above
        f"{tmp_path / 'elsewhere' / 's03'}\nmissing\ns01/session1\n"  # listed twice: once
    )
    found = find_recordings(listing)
    assert [r.name for r in found] == ["missing", "s01/session1", "s02/session1", "s03"]
    by = {r.name: r for r in found}
    assert by["s02/session1"].path == str(root / "s02" / "session1")
    assert by["s03"].path == str(tmp_path / "elsewhere" / "s03")
    assert "no such file" in by["missing"].problem
    listing.write_text(f"{root / 's01' / 'session1'}\n{root / 's02' / 'session1'}\n")
    (tmp_path / "lists").mkdir()
    (tmp_path / "lists" / "a.txt").write_text(listing.read_text())  # outside: session1 twice
    with pytest.raises(ValueError, match="both would be tracked into OUTROOT/session1/"):
        find_recordings(tmp_path / "lists" / "a.txt")


def test_the_study_config_says_what_jaxhand_track_options_say(tmp_path):
    from jaxhand.cli import _tracker_config, build_parser
    from jaxhand.io import CameraSpec

    (tmp_path / "study.toml").write_text(
        '[camera]\npreset = "d435"\nfps = 15\ndepth_unit = 0.125\n'
        "[tracker]\nthesis = true\nhypotheses = [4, 2, 9]\ncollision = false\nrefine = true\n"
        'predict = 0.5\nself_occlusion = true\nframes = 2\nhand = "right"\n'
        '[subjects.s01]\nhand = "left"\nshape = "shapes/s01.json"\n'
        '[subjects."s02_*"]\nhand = "left"\n'
    )
    config = read_study_config(tmp_path / "study.toml")
    args = build_parser().parse_args(["track", "rec", "--out", "res", "--thesis", "--hypotheses",
                                      "4,2,9", "--no-collision", "--refine", "--predict", "0.5",
                                      "--self-occlusion"])  # fmt: skip
    assert config.tracker_config() == _tracker_config(args)
    assert config.camera_spec() == CameraSpec.parse("d435", depth_unit_mm=0.125)
    assert (config.fps, config.frames, config.path) == (15.0, 2, str(tmp_path / "study.toml"))
    assert config.hand_for("s01/session3") == "left" and config.hand_for("s02_b") == "left"
    assert config.hand_for("s03") == "right"
    assert config.shape_for("s01/session1") == str(tmp_path / "shapes" / "s01.json")
    assert config.shape_for("s03") is None
    assert not config.tracker_config_for("s01/session1").fit_shape
    assert config.tracker_config_for("s03") == config.tracker_config()
    assert read_study_config(_write(tmp_path, "")) == StudyConfig(path=str(tmp_path / "x.toml"))
    # the small configuration of this file, as a file
    small = read_study_config(_write(tmp_path, SMALL_TOML))
    assert small.tracker_config() == SMALL.tracker_config()


def _write(folder, text):
    path = folder / "x.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "text, needle",
    [
        ("[tracker\n", "not a TOML file"),
        ("[tracking]\n", "unknown key 'tracking'; the tables are camera, tracker"),
        ("[tracker]\nhypothesis = 3\n", "unknown [tracker] key 'hypothesis'"),
        ('[tracker]\nhypotheses = "4,2"\n', "[tracker] hypotheses must be three whole numbers"),
        ("[tracker]\nhypotheses = [4, 0, 9]\n", "[tracker] hypotheses must be three whole"),
        ('[tracker]\nthesis = "yes"\n', "[tracker] thesis must be true or false, got 'yes'"),
        ("[tracker]\nframes = 0\n", "[tracker] frames must be a whole number of at least 1"),
        ("[tracker]\npredict = 2\n", "[tracker] predict must be a number 0 to 1"),
        ('[tracker]\nhand = "both"\n', '[tracker] hand must be "left" or "right"'),
        ('[camera]\npreset = "kinect9"\n', "neither a camera preset"),
        ("[camera]\nfps = -1\n", "[camera] fps must be a number more than 0"),
        ('[camera]\npreset = "cam.json"\n', "no such camera.json file"),
        ('tracker = "fast"\n', "[tracker] must be a table"),
        ("[subjects]\ns01 = 3\n", '[subjects."s01"] must be a table'),
        ('[subjects.s01]\nhands = "left"\n', "unknown [subjects.\"s01\"] key 'hands'"),
    ],
)
def test_a_wrong_config_is_refused_naming_the_file_and_the_key(tmp_path, text, needle):
    path = _write(tmp_path, text)
    with pytest.raises(ValueError) as e:
        read_study_config(path)
    assert str(path) in str(e.value) and needle in str(e.value), str(e.value)


def test_the_command_line_refuses_a_wrong_config_in_one_line(tmp_path, capsys):
    (tmp_path / "a" / "depth").mkdir(parents=True)
    (tmp_path / "study.toml").write_text("[tracker]\nthesis = 1\n")  # found beside the data
    assert main(["track-many", str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "jaxhand track-many: error: " in err
    assert "study.toml: [tracker] thesis must be true or false" in err
    assert main(["track-many", str(tmp_path / "nowhere"), "--out", str(tmp_path / "o")]) == 2
    assert "nowhere: no such folder or LIST file" in capsys.readouterr().err
    (tmp_path / "study.toml").write_text(SMALL_TOML)
    assert main(["track-many", str(tmp_path), "--out", str(tmp_path / "o"), "--slurm"]) == 2
    assert "--slurm wants the jobs' options: a [slurm] table" in capsys.readouterr().err


SLURM_TOML = """
[slurm]
jobs = 10
cores = 4
memory = "16GB"
walltime = "02:00:00"
queue = "normal"
account = "lab"
job_extra_directives = ["--gres=gpu:1"]
job_script_prologue = ["module load python/3.11"]
"""


def test_the_slurm_job_script_is_sound(tmp_path, capsys):
    config = read_study_config(_write(tmp_path, SMALL_TOML + SLURM_TOML))
    script = study.slurm_script(config)
    lines = script.splitlines()
    assert lines[0].startswith("#!") and "bash" in lines[0]
    for directive in ("-p normal", "-A lab", "--cpus-per-task=4", "-t 02:00:00",
                      "--gres=gpu:1", "--mem="):  # fmt: skip
        assert any(x.startswith(f"#SBATCH {directive}") for x in lines), (directive, script)
    assert "module load python/3.11" in lines and any("XLA_PYTHON_CLIENT_PREALLOCATE=false" in x
                                                      for x in lines)  # fmt: skip
    worker = next(x for x in lines if "distributed.cli.dask_worker" in x)
    # one single-threaded process per core, all on the scheduler the study starts
    assert "SCHEDULER_ADDRESS" in worker and "--nthreads 1" in worker
    assert "--nworkers 4" in worker and "--nanny" in worker
    shell = shutil.which("bash")
    if shell:
        subprocess.run([shell, "-n"], input=script, text=True, check=True)  # it parses
    # the command line's dry run prints it
    (tmp_path / "rec" / "depth").mkdir(parents=True)
    argv = ["track-many", str(tmp_path), "--out", str(tmp_path / "out"), "--config",
            str(tmp_path / "x.toml"), "--slurm", "--dry-run"]  # fmt: skip
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "rec: to track" in out and "#SBATCH --cpus-per-task=4" in out
    assert not (tmp_path / "out").exists()
    # and refuses what SLURMCluster would not take
    for bad, needle in [("cpus = 4\n", "unknown [slurm] key 'cpus'"),
                        ("cores = 0\n", "[slurm] cores must be a whole number"),
                        ('cores = 4\njob_extra_directives = "--gres=gpu:1"\n',
                         "job_extra_directives must be a list of texts"),
                        ("cores = 4\n", "[slurm] wants memory")]:  # fmt: skip
        config = read_study_config(_write(tmp_path, "[slurm]\n" + bad))
        with pytest.raises(ValueError, match=r"x\.toml: ") as e:
            study.slurm_script(config)
        assert needle in str(e.value), str(e.value)


def test_a_study_starts_its_own_local_cluster(tmp_path, capsys):
    (tmp_path / "data" / "empty" / "depth").mkdir(parents=True)  # a recording without frames
    rows = track_many(tmp_path / "data", tmp_path / "out", config=SMALL, workers=1,
                      cache_dir=None, dashboard=":0")  # fmt: skip
    assert [(r["name"], r["status"]) for r in rows] == [("empty", "failed")]
    assert rows[0]["error"] == f"{tmp_path / 'data' / 'empty' / 'depth'}: no depth PNGs"
    err = capsys.readouterr().err
    assert "dashboard: http://" in err and "study [" in err and "1/1 recordings" in err
    assert _summary(tmp_path / "out")["empty"]["status"] == "failed"


# ---------------------------------------------------------------------------------------------
# a study on two worker processes


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, memory_limit="6GiB",
                      dashboard_address=":0") as cluster, Client(cluster) as c:  # fmt: skip
        yield c


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    """s01, s02, and bad: s01 with its last depth PNG truncated."""
    root = tmp_path_factory.mktemp("study")
    make_recording("abduction", root / "s01", first=3, seed=1)
    make_recording("abduction", root / "s02", first=3, seed=2)
    shutil.copytree(root / "s01", root / "bad")
    png = root / "bad" / "depth" / "000002.png"
    png.write_bytes(png.read_bytes()[:200])
    (root / "study.toml").write_text(SMALL_TOML)
    return root


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("cache") / "xla"


@pytest.fixture(scope="module")
def first_run(root, client, cache, tmp_path_factory):
    """The study tracked on the workers (in a thread) while s01 and s02 are tracked here, in
    this process, for reference (the three compilations overlap)."""
    out = tmp_path_factory.mktemp("results")
    reference = tmp_path_factory.mktemp("reference")
    with ThreadPoolExecutor(1) as pool:
        rows = pool.submit(track_many, root, out, config=SMALL, client=client, progress=False,
                           cache_dir=cache)  # fmt: skip
        for name in ("s01", "s02"):
            track_recording(root / name, reference / name, config=SMALL.tracker_config(),
                            progress=False)  # fmt: skip
        return out, rows.result(), reference


@pytest.fixture(scope="module")
def reference(first_run):
    return first_run[2]


def test_a_study_on_two_workers_equals_single_process_runs(first_run, root, reference, cache):
    out, rows, _ = first_run
    assert [(r["name"], r["status"]) for r in rows] == [
        ("bad", "failed"), ("s01", "done"), ("s02", "done")]  # fmt: skip
    for name in ("s01", "s02"):
        assert _result_files(out / name) == _result_files(reference / name), name
    summary = _summary(out)
    assert list(summary) == ["bad", "s01", "s02"]
    assert set(next(iter(summary.values()))) == set(study.SUMMARY_COLUMNS)
    bad = summary["bad"]
    assert bad["error"].startswith(str(root / "bad" / "depth" / "000002.png"))  # named
    assert "truncated" in bad["error"] and bad["path"] == str(root / "bad")
    for name in ("s01", "s02"):
        r = summary[name]
        assert (r["frames"], r["n_frames"], r["lost"], r["error"]) == ("3", "3", "0", "")
        assert 0 <= float(r["mean_outlier_share"]) <= 1 and float(r["s_per_frame"]) > 0
        assert r["hand"] == "right" and r["result"] == str(out / name)
        run = json.loads((out / name / "run.json").read_text())
        assert run["config"] == json.loads(json.dumps(SMALL.tracker_config().to_dict()))
    assert cache.is_dir()  # the workers' cache, not the user's


def test_a_rerun_computes_nothing(first_run, root, client, cache):
    out, _, _ = first_run
    stamps = {p: p.stat().st_mtime_ns for p in out.rglob("*")
              if p.is_file() and p.relative_to(out).parts[0] in ("s01", "s02")}  # fmt: skip
    rows = track_many(root, out, config=SMALL, client=client, progress=False, cache_dir=cache)
    assert [r["status"] for r in rows] == ["failed", "skipped", "skipped"]  # bad tried again
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps
    assert _summary(out)["s01"]["status"] == "skipped"
    # without the broken one no cluster is even asked for: this scheduler does not exist
    (root / "good.txt").write_text("s01\ns02\n")
    rows = track_many(root / "good.txt", out, config=SMALL, scheduler="tcp://127.0.0.1:9",
                      progress=False)  # fmt: skip
    assert [r["status"] for r in rows] == ["skipped", "skipped"]


def test_a_partial_result_is_resumed_to_the_files_of_an_uninterrupted_run(
    root, client, cache, reference, tmp_path
):
    out = tmp_path / "results"
    track_recording(root / "s01", out / "s01", config=SMALL.tracker_config(), stop=1,
                    progress=False)  # fmt: skip
    run_path = out / "s01" / "run.json"
    run = json.loads(run_path.read_text())
    del run["finished"]  # as a run killed after its first frame leaves it
    run_path.write_text(json.dumps(run))
    (root / "one.txt").write_text("s01\n")
    found = find_recordings(root / "one.txt")
    assert [p["action"] for p in study.plan_study(found, out, SMALL)] == ["resume"]
    rows = track_many(found, out, config=SMALL, client=client, progress=False, cache_dir=cache)
    assert rows[0]["status"] == "done"
    assert _result_files(out / "s01") == _result_files(reference / "s01")
    # a result of other settings is neither skipped nor resumed, but reported
    other = StudyConfig(thesis=True, hypotheses=(4, 2, 8))
    assert study.plan_study(found, out, other)[0]["action"] == "fail"
    rows = track_many(found, out, config=other, client=client, progress=False, cache_dir=cache)
    assert rows[0]["status"] == "failed" and "other tracker settings" in rows[0]["error"]


def test_the_command_line_runs_a_study_on_a_scheduler(first_run, root, client, capsys):
    out, _, _ = first_run
    argv = ["track-many", str(root), "--out", str(out), "--scheduler",
            client.scheduler.address, "--quiet"]  # fmt: skip
    assert main(argv) == 1  # the broken recording failed again
    cap = capsys.readouterr()
    assert "0 tracked, 2 skipped (finished before), 1 failed of 3 recordings" in cap.out
    assert "settings from " + str(root / "study.toml") in cap.err
    assert "failed: bad: " in cap.err and "000002.png" in cap.err
    assert main([*argv[:4], "--dry-run"]) == 0
    assert (
        "bad: to track\ns01: finished: skipped\ns02: finished: skipped" in capsys.readouterr().out
    )


def test_a_worker_killed_mid_run_leaves_a_study_that_completes_identically(client, cache, tmp_path):
    data = tmp_path / "data"
    make_recording("abduction", data / "long", first=20, seed=4)
    reference = tmp_path / "reference"
    track_recording(data / "long", reference, config=SMALL.tracker_config(), progress=False)
    out = tmp_path / "results"
    run_path = out / "long" / "run.json"
    killed = []

    def kill_when_tracking():
        t_end = time.monotonic() + 120
        while time.monotonic() < t_end:
            try:
                run = json.loads(run_path.read_text())
            except (OSError, ValueError):
                run = {}
            if run.get("frames_done", 0) >= 3 and not run.get("finished"):
                busy = [w for w, keys in client.processing().items()
                        if any(str(k).startswith("track-long") for k in keys)]  # fmt: skip
                if busy:
                    pid = client.run(os.getpid, workers=busy)[busy[0]]
                    os.kill(pid, signal.SIGKILL)
                    killed.append(run["frames_done"])
                    return
            time.sleep(0.005)

    watcher = threading.Thread(target=kill_when_tracking, daemon=True)
    watcher.start()
    rows = track_many(data, out, config=SMALL, client=client, progress=False, cache_dir=cache)
    watcher.join(timeout=5)
    assert killed, "the worker finished before it could be killed"
    assert rows[0]["status"] == "done", rows[0]
    assert _result_files(out / "long") == _result_files(reference)
    run = json.loads(run_path.read_text())
    assert run["timings"]["frames_this_run"] < 20  # the rescheduled task resumed the result
