"""The public API at the package's top: every name resolves to the object it names, lazily."""

from __future__ import annotations

from support import assert_loads_no_simulator

import mindseye


def test_every_public_name_is_the_object_of_its_module():
    from mindseye.collect.stage import collect
    from mindseye.config.pipeline import LoadedConfig, load_pipeline
    from mindseye.dataset.reader import Dataset
    from mindseye.errors import FormatVersionError
    from mindseye.evaluate.stage import evaluate
    from mindseye.learn.stage import learn

    assert (mindseye.run_collect, mindseye.run_learn, mindseye.run_evaluate) == (collect, learn, evaluate)
    assert (mindseye.load_pipeline, mindseye.LoadedConfig, mindseye.Dataset) == (load_pipeline, LoadedConfig, Dataset)
    assert mindseye.FormatVersionError is FormatVersionError
    for name in mindseye.__all__:
        assert getattr(mindseye, name) is not None and name in dir(mindseye)
        assert name in (mindseye.__doc__ or "") or name in ("SUPPORTED_PLATFORM", "__version__"), name


def test_importing_the_package_and_its_light_api_loads_no_simulator():
    assert_loads_no_simulator(
        "import mindseye\nmindseye.load_pipeline, mindseye.Dataset, mindseye.ConfigError, mindseye.run_learn"
    )


def test_an_unknown_name_is_an_attribute_error():
    import pytest

    with pytest.raises(AttributeError, match="has no attribute 'nothing'"):
        _ = mindseye.nothing
