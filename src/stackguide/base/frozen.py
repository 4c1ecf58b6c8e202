"""Frozen dataclasses as Hydra structured configs, each defined once.

The domain specs (``World``, ``FollowerCost``, ``LeaderSpec``, ...) are frozen dataclasses: they
are hashed, cached and shared. Hydra, by design, refuses to compose or override a frozen
structured config (OmegaConf marks its node read-only), so a stage's schema is not the spec
itself but its *view*: ``hydra_view(cls)`` is a mutable dataclass generated from ``cls``, with
the same field names, types and defaults, every frozen dataclass inside it (at any depth, in
tuples, lists, dicts and optionals) replaced by its own view. Nothing is written twice: a field
added to a spec is in its view. ``from_view`` turns a composed view (``OmegaConf.to_object``)
back into the real objects, and each spec's ``__post_init__`` calls ``freeze`` to turn the lists
OmegaConf passes back into tuples.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any

_VIEWS: dict[type, type] = {}  # class -> its view (itself when nothing in it is frozen)
_REAL: dict[type, type] = {}  # generated view -> the class it views


def freeze(obj: Any) -> None:
    """Replace each list-valued field of the frozen dataclass ``obj`` by a tuple (in place)."""
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if isinstance(value, list):
            object.__setattr__(obj, f.name, tuple(value))


def hydra_view(cls: type) -> type:
    """The mutable dataclass Hydra composes into for the dataclass ``cls`` (see the module
    docstring); ``cls`` itself when neither it nor any field type holds a frozen dataclass."""
    if cls in _VIEWS:
        return _VIEWS[cls]
    hints = typing.get_type_hints(cls)
    specs, changed = [], cls.__dataclass_params__.frozen
    for f in dataclasses.fields(cls):
        kind = _view_type(hints[f.name])
        changed |= kind != hints[f.name]
        specs.append((f.name, kind, f))
    if not changed:
        _VIEWS[cls] = cls
        return cls
    fields = [(name, kind, _view_field(f)) for name, kind, f in specs]
    view = dataclasses.make_dataclass(cls.__name__, fields)
    view.__module__, view.__qualname__ = cls.__module__, f"hydra_view({cls.__qualname__})"
    view.__doc__ = f"Hydra's mutable view of {cls.__qualname__} (stackguide.base.frozen)."
    _VIEWS[cls], _REAL[view] = view, cls
    return view


def _view_field(f: dataclasses.Field) -> dataclasses.Field:
    """The view's field for ``f``: same default, a frozen default made into its view."""
    if f.default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=lambda make=f.default_factory: to_view(make()))
    if f.default is not dataclasses.MISSING and _holds_frozen(f.default):
        return dataclasses.field(default_factory=lambda d=f.default: to_view(d))
    return dataclasses.field(default=f.default)


def _view_type(kind: Any) -> Any:
    if dataclasses.is_dataclass(kind) and isinstance(kind, type):
        return hydra_view(kind)
    args = typing.get_args(kind)
    if not args:
        return kind
    mapped = tuple(a if a is Ellipsis else _view_type(a) for a in args)
    if mapped == args:
        return kind
    origin = typing.get_origin(kind)
    if origin in (typing.Union, types.UnionType):
        return typing.Union[mapped]  # noqa: UP007 (OmegaConf reads typing.Union)
    return origin[mapped]


def _holds_frozen(value: Any) -> bool:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return True
    return isinstance(value, list | tuple) and any(_holds_frozen(v) for v in value)


def to_view(value: Any) -> Any:
    """A spec instance (or a tuple, list or dict of them) as instances of the views."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        view = hydra_view(type(value))
        return view(**{f.name: to_view(getattr(value, f.name))
                       for f in dataclasses.fields(value)})
    if isinstance(value, list | tuple):
        return [to_view(v) for v in value] if _holds_frozen(value) else value
    if isinstance(value, dict):
        return {k: to_view(v) for k, v in value.items()}
    return value


def from_view(value: Any) -> Any:
    """``OmegaConf.to_object`` of a composed view -> the real objects (each view instance
    rebuilt as the class it views, at any depth); anything else is returned as it is."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        cls = _REAL.get(type(value))
        if cls is None:
            return value
        return cls(**{f.name: from_view(getattr(value, f.name))
                      for f in dataclasses.fields(value)})
    if isinstance(value, list | tuple):
        return type(value)(from_view(v) for v in value)
    if isinstance(value, dict):
        return {k: from_view(v) for k, v in value.items()}
    return value


def compose(cls: type, *layers: Any) -> Any:
    """An instance of the dataclass ``cls`` from config layers (dicts or DictConfigs, merged in
    order over its defaults), as Hydra would compose them; OmegaConf's errors pass through."""
    from omegaconf import OmegaConf

    merged = OmegaConf.merge(OmegaConf.structured(hydra_view(cls)), *layers)
    return from_view(OmegaConf.to_object(merged))
