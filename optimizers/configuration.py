"""What decides an optimizer's behaviour, as data, and the spelling of a method with its own arguments.

:func:`configuration` reads an optimizer's class and the arguments its constructor was called with (bound to
the constructor's signature, defaults filled in, wrapped optimizers as their own configuration), so a method
needs no hand-written ``params()`` for its results to be told apart: ``Optimizer`` records the call when an
instance is made. :func:`canonical_json` writes such a record one way only (sorted keys, no spaces), for
digests.

A method spec names a method and, optionally, its own keyword arguments: ``"psopf-map"``,
``"psopf-map(prior_weight=0)"``, ``"cma(popsize=20,sigma0=[1,2])"`` (values are JSON, kept as strings
where they are not). :func:`split_methods` splits a comma-separated list of specs (commas inside brackets
belong to the spec), :func:`parse_method_spec` reads one, :func:`method_label` writes one canonically.
"""

from __future__ import annotations

import inspect
import json
import math
import re
from typing import Any

_SPEC = re.compile(r"^\s*([^()\s]+)\s*(?:\((.*)\))?\s*$", re.DOTALL)


def configuration(optimizer: Any) -> dict[str, Any]:
    """``{"class": "<module>.<qualname>", "arguments": {...}}``: ``optimizer``'s class and the arguments its
    constructor was called with, bound to its signature with the defaults filled in, JSON values
    (:func:`json_value`). ``arguments`` is ``None`` where the call was not recorded (an instance made
    without calling its class)."""
    cls = type(optimizer)
    record: dict[str, Any] = {"class": f"{cls.__module__}.{cls.__qualname__}", "arguments": None}
    call = vars(optimizer).get("_constructor_call") if hasattr(optimizer, "__dict__") else None
    if call is None:
        return record
    args, kwargs = call
    signature = inspect.signature(cls.__init__)
    try:
        bound = signature.bind(optimizer, *args, **kwargs)
    except TypeError:  # a constructor that rebinds its own signature: the call as made
        record["arguments"] = json_value({"args": list(args), "kwargs": kwargs})
        return record
    bound.apply_defaults()
    arguments: dict[str, Any] = {}
    for index, (name, value) in enumerate(bound.arguments.items()):
        if index == 0:  # self
            continue
        kind = signature.parameters[name].kind
        if kind is inspect.Parameter.VAR_KEYWORD:
            arguments.update(value)
        else:
            arguments[name] = list(value) if kind is inspect.Parameter.VAR_POSITIONAL else value
    record["arguments"] = json_value(arguments)
    return record


def json_value(value: Any) -> Any:
    """``value`` as JSON data, one way only: numbers, strings, booleans and ``None`` as they are (a float that
    is not finite as the string ``"nan"``, ``"inf"``, ``"-inf"``), sequences as lists, mappings with string
    keys, numpy arrays and scalars by ``tolist()``, an optimizer by its :func:`configuration`, a class or
    function by its qualified name, anything else by its ``repr`` (``{"repr": ...}``)."""
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else str(value)
    if isinstance(value, dict):
        return {str(k): json_value(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_value(v) for v in value]
    if hasattr(value, "tolist") and hasattr(value, "dtype"):  # numpy, without importing it
        return json_value(value.tolist())
    if hasattr(value, "ask") and hasattr(value, "tell") and hasattr(value, "__dict__"):  # a wrapped optimizer
        return configuration(value)
    if inspect.isclass(value) or inspect.isfunction(value) or inspect.isbuiltin(value):
        return f"{value.__module__}.{value.__qualname__}"
    return {"repr": repr(value)}


def canonical_json(value: Any) -> str:
    """``value`` (JSON data) written one way: sorted keys, no spaces, ASCII."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)


def split_top_level(text: str) -> list[str]:
    """``text`` split at the commas outside brackets and double-quoted strings, each part as it is (empty ones
    kept): ``'a=1,b=[1,2],c="x,y"'`` -> ``["a=1", "b=[1,2]", 'c="x,y"']``.

    Raises:
        ValueError: a closing bracket that opens nothing (unbalanced), or a bracket or string not closed.
    """
    parts, depth, quoted, start = [], 0, False, 0
    for index, char in enumerate(text):
        if quoted:
            quoted = char != '"' or text[index - 1] == "\\"
        elif char == '"':
            quoted = True
        elif char in "([{":
            depth += 1
        elif char in ")]}":
            depth -= 1
            if depth < 0:
                raise ValueError(f"{text!r}: a closing {char!r} at position {index} opens nothing (unbalanced)")
        elif char == "," and depth == 0:
            parts.append(text[start:index])
            start = index + 1
    if depth or quoted:
        what = "string" if quoted else "bracket"
        raise ValueError(f"{text!r}: a {what} is not closed (unclosed {what})")
    return [*parts, text[start:]]


def split_methods(text: str) -> list[str]:
    """``"a,b(x=1,y=[2,3]),c"`` -> ``["a", "b(x=1,y=[2,3])", "c"]``: commas inside brackets and strings stay
    with their spec (:func:`split_top_level`); empty entries are dropped.

    Raises:
        ValueError: the brackets or quotes do not match.
    """
    return [spec.strip() for spec in split_top_level(text) if spec.strip()]


def parse_method_spec(spec: str) -> tuple[str, dict[str, Any]]:
    """``"psopf-map(prior_weight=0)"`` -> ``("psopf-map", {"prior_weight": 0})``; ``"pso"`` -> ``("pso", {})``.
    Values are read as JSON and kept as strings where they are not JSON.

    Raises:
        ValueError: not ``NAME`` or ``NAME(KEY=VALUE, ...)``, a key that is not an identifier, or a key twice.
    """
    match = _SPEC.match(spec) if isinstance(spec, str) else None
    if match is None:
        raise ValueError(f"method {spec!r}: expected NAME or NAME(KEY=VALUE,...) such as psopf-map(prior_weight=0)")
    name, inside = match.group(1), match.group(2)
    params: dict[str, Any] = {}
    for item in split_methods(inside or ""):
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key.isidentifier():
            raise ValueError(f"method {spec!r}: {item!r} is not KEY=VALUE with an identifier KEY")
        if key in params:
            raise ValueError(f"method {spec!r}: {key} is given twice")
        try:
            params[key] = json.loads(value)
        except json.JSONDecodeError:
            params[key] = value.strip()
    return name, params


def method_label(name: str, params: dict[str, Any]) -> str:
    """The canonical spec of ``name`` with its own ``params``: ``name`` alone without, else
    ``name(k=v,...)`` with the keys sorted and the values as compact JSON (``psopf-map(prior_weight=0)``)."""
    if not params:
        return name
    inner = ",".join(f"{k}={canonical_json(json_value(params[k]))}" for k in sorted(params))
    return f"{name}({inner})"
