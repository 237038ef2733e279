"""Role resources and the self-play actor count of a Ray run (no Ray needed)."""

import pytest

from muzero.config import ConfigError, load_config
from muzero.distributed.resources import num_selfplay_actors, role_resources


def config(*overrides: str):
    return load_config(None, list(overrides))


def test_role_resources_read_the_ray_section():
    c = config("ray.learner_num_gpus=1", "ray.selfplay_num_cpus=0.5", "ray.selfplay_num_gpus=0.25")
    assert role_resources(c, "learner") == {"num_cpus": 1.0, "num_gpus": 1.0}
    assert role_resources(c, "selfplay") == {"num_cpus": 0.5, "num_gpus": 0.25}
    assert role_resources(c, "evaluation") == {"num_cpus": 0.0, "num_gpus": 0.0}


def test_gpus_above_one_must_be_whole():
    assert role_resources(config("ray.learner_num_gpus=2"), "learner")["num_gpus"] == 2.0
    with pytest.raises(ConfigError, match="ray.learner_num_gpus = 1.5"):
        role_resources(config("ray.learner_num_gpus=1.5"), "learner")


@pytest.mark.parametrize(
    ("overrides", "cluster", "want"),
    [
        ((), {"CPU": 16.0}, 15),  # one CPU each beside the learner's one
        (("selfplay.num_actors=3",), {"CPU": 16.0}, 3),  # the config's count wins
        (("ray.selfplay_num_cpus=0.5",), {"CPU": 4.0}, 6),
        (("ray.learner_num_cpus=2",), {"CPU": 2.0}, 1),  # at least one
        # GPUs cap the count too: (1 - 0.5 for the learner) / 0.125 per actor.
        (("ray.learner_num_gpus=0.5", "ray.selfplay_num_gpus=0.125"), {"CPU": 64.0, "GPU": 1.0}, 4),
        # An evaluation actor that asks for a CPU takes it from the actors.
        (("evaluation.games=10", "ray.evaluation_num_cpus=1"), {"CPU": 16.0}, 14),
        (("ray.evaluation_num_cpus=1",), {"CPU": 16.0}, 15),  # no evaluation, no actor for it
        (("ray.selfplay_num_cpus=0",), {"CPU": 8.0}, 7),  # asking for nothing: one per CPU
    ],
)
def test_actor_count_fits_the_cluster(overrides, cluster, want):
    assert num_selfplay_actors(config(*overrides), cluster) == want
