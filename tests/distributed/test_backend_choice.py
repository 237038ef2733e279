"""Choosing a backend: the flags that go together, and a local run that never imports Ray."""

import subprocess
import sys
from pathlib import Path

import pytest

from muzero.cli import main
from muzero.config import load_config
from muzero.training.run import config_warnings

CONFIG = Path(__file__).parents[2] / "configs" / "tictactoe.toml"


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (
            ["--sync", "--backend", "ray"],
            "--sync trains in this one process: it takes no --backend",
        ),
        (["--address", "auto"], "--address names a Ray cluster: it needs --backend ray"),
    ],
)
def test_flags_that_do_not_go_together(tmp_path, capsys, flags, message):
    assert main(["train", str(CONFIG), "--run-dir", str(tmp_path / "run"), *flags]) == 2
    assert capsys.readouterr().err.strip().endswith(message)
    assert not (tmp_path / "run").exists()


def test_the_local_backend_does_not_import_ray():
    code = (
        "import sys, muzero.cli, muzero.training.run, muzero.training.trainer;"
        "muzero.cli.build_parser().parse_args(['train', 'x.toml']);"
        "print('ray' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_gpus_asked_of_ray_for_a_role_on_the_cpu_warn():
    assert not [w for w in config_warnings(load_config(CONFIG)) if "GPU" in w]
    asked = ["ray.learner_num_gpus=1", "ray.selfplay_num_gpus=0.5", "training.device=auto"]
    warnings = [w for w in config_warnings(load_config(CONFIG, asked)) if "GPU" in w]
    assert warnings == [
        'ray.selfplay_num_gpus = 0.5 asks Ray for GPUs, but selfplay.device = "cpu" leaves '
        'them idle; set it to "auto" or "cuda"'
    ]
