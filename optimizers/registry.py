"""The registry: names of search methods and the factories that make them.

One record per name, as Gymnasium's ``EnvSpec``: an :class:`OptimizerSpec` (name, factory,
description, origin) for each name registered in this process, and a :class:`FamilySpec` for
each family of names ``"<prefix>:<member>"`` (``"ng:<name>"`` is any nevergrad optimizer).
Installed packages declare more optimizers under the entry-point group :data:`ENTRY_POINT_GROUP`;
:func:`spec` reads them as :class:`OptimizerSpec` records too, without importing them.

A name is looked up in one order everywhere (:func:`make`, :func:`describe`, :func:`origin`,
:func:`is_known`): the names registered here, then the families, then the entry-point plugins.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from importlib import metadata
from typing import Any

from optimizers.protocol import Optimizer

#: the entry-point group under which installed packages declare optimizers
ENTRY_POINT_GROUP = "hand_fit_env.optimizers"

#: ``factory(**params) -> Optimizer``
OptimizerFactory = Callable[..., Optimizer]


class LazyFactory:
    """``factory(**params)`` that imports ``target`` (``"module:object"``) on its first call and calls it with
    ``args`` and ``fixed`` keyword arguments first, then ``params``: a ``functools.partial`` whose target is
    imported late. ``func``, ``args`` and ``keywords`` read as a partial's do (the registry's :func:`describe`
    reads ``func``)."""

    def __init__(self, target: str, *args: Any, **fixed: Any) -> None:
        self.target, self.args, self.keywords = target, args, fixed

    @property
    def func(self) -> Any:
        """The imported object ``target`` names."""
        module, _, name = self.target.partition(":")
        return getattr(importlib.import_module(module), name)

    def __call__(self, *args: Any, **params: Any) -> Optimizer:
        return self.func(*self.args, *args, **{**self.keywords, **params})

    def resolved(self) -> OptimizerFactory:
        """The imported target itself where no arguments are fixed, else a ``functools.partial`` of it."""
        return partial(self.func, *self.args, **self.keywords) if self.args or self.keywords else self.func

    def __repr__(self) -> str:
        fixed = "".join(f", {k}={v!r}" for k, v in self.keywords.items())
        return f"LazyFactory({self.target!r}{''.join(f', {a!r}' for a in self.args)}{fixed})"



@dataclass(frozen=True)
class OptimizerSpec:
    """Everything the registry knows about one name.

    Attributes:
        name: what :func:`make` is called with (``"psopf"``, ``"ng:NGOpt"``, a plugin's name).
        factory: ``factory(**params) -> Optimizer``, a :class:`LazyFactory` (the built-in names), or for an
            entry-point plugin the not yet imported ``"module:object"`` it names (:meth:`load` imports both).
        description: one line for :func:`describe`; ``None``: the first docstring line of what the
            factory makes.
        origin: where the name comes from: ``"registered"``, ``"family <prefix>"`` or
            ``"plugin <distribution> (<module:object>)"``.
    """

    name: str
    factory: OptimizerFactory | str
    description: str | None = None
    origin: str = "registered"

    def load(self) -> OptimizerFactory:
        """The factory, imported first where it is an entry point's ``"module:object"``.

        Raises:
            PluginLoadError: the entry point cannot be imported (any error its module raises, named).
        """
        if isinstance(self.factory, str):
            try:
                return metadata.EntryPoint(name=self.name, value=self.factory, group=ENTRY_POINT_GROUP).load()
            except Exception as exc:  # a plugin's import may raise anything: say whose and what
                raise PluginLoadError(f"optimizer {self.name!r} from {self.origin} could not be loaded: "
                                      f"{type(exc).__name__}: {exc}; reinstall or fix that package, or remove "
                                      "it to hide the name") from exc
        if isinstance(self.factory, LazyFactory):
            return self.factory.resolved()
        return self.factory


class PluginLoadError(ImportError):
    """An entry-point optimizer whose module or object cannot be imported."""


@dataclass(frozen=True)
class FamilySpec:
    """A family of names ``"<prefix>:<member>"``, made by ``factory(member, **params) -> Optimizer``.

    The factory decides which members exist (it raises ``ValueError`` for others).
    """

    prefix: str
    factory: Callable[..., Optimizer]
    description: str

    def member(self, member: str) -> OptimizerSpec:
        """The record of ``"<prefix>:<member>"`` (whether the member exists is the factory's to say)."""
        return OptimizerSpec(f"{self.prefix}:{member}", partial(self.factory, member), self.description,
                             f"family {self.prefix}")


#: name -> its record, for the names registered in this process
_REGISTRY: dict[str, OptimizerSpec] = {}
#: prefix -> its family
_FAMILIES: dict[str, FamilySpec] = {}


def register(name: str, factory: OptimizerFactory, *, overwrite: bool = False, description: str | None = None) -> None:
    """Register ``factory(**params) -> Optimizer`` under ``name`` in this process.

    The registry lives in this process only: another process (a ``hand-fit`` command, a
    bench worker) sees an optimizer that a package declares under the entry-point group
    :data:`ENTRY_POINT_GROUP` instead. ``description``: one line for :func:`describe`
    (default: the first line of the factory's docstring).
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"optimizer name must be a non-empty string, got {name!r}")
    if not callable(factory):
        raise TypeError(f"factory for {name!r} must be callable, got {factory!r}")
    if name in _REGISTRY and not overwrite:
        raise ValueError(f"an optimizer named {name!r} is already registered; pass overwrite=True to replace it")
    _REGISTRY[name] = OptimizerSpec(name, factory, None if description is None else str(description))


def unregister(name: str) -> None:
    """Remove ``name`` from this process's registry (``KeyError`` if it is not registered here)."""
    if name not in _REGISTRY:
        raise KeyError(f"no optimizer named {name!r} is registered in this process")
    del _REGISTRY[name]


def register_family(prefix: str, factory: Callable[..., Optimizer], description: str, *,
                    overwrite: bool = False) -> None:
    """Register ``factory(member, **params) -> Optimizer`` for every name ``"<prefix>:<member>"``.

    A family wraps a library's own registry (``"ng:<name>"`` is any nevergrad optimizer);
    the factory decides which members exist and raises ``ValueError`` for others.
    """
    if not isinstance(prefix, str) or not prefix or ":" in prefix:
        raise ValueError(f"family prefix must be a non-empty string without ':', got {prefix!r}")
    if not callable(factory):
        raise TypeError(f"factory for family {prefix!r} must be callable, got {factory!r}")
    if prefix in _FAMILIES and not overwrite:
        raise ValueError(f"an optimizer family {prefix!r} is already registered; pass overwrite=True to replace it")
    _FAMILIES[prefix] = FamilySpec(prefix, factory, description)


def families() -> dict[str, str]:
    """Registered families: prefix -> description (names are ``"<prefix>:<member>"``), sorted by prefix."""
    return {prefix: family.description for prefix, family in sorted(_FAMILIES.items())}


def _plugins() -> dict[str, OptimizerSpec]:
    """The entry-point plugins' records, by name (nothing is imported)."""
    specs = {}
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        dist = getattr(ep, "dist", None)
        specs[ep.name] = OptimizerSpec(ep.name, ep.value, None, f"plugin {dist.name if dist else '?'} ({ep.value})")
    return specs


def _find(name: object) -> OptimizerSpec | None:
    """The record of ``name`` (registered, then family member, then plugin), or ``None``."""
    if name in _REGISTRY:
        return _REGISTRY[name]
    if not isinstance(name, str):
        return None
    prefix, colon, member = name.partition(":")
    if colon and member and prefix in _FAMILIES:
        return _FAMILIES[prefix].member(member)
    return _plugins().get(name)


def spec(name: str) -> OptimizerSpec:
    """The record of ``name``; ``ValueError`` naming what is available where there is none."""
    found = _find(name)
    if found is not None:
        return found
    prefix, colon, member = name.partition(":") if isinstance(name, str) else ("", "", "")
    if colon and not member and prefix in _FAMILIES:
        raise ValueError(f"optimizer {name!r} names no member of the {prefix!r} family; use {prefix}:<name>")
    names = available() + [f"{p}:<name>" for p in families()]
    raise ValueError(f"unknown optimizer {name!r}; available: {', '.join(names)}")


def is_known(name: str) -> bool:
    """True if :func:`make` knows ``name``: registered, a plugin, or ``"<prefix>:<member>"`` of a
    family (whether the member exists is the family's to say when it is made)."""
    return _find(name) is not None


def available() -> list[str]:
    """Registered names and entry-point plugin names, sorted (families: see :func:`families`)."""
    return sorted(set(_REGISTRY) | set(_plugins()))


def origin(name: str) -> str:
    """Where ``name`` comes from: ``"registered"``, ``"plugin <distribution> (<module:object>)"``, or
    ``"family <prefix>"``; ``ValueError`` for an unknown name."""
    return spec(name).origin


def describe(name: str) -> str:
    """One line on ``name``: its registered description, else the first docstring line of its factory's
    class (a plain factory function is called once without parameters to see what it makes); a
    family member gets the family's description."""
    record = spec(name)
    if record.description is not None:
        return record.description
    factory = record.load()
    target = getattr(factory, "func", factory)  # functools.partial
    if not isinstance(target, type):
        try:
            target = type(factory())
        except Exception:  # noqa: BLE001  (the function's own docstring is the fallback)
            pass
    doc = (getattr(target, "__doc__", None) or "").strip().splitlines()
    label = getattr(target, "__name__", type(target).__name__)
    return f"{label}: {doc[0].strip() if doc else ''}".replace("``", "")


def make(name: str, **params: Any) -> Optimizer:
    """A new optimizer ``name`` built with ``params``; its ``name`` attribute is set to ``name``."""
    optimizer = spec(name).load()(**params)
    if not isinstance(optimizer, Optimizer):
        raise TypeError(f"factory for {name!r} returned {type(optimizer).__name__}, not an optimizers.Optimizer")
    optimizer.name = name
    return optimizer


__all__ = [
    "ENTRY_POINT_GROUP",
    "FamilySpec",
    "LazyFactory",
    "OptimizerFactory",
    "OptimizerSpec",
    "available",
    "describe",
    "families",
    "is_known",
    "make",
    "origin",
    "register",
    "register_family",
    "spec",
    "unregister",
]
