"""Config loading, overrides and the errors a user sees for bad input."""

from pathlib import Path

import pytest

from games.gym_env import is_gym_id
from muzero.config import ConfigError, RunConfig, load_config, to_toml
from muzero.training.run import config_warnings

CONFIGS = sorted(Path(__file__).parent.parent.joinpath("configs").glob("*.toml"))


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_every_shipped_config_loads_and_round_trips(path, tmp_path):
    config = load_config(path)
    assert config.name == path.stem
    copy = tmp_path / path.name
    copy.write_text(to_toml(config))
    assert load_config(copy) == config


def test_defaults_and_overrides():
    config = load_config(
        None,
        [
            "search.num_simulations=50",
            "game.name=connect_four",
            "training.learning_rate=0.1",
            "selfplay.add_noise=false",
        ],
    )
    assert config.search.num_simulations == 50
    assert config.game.name == "connect_four"
    assert config.training.learning_rate == 0.1
    assert config.selfplay.add_noise is False
    assert RunConfig().search.pb_c_init == 1.25 and RunConfig().search.pb_c_base == 19652


def test_unknown_key_names_key_file_and_closest(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[search]\nnum_simualtions = 10\n")
    with pytest.raises(ConfigError) as e:
        load_config(path)
    message = str(e.value)
    assert str(path) in message and "search.num_simualtions" in message
    assert "did you mean 'search.num_simulations'" in message


def test_unknown_section(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[serch]\nnum_simulations = 10\n")
    with pytest.raises(ConfigError, match=r"unknown key 'serch'.*did you mean 'search'"):
        load_config(path)


@pytest.mark.parametrize(
    "override, fragment",
    [
        ("search.num_simulations=0", "out of range"),
        ("search.num_simulations=1.5", "expected int"),
        ("search.algorithm=beam", "expected 'puct' | 'gumbel'"),
        ("game.discount=1.5", "out of range"),
        ("selfplay.add_noise=3", "expected bool"),
        ("search", "expected KEY=VALUE"),
    ],
)
def test_bad_values_name_key_value_and_allowed(override, fragment):
    with pytest.raises(ConfigError) as e:
        load_config(None, [override])
    assert fragment in str(e.value)
    if "=" in override:
        assert override.split("=")[0] in str(e.value)


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ConfigError, match="no such config file"):
        load_config(tmp_path / "nope.toml")
    bad = tmp_path / "broken.toml"
    bad.write_text("[search\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)


def test_known_bounds_property():
    assert RunConfig().search.known_bounds is None
    config = load_config(None, ["search.known_bounds_min=-1", "search.known_bounds_max=1"])
    assert config.search.known_bounds == (-1.0, 1.0)


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_single_player_configs_sample_every_move(path):
    # temperature_moves is a board-game rule: T = 0 after move 30 of a 2,000-step episode leaves
    # self-play greedy for the rest of it, which stopped MinAtar Freeway and Seaquest exploring.
    # The rule itself lives in `config_warnings`, which `muzero train` prints.
    config = load_config(path)
    assert config_warnings(config) == [], f"{path.name} needs a temperature_schedule"
    if is_gym_id(config.game.name):
        assert all(t > 0 for _, t in config.selfplay.temperature_schedule)


def test_consistency_loss_needs_a_projector(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[training]\nconsistency_loss_weight = 2.0\n")
    with pytest.raises(ConfigError, match=r"bad\.toml.*consistency_loss_weight.*projection_size"):
        load_config(path)
    config = load_config(path, ["network.projection_size=64"])
    assert config.network.projection_size == 64
