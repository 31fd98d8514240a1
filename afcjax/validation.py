"""Boundary checks: reject bad parameters with a message naming field and range.

Checks run on concrete values only (NumPy-convertible). Inside ``jit`` the
values are tracers and the checks are skipped: validation belongs at the
boundary, where user input is converted, never in the traced hot path.
"""
from __future__ import annotations

import dataclasses
import math
import os
from typing import Any

import jax
import numpy as np


class ParameterError(ValueError):
    """A parameter is outside its valid range (the message names field and range)."""


def is_concrete(value: Any) -> bool:
    """True when ``value`` holds data (not a tracer inside jit/vmap/grad)."""
    return not isinstance(value, jax.core.Tracer)


def check_range(
    name: str,
    value: Any,
    lo: Any = -math.inf,
    hi: Any = math.inf,
    *,
    unit: str = "",
    lo_open: bool = False,
    hi_open: bool = False,
    lo_name: str | None = None,
    hi_name: str | None = None,
) -> None:
    """Raise ``ParameterError`` unless every element of ``value`` lies in the range.

    ``lo`` / ``hi`` may be other fields (``lo_name`` / ``hi_name`` name them): they are compared element
    by element with ``value`` after broadcasting, so in a batch each walk's value is checked against that
    walk's bound. Non-finite values (NaN, +-inf) are always rejected. Tracers are not checked.
    """
    if not (is_concrete(value) and is_concrete(lo) and is_concrete(hi)):
        return
    arr = np.asarray(value, dtype=np.float64)
    lo_a, hi_a = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    too_low = arr <= lo_a if lo_open else arr < lo_a
    too_high = arr >= hi_a if hi_open else arr > hi_a
    finite = np.isfinite(arr)
    # the common case first, with no message built: planning a sweep checks every field of every walk
    if finite.all() and not (too_low | too_high).any():
        return
    lo_s = "(" if lo_open else "["
    hi_s = ")" if hi_open else "]"
    rng = f"{lo_s}{_bound(lo_a, lo_name)}, {_bound(hi_a, hi_name)}{hi_s}" + (f" {unit}" if unit else "")
    if not finite.all():
        raise ParameterError(f"{name} must be finite and in {rng}; got {_show(arr)}")
    bad = np.broadcast_to(too_low | too_high, np.broadcast_shapes(arr.shape, lo_a.shape, hi_a.shape))
    raise ParameterError(f"{name} must be in {rng}; got {_show(np.broadcast_to(arr, bad.shape), bad)}")


def _bound(bound: np.ndarray, field: str | None) -> str:
    """A range end for a message: its value, the field it comes from, or both."""
    if bound.size == 1:
        value = f"{float(bound.ravel()[0]):g}"
        return f"{field} = {value}" if field else value
    return field or "the per-element bound"


def check_leaf_shapes(group: str, params: Any, shape: tuple[int, ...] | None = None, meaning: str = "",
                      skip: tuple[str, ...] = ()) -> None:
    """Raise ``ParameterError`` unless every leaf field of the dataclass ``params`` (but ``skip``) has one shape,
    one number per walk: () for one walk, the batch's shape for a batch. ``shape``: the one required
    (``meaning`` says where it comes from); None: the shape most of the fields have."""
    shapes = {f.name: np.shape(getattr(params, f.name)) for f in dataclasses.fields(params)
              if not f.metadata.get("static") and f.name not in skip}
    if shape is None:
        counts = [list(shapes.values()).count(s) for s in shapes.values()]
        shape = list(shapes.values())[counts.index(max(counts))]
        meaning = f"as the other {group} fields"
    for name, got in shapes.items():
        if got != shape:
            raise ParameterError(f"{group}.{name} must be one number per walk, shape {shape} ({meaning}: () for one "
                                 f"walk, the batch's shape for a batch); got shape {got}")


def check_choice(name: str, value: Any, choices: tuple[str, ...]) -> None:
    """Raise ``ParameterError`` unless ``value`` is one of ``choices``."""
    if value not in choices:
        raise ParameterError(f"{name} must be one of {', '.join(map(repr, choices))}; got {value!r}")


def _show(arr: np.ndarray, bad: np.ndarray | None = None) -> str:
    """The value, or for arrays the first offending elements with their indices."""
    if arr.size == 1:
        return f"{float(arr.ravel()[0]):g}"
    mask = ~np.isfinite(arr) if bad is None else bad
    idx = np.argwhere(mask)[:3]
    shown = ", ".join(f"[{','.join(map(str, i))}]={float(arr[tuple(i)]):g}" for i in idx)
    return f"{shown} (array of shape {arr.shape})"


def check_writable(option: str, path: str, *, folder: bool = False) -> None:
    """Raise ``ParameterError`` unless ``path`` can be written: a file's folder must exist and be writable; a
    folder (``folder=True``) may be created, so its nearest existing ancestor must be a writable folder.
    Checked before any work and before anything is created, so a walk or a sweep never ends in a write error:
    an empty name and names longer than the filesystem takes (a part over NAME_MAX bytes, the whole over
    PATH_MAX) are refused too."""
    kind = "folder" if folder else "file"
    if not path.strip():
        raise ParameterError(f"{option} must name a {kind}; got an empty name")
    target = os.path.abspath(path)
    existing = target
    while not os.path.exists(existing):
        existing = os.path.dirname(existing)
    _check_name_lengths(option, kind, path, target, existing)
    if folder:
        if os.path.exists(target) and not os.path.isdir(target):
            raise ParameterError(f"{option} {path!r} exists and is not a folder")
        target = existing
        if not os.path.isdir(target):
            raise ParameterError(f"{option} {path!r}: {target!r} is not a folder")
    else:
        if os.path.isdir(target):
            raise ParameterError(f"{option} {path!r} is a folder, not a file")
        target = os.path.dirname(target)
        if not os.path.isdir(target):
            raise ParameterError(f"{option} {path!r}: the folder {target!r} does not exist")
    if not os.access(target, os.W_OK):
        raise ParameterError(f"{option} {path!r}: the folder {target!r} is not writable")


def _check_name_lengths(option: str, kind: str, path: str, target: str, existing: str) -> None:
    """``ParameterError`` when ``target`` (absolute) is longer than the filesystem of its nearest ``existing``
    ancestor takes: the whole over PATH_MAX bytes, or a part to be created over NAME_MAX bytes."""
    try:
        name_max, path_max = os.pathconf(existing, "PC_NAME_MAX"), os.pathconf(existing, "PC_PATH_MAX")
    except (OSError, ValueError):  # a filesystem that does not say: the write itself will tell
        return
    shown = repr(path) if len(path) <= 60 else repr(path[:57]) + "..."
    size = len(os.fsencode(target))
    if size >= path_max:
        raise ParameterError(f"{option} {shown}: cannot create the {kind}: its absolute path is {size} bytes long; "
                             f"the filesystem takes paths shorter than {path_max} bytes")
    for part in os.path.relpath(target, existing).split(os.sep):
        if len(os.fsencode(part)) > name_max:
            raise ParameterError(f"{option} {shown}: cannot create the {kind}: a name in it is "
                                 f"{len(os.fsencode(part))} bytes long; the filesystem takes names of at most "
                                 f"{name_max} bytes")
