"""The campaign engine: in process (no Ray at all), a local Ray, a Ray cluster: the same
results wherever the runs went."""

from __future__ import annotations

import importlib.util
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from armctl import engine
from armctl.engine import EngineError, run_many, run_seed

HAVE_RAY = importlib.util.find_spec("ray") is not None


def _square(x: int) -> int:
    return x * x


def _draw(payload: tuple[int, int]) -> float:
    return float(np.random.default_rng(run_seed(*payload)).standard_normal())


def test_in_process_keeps_order_and_reports_the_mode():
    assert run_many(_square, range(5), progress=False) == [0, 1, 4, 9, 16]
    assert engine.last_run.mode == "in-process" and engine.last_run.startup_s == 0.0
    assert run_many(_square, [3], workers=1) == [9]  # one worker is this process


def test_chunks_cover_every_payload_in_order():
    from armctl.engine import CHUNKS_PER_CPU, _chunks

    items = list(range(10_000))
    chunks = _chunks(items, 4)
    assert [x for c in chunks for x in c] == items
    assert len(chunks) == 4 * CHUNKS_PER_CPU + 1  # 39 per chunk, the last one short
    assert [len(c) for c in _chunks(items[:7], 2)] == [1] * 7


def test_run_seed_is_the_spawned_child():
    children = np.random.SeedSequence(42).spawn(5)
    for i, child in enumerate(children):
        assert np.array_equal(run_seed(42, i).generate_state(4), child.generate_state(4))
    assert _draw((42, 3)) != _draw((42, 4)) and _draw((42, 3)) == _draw((42, 3))


def test_bad_options_refused(capsys):
    from armctl.cli.main import main

    with pytest.raises(EngineError, match="--workers"):
        run_many(_square, [1], workers=0)
    with pytest.raises(EngineError, match="give one of them"):
        run_many(_square, [1], workers=2, address="auto")
    assert main(["montecarlo", "--runs", "2", "--tolerances", "mg996r", "--workers", "0"]) == 2
    assert "--workers must be" in capsys.readouterr().err
    if HAVE_RAY:  # nothing listens there: a clear error in seconds
        assert main(["montecarlo", "--runs", "2", "--tolerances", "mg996r", "--ray", f"127.0.0.1:{_free_port()}"]) == 2
        assert "no Ray cluster at 127.0.0.1:" in capsys.readouterr().err


def test_no_ray_import_without_options():
    code = ("import sys\n"
            "from armctl.montecarlo.campaign import run_campaign\n"
            "from armctl.montecarlo.tolerances import parse_tolerances\n"
            "from hostlink.mission import parse_mission\n"
            "m = parse_mission('[[step]]\\nlabel = \"P1\"\\nmove = [163.9, 17.22, 211.0]\\n')\n"
            "c = run_campaign(m, parse_tolerances('[deadband_us]\\nspread = 1.0\\n'), 2, progress=False)\n"
            "from armctl.cli.main import build_parser; build_parser()\n"
            "assert c.summary['runs'] == 2\n"
            "print('ray' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


def test_selftest_shards_do_not_depend_on_the_executor():
    from armctl.selftest.campaign import run_campaign

    def backwards(fn, jobs):  # another executor: runs the shards last to first
        return [fn(j) for j in reversed(jobs)][::-1]

    frames = 500  # two shards of 250
    a = run_campaign(frames, None, 4, shard_frames=300)
    b = run_campaign(frames, None, 4, run_many=backwards, shard_frames=300)
    assert a.frames == b.frames and a.counts["ticks"] == b.counts["ticks"] > 0
    assert sum(a.frames.values()) >= frames


# ---------------------------------------------------------------- Ray: local and cluster
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class HeadNode:
    """``ray start --head --block`` in its own process group, stopped by that group only
    (``ray stop`` would stop every Ray on the machine)."""

    def __init__(self, cpus: int = 2) -> None:
        self.port = _free_port()
        ray_bin = Path(sys.executable).with_name("ray")
        self.log = tempfile.TemporaryFile()  # the head's output, shown if it never comes up
        self.proc = subprocess.Popen(
            [str(ray_bin), "start", "--head", "--block", f"--num-cpus={cpus}", f"--port={self.port}",
             "--include-dashboard=false", "--disable-usage-stats"],
            stdout=self.log, stderr=subprocess.STDOUT, start_new_session=True)
        self.address = f"127.0.0.1:{self.port}"

    def wait_up(self, timeout_s: float = 120.0) -> None:
        """A first start on a fresh, loaded machine has taken over 40 s here."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"ray head exited with {self.proc.returncode}: {self._output()}")
            try:
                with socket.create_connection(("127.0.0.1", self.port), timeout=0.5):
                    return
            except OSError:
                time.sleep(0.3)
        raise TimeoutError(f"ray head did not come up in {timeout_s:.0f} s: {self._output()}")

    def _output(self) -> str:
        self.log.seek(0)
        return self.log.read()[-2000:].decode(errors="replace")

    def stop(self) -> None:
        for sig, wait_s in ((signal.SIGTERM, 3.0), (signal.SIGKILL, 10.0)):
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                return
            try:
                self.proc.wait(timeout=wait_s)
                return
            except subprocess.TimeoutExpired:
                continue



@pytest.mark.skipif(not HAVE_RAY, reason="ray is not installed (pip install 'armsim[cluster]')")
@pytest.mark.timeout(300)
def test_same_results_in_process_local_ray_and_cluster():
    from armctl.montecarlo.campaign import run_campaign
    from armctl.montecarlo.tolerances import parse_tolerances
    from armctl.selftest.campaign import run_campaign as fuzz
    from hostlink.mission import parse_mission

    mission = parse_mission('[defaults]\ndwell_s = 0.1\n[[step]]\nlabel = "P1"\nmove = [163.9, 17.22, 211.0]\n'
                            '[[step]]\nlabel = "P2"\nmove = [210.0, 50.0, 150.0]\n')
    tols = parse_tolerances('servo = "MG996R"\n[joint_zero_deg]\ndist = "spline"\nteeth = 25\nhorn_arms = 4\n'
                            '[deadband_us]\ndist = "uniform"\nnominal = 5.0\nspread = 2.0\n'
                            '[adc_offset_counts]\nspread = 4.0\n')
    head = HeadNode()  # starting in the background while the in-process runs go
    try:
        here = run_campaign(mission, tols, 6, seed=11, progress=False).summary
        fuzz_here = fuzz(600, None, 2, shard_frames=300)
        local = run_campaign(mission, tols, 6, seed=11, workers=2, progress=False)
        assert local.engine.mode == "local-ray" and local.engine.cpus == 2
        assert local.summary == here
        head.wait_up()
        remote = run_campaign(mission, tols, 6, seed=11, address=head.address, progress=False)
        assert remote.engine.mode == "cluster"
        assert remote.summary == here
        fuzz_remote = fuzz(600, None, 2, run_many=lambda fn, jobs: run_many(fn, jobs, address=head.address),
                           shard_frames=300)
        assert fuzz_remote.frames == fuzz_here.frames and fuzz_remote.counts["ticks"] == fuzz_here.counts["ticks"]
    finally:
        head.stop()
    assert here["overall"]["n"] == 12 and here["overall"]["worst_mm"] > here["overall"]["mean_mm"] > 0
