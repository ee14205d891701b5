"""Records of typed parts read flat: ``set_parts`` builds the parts from flat fields or from
parts given whole, ``flat_fields`` gives the record each part's fields as properties
(``Scenario``: ``sc.d_safe_uav`` is ``sc.guidance.d_safe_uav``; train.py's ``TrainConfig``)."""

from __future__ import annotations

import dataclasses
import operator
from typing import Any


def set_parts(obj: Any, parts: dict[str, type], values: dict[str, Any], error: type[Exception], noun: str) -> None:
    """Build ``obj``'s typed ``parts`` from ``values``: a part given as its object or a dict of its
    fields, the others at their defaults; then every flat field of ``values`` set over them. An
    unknown name raises ``error`` naming it (``noun``: what a field is called)."""
    known = {part: {f.name for f in dataclasses.fields(cls)} for part, cls in parts.items()}
    for part, cls in parts.items():
        given = values.pop(part, None)
        if isinstance(given, dict):
            if unknown := sorted(set(given) - known[part]):
                raise error(f"unknown {noun}(s) {unknown} in part {part!r} ({cls.__name__})")
            given = cls(**given)
        elif given is not None and not isinstance(given, cls):
            raise error(f"part {part!r} must be a {cls.__name__} or a dict, got {given!r}")
        object.__setattr__(obj, part, cls() if given is None else given)
    flat = set().union(*known.values())
    if unknown := sorted(set(values) - flat):
        raise error(f"unknown {noun}(s) {unknown}; known: {sorted(flat)}, or a part {list(parts)}")
    for name, value in values.items():
        setattr(obj, name, value)


def flat_fields(cls: type, part_of: dict[str, str]) -> None:
    """Give ``cls`` (a record of typed parts) each part's fields as flat properties: ``obj.name``
    reads and sets ``obj.<part_of[name]>.name``. The getter is C's: the engine reads a scenario's
    fields flat, tens of times a step."""

    def flat(name: str, part: str) -> property:
        def put(obj: Any, value: Any) -> None:
            setattr(getattr(obj, part), name, value)

        return property(operator.attrgetter(f"{part}.{name}"), put, doc=f"``{part}.{name}``")

    for name, part in part_of.items():
        setattr(cls, name, flat(name, part))
