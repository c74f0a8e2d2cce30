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
