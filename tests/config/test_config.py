"""Config validation: every bad value stops with one message naming its dotted key."""

from __future__ import annotations

import dataclasses

import pytest

from mindseye.config.pipeline import load_pipeline
from mindseye.errors import ConfigError


def test_repository_config_loads_both_profiles():
    from support import REPO

    quick = load_pipeline(REPO / "pipeline.yaml")
    paper = load_pipeline(REPO / "pipeline.yaml", "paper")
    assert quick.profile == "quick" and paper.profile == "paper"
    assert quick.config.collect.icub_tool.image_width == 320
    assert paper.config.collect.infants.explored == 30 > quick.config.collect.infants.explored
    assert paper.config.collect.pibb.n_samples == 10  # K of the paper


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (
            {"collect.workerz": 2},
            "collect.workerz: unknown key (expected one of: chunk_compression, chunk_level, dmp, events, exploration, "
            "fetch_sort, icub_tool, image_format, infants, mcap_library, pc_map, pibb, scenes, shard_episodes, "
            "validate_messages, workers)",
        ),
        ({"collect.workers": "two"}, "collect.workers: expected an integer >= 1 and <= 64, got 'two'"),
        ({"collect.workers": 0}, "collect.workers: expected an integer >= 1 and <= 64, got 0"),
        ({"collect.workers": 2.5}, "collect.workers: expected an integer >= 1 and <= 64, got 2.5"),
        ({"collect.icub_tool.image_width": 3}, "collect.icub_tool.image_width: expected an integer >= 16 and <= 4096, got 3"),
        ({"collect.icub_tool.timestep": -0.1}, "collect.icub_tool.timestep: expected a number > 0 and <= 0.01, got -0.1"),
        ({"collect.icub_tool.table_size": [0.3]}, "collect.icub_tool.table_size: expected a list of 2 numbers > 0, got [0.3]"),
        ({"collect.icub_tool.table_size": [0.3, -1]}, "collect.icub_tool.table_size[1]: expected a number > 0, got -1.0"),
        ({"collect.image_format": "jpeg"}, "collect.image_format: expected one of 'png', 'raw', got 'jpeg'"),
        ({"collect.scenes": ["icub_toys"]}, "collect.scenes[0]: expected one of 'icub_tool', 'fetch_sort', got 'icub_toys'"),
        (
            {"collect.scenes": ["icub_tool", "icub_tool"]},
            "collect.scenes: expected distinct scene names, got ['icub_tool', 'icub_tool']",
        ),
        (
            {"collect.fetch_sort.goals": {"green": "left"}},
            "collect.fetch_sort.goals: unknown colour 'green' (expected some of: red, blue)",
        ),
        ({"collect.fetch_sort.goals": {"red": "up"}}, "collect.fetch_sort.goals.red: expected one of 'left', 'right', got 'up'"),
        ({"collect.infants.n_events": [2, 7]}, "collect.infants.n_events[1]: expected an integer >= 2 and <= 6, got 7"),
        ({"collect.infants.n_events": []}, "collect.infants.n_events: expected distinct group sizes, got []"),
        ({"collect.infants.n_events": [2, 2]}, "collect.infants.n_events: expected distinct group sizes, got [2, 2]"),
        ({"collect.infants.explored": 0}, "collect.infants.explored: expected an integer >= 1, got 0"),
        (
            {"collect.exploration.n_neurons": 4},
            "collect.exploration.n_neurons: 4 PMC neurons cannot bind the 6 events of infants.n_events",
        ),
        ({"collect.pibb.decay": 1.5}, "collect.pibb.decay: expected a number > 0 and <= 1, got 1.5"),
        (
            {"collect.exploration.control_dt": 0.021},
            "collect.exploration.control_dt: 0.021 s is not a whole number of physics steps of 0.002 s",
        ),
        ({"collect.icub_tool.toy_position": [2.0, 0.0]}, "collect.icub_tool.toy_position: [2.0, 0.0] is not on the table"),
        ({"collect.dmp": 5}, "collect.dmp: expected a mapping, got 5"),
        ({"seed": True}, "seed: expected an integer >= 0, got True"),
    ],
)
def test_bad_values_name_their_dotted_key(write_config, overrides, message):
    path = write_config(overrides)
    with pytest.raises(ConfigError) as err:
        load_pipeline(path)
    assert str(err.value) == f"{path}: {message}"


def test_profile_overrides_merge_and_unknown_profile(write_config):
    path = write_config({"profiles": {"tiny": {"collect": {"dmp": {"duration": 0.5}}}}})
    cfg = load_pipeline(path, "tiny").config
    assert cfg.collect.dmp.duration == 0.5
    assert cfg.collect.dmp.alpha_y == 25.0  # untouched siblings keep the base value
    with pytest.raises(ConfigError, match=r"profile: unknown profile 'huge' \(expected one of: tiny\)$"):
        load_pipeline(path, "huge")


def test_profile_keys_are_validated_too(write_config):
    path = write_config({"profiles": {"quick": {"collect": {"dmp": {"durtion": 1.0}}}}})
    with pytest.raises(ConfigError, match=r": profiles\.quick\.collect\.dmp\.durtion: unknown key"):
        load_pipeline(path)


def test_a_partial_file_inherits_the_defaults(write_config):
    from mindseye.config.pipeline import PipelineConfig

    loaded = load_pipeline(write_config(text="seed: 3\n"))
    assert loaded.profile == "" and loaded.config == dataclasses.replace(PipelineConfig(), seed=3)
    empty = load_pipeline(write_config(text=""))
    assert empty.config == PipelineConfig()
    with pytest.raises(ConfigError, match=r"profile: unknown profile 'paper' \(expected one of: none defined\)$"):
        load_pipeline(write_config(text="seed: 3\n"), "paper")
    with pytest.raises(ConfigError, match=r"default_profile: unknown profile 'quick' \(expected one of: none defined\)$"):
        load_pipeline(write_config(text="default_profile: quick\n"))


def test_an_empty_section_keeps_its_defaults(write_config):
    from mindseye.config.pipeline import PipelineConfig

    loaded = load_pipeline(write_config(text="collect:\n  # workers: 1\nprofiles:\n  quick:\n    learn:\n"), "quick")
    assert loaded.config == PipelineConfig()


def test_a_config_error_survives_a_trip_to_a_worker_process():
    import pickle

    err = pickle.loads(pickle.dumps(ConfigError("collect.workers", "expected an integer >= 1, got 0")))
    assert str(err) == "collect.workers: expected an integer >= 1, got 0" and err.key == "collect.workers"


def test_unknown_keys_are_reported_first_wherever_they_are(write_config):
    # An unknown section beats the (also unknown) default profile and a bad value elsewhere.
    path = write_config(text="default_profile: huge\ncollect: {workers: 0}\nlearnn: {}\n")
    with pytest.raises(ConfigError) as err:
        load_pipeline(path)
    known = "bench, collect, data_dir, evaluate, executor, learn, seed"
    assert str(err.value) == f"{path}: learnn: unknown key (expected one of: {known})"
    # A misspelt key deep in the tree beats a bad value earlier in the file.
    path = write_config(text="collect: {workers: 0, icub_tool: {tabel_top: 0.5}}\n")
    with pytest.raises(ConfigError, match=r": collect\.icub_tool\.tabel_top: unknown key"):
        load_pipeline(path)


def test_pipeline_yaml_lists_exactly_the_defaults():
    """The dataclasses are the one source of defaults; pipeline.yaml shows them and must agree."""
    import yaml
    from support import REPO

    from mindseye.config.params import to_mapping
    from mindseye.config.pipeline import PipelineConfig

    tree = yaml.safe_load((REPO / "pipeline.yaml").read_text())
    for key in ("profiles", "default_profile"):
        tree.pop(key)
    assert tree == to_mapping(PipelineConfig())


def test_set_overrides_are_yaml_typed(write_config):
    path = write_config()
    cfg = load_pipeline(path, overrides=["collect.workers=1", "collect.icub_tool.toy_position=[0.45, -0.12]"]).config
    assert cfg.collect.workers == 1
    assert cfg.collect.icub_tool.toy_position == (0.45, -0.12)
    with pytest.raises(ConfigError, match=r"--set: expected dotted.key=value, got 'collect.workers'$"):
        load_pipeline(path, overrides=["collect.workers"])
    with pytest.raises(ConfigError, match=r"collect\.wrkers: unknown key"):
        load_pipeline(path, overrides=["collect.wrkers=1"])


def test_unreadable_files(tmp_path, write_config):
    with pytest.raises(ConfigError, match=r"nope\.yaml: cannot read config file \(No such file or directory\)$"):
        load_pipeline(tmp_path / "nope.yaml")
    path = write_config(text="collect: [1, 2\n")
    with pytest.raises(ConfigError, match=r"pipeline\.yaml: invalid YAML at line 2$"):
        load_pipeline(path)


def test_configs_are_frozen(write_config):
    cfg = load_pipeline(write_config()).config
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.collect.workers = 3  # type: ignore[misc]


def test_resolved_yaml_round_trips(write_config):
    import yaml

    from mindseye.config.params import from_mapping
    from mindseye.config.pipeline import PipelineConfig

    loaded = load_pipeline(write_config(), overrides=["seed=7"])
    again = from_mapping(PipelineConfig, yaml.safe_load(loaded.to_yaml()))
    assert again == loaded.config


def test_data_dir_is_beside_a_symlinked_config_not_its_target(tmp_path):
    # The repository root's pipeline.yaml is a symlink into the package: `mindseye run` there must
    # write ./data, not mindseye/config/data.
    target = tmp_path / "package" / "pipeline.yaml"
    target.parent.mkdir()
    target.write_text("data_dir: data\n")
    link = tmp_path / "work" / "pipeline.yaml"
    link.parent.mkdir()
    link.symlink_to(target)
    loaded = load_pipeline(link)
    assert loaded.data_dir == (tmp_path / "work" / "data").resolve()
    assert load_pipeline(target).data_dir == (tmp_path / "package" / "data").resolve()


@pytest.mark.parametrize("value", ["[]", "{}", "3", "[quick]"])
def test_a_default_profile_that_is_not_a_name_is_one_config_error(tmp_path, value):
    path = tmp_path / "pipeline.yaml"
    path.write_text(f"default_profile: {value}\nprofiles:\n  quick: {{}}\n")
    with pytest.raises(ConfigError, match="default_profile: expected a profile's name, got"):
        load_pipeline(path)
