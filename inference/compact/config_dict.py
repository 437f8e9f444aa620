"""Model configs to and from the plain dicts of config.json and model cards: unknown keys are rejected
(a typo never passes silently) and JSON lists come back as the tuples the dataclasses declare."""

from __future__ import annotations

from dataclasses import asdict, fields


def config_from_dict(cls, values: dict):
    known = {f.name for f in fields(cls)}
    unknown = set(values) - known
    if unknown:
        raise ValueError(f"unknown {cls.__name__} keys: {sorted(unknown)} (known: {sorted(known)})")
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})


def config_to_dict(config) -> dict:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(config).items()}
