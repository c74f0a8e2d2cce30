"""Check every JSON message of a dataset against its channel's declared JSON Schema."""

from __future__ import annotations

import json
from collections import Counter

from mindseye.dataset.format import CHANNELS
from mindseye.dataset.reader import Dataset

__all__ = ["check_json"]


def check_json(ds: Dataset) -> tuple[Counter, list[str]]:
    """Validate every JSON message of every shard of ``ds`` against :data:`CHANNELS`.

    Returns the number of messages checked per topic and one line per message that does not
    validate (``file: topic at <log time> ns: problem``).
    """
    import jsonschema  # only needed here, not to write or read a dataset

    validators = {
        c.topic: jsonschema.validators.validator_for(c.json_schema)(c.json_schema)
        for c in CHANNELS.values()
        if c.encoding == "json"
    }
    checked: Counter = Counter()
    problems: list[str] = []
    for name in ds.files:
        f, reader = ds._reader(name)
        with f:
            for _, channel, message in reader.iter_messages():
                validator = validators.get(channel.topic)
                if validator is None:
                    continue
                checked[channel.topic] += 1
                error = jsonschema.exceptions.best_match(validator.iter_errors(json.loads(message.data)))
                if error is not None:
                    problems.append(f"{name}: {channel.topic} at {message.log_time} ns: {error.message}")
    return checked, problems
