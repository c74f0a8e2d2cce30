"""Which learn settings make a model another configuration's (mindseye.learn.models.same_training)."""

from __future__ import annotations

from dataclasses import replace

from mindseye.config.learn import LearnConfig
from mindseye.config.params import to_mapping
from mindseye.learn.models import same_training


def test_a_run_s_datasets_and_workers_do_not_change_the_model_and_every_other_setting_does():
    cfg = LearnConfig()
    card = to_mapping(cfg)
    assert same_training(card, replace(cfg, workers=1, datasets=("fetch_sort",)))
    assert not same_training(card, replace(cfg, q=replace(cfg.q, gamma=0.5)))
    assert not same_training(card, replace(cfg, variants=("ours",)))
    assert not same_training(card, replace(cfg, map_width=16))
    assert not same_training(None, cfg)


def test_a_key_added_after_the_model_was_learned_counts_at_what_the_code_did_before_it():
    cfg = LearnConfig()
    card = to_mapping(cfg)
    del card["imagery"]["spread"]  # a model learned before the setting existed
    assert same_training(card, cfg)
    assert not same_training(card, replace(cfg, imagery=replace(cfg.imagery, spread="tilt")))
    older = to_mapping(cfg)
    del older["planning"]["successor"]  # a key whose default changed after it was added: not filled in
    assert not same_training(older, cfg)
    newer = to_mapping(cfg)
    newer["imagery"]["from_a_later_version"] = 1  # a setting this version does not know
    assert not same_training(newer, cfg)
    for malformed in ([], "config", {"imagery": None}, {}):
        assert not same_training(malformed, cfg)  # type: ignore[arg-type]
