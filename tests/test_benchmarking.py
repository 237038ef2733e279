"""muzero.benchmarking: the machine description every benchmark prints beside its figures, how a
benchmark stops the training it runs, and the first checkpoint whose episodes reach the cap."""

import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from muzero.benchmarking import (
    first_at_cap,
    machine_info,
    print_result,
    rate_per_second,
    wait_or_stop,
)

X86 = """processor\t: 0
vendor_id\t: AuthenticAMD
model name\t: AMD EPYC 7B13
flags\t\t: fpu sse sse2 avx avx2 fma
processor\t: 1
model name\t: AMD EPYC 7B13
flags\t\t: fpu sse sse2 avx avx2 fma
"""


def test_machine_info_reads_the_model_and_the_widest_simd_extension():
    info = machine_info(X86)
    assert info["cpu"] == "AMD EPYC 7B13"
    assert info["simd"] == "avx2"
    assert machine_info(X86.replace("avx2", "avx2 avx512f avx512bw"))["simd"] == "avx512f"
    assert machine_info(X86.replace(" avx avx2", ""))["simd"] is None


def test_machine_info_reads_arm_features_and_survives_no_cpuinfo():
    arm = "processor\t: 0\nFeatures\t: fp asimd evtstrm aes\nCPU part\t: 0xd0c\n"
    assert machine_info(arm)["simd"] == "asimd"
    info = machine_info("")
    assert info["simd"] is None
    assert isinstance(info["cpu"], str)


def test_print_result_is_one_json_line_with_the_machine(capsys):
    print_result({"steps_per_s": 7.5})
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 1
    result = json.loads(lines[0])
    assert result["steps_per_s"] == 7.5
    assert set(result["machine"]) == {"cpu", "cores", "simd", "arch", "torch", "python"}
    assert result["machine"]["torch"] is not None  # the test environment has torch


# A stand-in for `muzero train`: runs until the run directory's STOP file appears.
_UNTIL_STOP = (
    "import pathlib, sys, time\n"
    "stop = pathlib.Path(sys.argv[1]) / 'STOP'\n"
    "while not stop.exists():\n"
    "    time.sleep(0.02)\n"
)


def test_training_is_stopped_by_its_stop_file_when_the_time_is_up(tmp_path):
    process = subprocess.Popen([sys.executable, "-c", _UNTIL_STOP, str(tmp_path)])
    wait_or_stop(process, tmp_path, max_seconds=0.2)
    assert (tmp_path / "STOP").exists() and process.returncode == 0


@pytest.mark.skipif(threading.current_thread() is not threading.main_thread(), reason="signals")
def test_a_killed_benchmark_stops_its_training_first(tmp_path):
    before = signal.getsignal(signal.SIGTERM)
    process = subprocess.Popen([sys.executable, "-c", _UNTIL_STOP, str(tmp_path)])
    timer = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGTERM))
    timer.start()
    try:
        with pytest.raises(SystemExit, match="interrupted: training stopped"):
            wait_or_stop(process, tmp_path, max_seconds=60)
    finally:
        timer.cancel()
    assert process.returncode == 0  # it left by its STOP file, not orphaned
    assert signal.getsignal(signal.SIGTERM) is before  # the handler was put back


def test_training_that_fails_is_reported(tmp_path):
    process = subprocess.Popen([sys.executable, "-c", "raise SystemExit(3)"])
    with pytest.raises(SystemExit, match="status 3"):
        wait_or_stop(process, tmp_path, max_seconds=30)


def scorer(results: dict[str, bool], scored: list[str]):
    def score(path: Path) -> dict:
        scored.append(path.name)
        return {"step": int(path.name), "all_reach_500": results[path.name]}

    return score


def test_scoring_stops_at_the_first_checkpoint_at_the_cap_and_keeps_its_seconds(capsys):
    scored: list[str] = []
    score = scorer({"0": False, "250": True, "500": True}, scored)
    checkpoints = [(1.04, Path("0")), (2.26, Path("250")), (3.5, Path("500"))]
    rows, hit = first_at_cap(checkpoints, score, "live")
    assert scored == ["0", "250"]  # a later checkpoint cannot make seconds_to_500 earlier
    assert hit == {"step": 250, "all_reach_500": True, "seconds": 2.3}
    assert [r["seconds"] for r in rows] == [1.0, 2.3]
    logged = [json.loads(line) for line in capsys.readouterr().err.splitlines()]
    assert [(r["step"], r["weights"]) for r in logged] == [(0, "live"), (250, "live")]


def test_no_checkpoint_at_the_cap_scores_them_all_and_gives_none(capsys):
    scored: list[str] = []
    score = scorer({"0": False, "250": False}, scored)
    rows, hit = first_at_cap([(1.0, Path("0")), (2.0, Path("250"))], score)
    assert hit is None and scored == ["0", "250"] and len(rows) == 2
    assert all("weights" not in json.loads(line) for line in capsys.readouterr().err.splitlines())


def test_rate_per_second_stops_at_the_count_and_takes_the_median():
    calls = []

    def work() -> int:
        calls.append(1)
        return 5

    assert rate_per_second(work, seconds=100.0, repeats=3, count=20) > 0
    assert len(calls) == 3 * 4  # 20 units of 5 per run, whatever the seconds
