"""What identifies a sweep's spec across its sessions: the hash of the spec as written, the first difference
between two specs, and the files a spec names with their SHA-256 (``afcjax.sweep.run`` checks them on
``--resume``, ``afcjax.sweep.store`` on ``--verify``)."""
from __future__ import annotations

import hashlib
import json
from typing import TYPE_CHECKING, Any

from afcjax.sweep import registry

if TYPE_CHECKING:
    from afcjax.sweep.spec import Spec


def spec_hash(data: dict, ordered: bool = True) -> str:
    """SHA-256 of the spec's content as written: compact JSON in the spec's own key order (independent of
    formatting and comments). Key order is meaning (a product group's first key varies slowest: its walk
    order), so it counts. ``ordered=False``: the sorted-key hash of manifests of format 1, which missed that."""
    text = json.dumps(data, sort_keys=not ordered, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def spec_difference(old: Any, new: Any, where: str = "") -> str | None:
    """The first difference between two parsed specs (``old``: a manifest's, ``new``: the spec file's), as a
    phrase naming the key; None when they are the same, key order included. Values differ when their types
    do (TOML tells ``1`` from ``1.0`` and ``true``)."""
    if isinstance(old, dict) and isinstance(new, dict):
        if set(old) != set(new):
            key = next(k for k in [*new, *old] if (k in old) != (k in new))
            return f"{_key_path(where, key)}: only in {'SPEC' if key in new else 'the manifest'}"
        if list(old) != list(new):
            return (f"{where or 'the sections'}: keys in another order ({', '.join(map(repr, new))} in SPEC, "
                    f"{', '.join(map(repr, old))} in the manifest; in a product group the first key varies slowest, "
                    "so the order is the walk order)")
        found = (spec_difference(old[k], new[k], _key_path(where, k)) for k in new)
    elif isinstance(old, list) and isinstance(new, list):
        if len(old) != len(new):
            return f"{where}: {len(new)} value(s) in SPEC, {len(old)} in the manifest"
        found = (spec_difference(a, b, f"{where}[{i}]") for i, (a, b) in enumerate(zip(old, new)))
    else:
        return None if type(old) is type(new) and old == new else f"{where}: {new!r} in SPEC, {old!r} in the manifest"
    return next((f for f in found if f is not None), None)


def _key_path(where: str, key: str) -> str:
    """``where`` and a key below it, as a spec message names it: ``sweep.max_time``, ``axes[1]['terrain.stiffness']``."""
    if "." in key or not key.isidentifier():
        return f"{where}[{key!r}]" if where else repr(key)
    return f"{where}.{key}" if where else key


def named_files(spec: Spec) -> dict[str, str]:
    """The files the spec's walks read: {the path as the spec gives it: the path it resolves to}. These are the
    file arguments (``registry.PATH_ARGS``) of the builders in use, from the ``terrain.args.NAME`` axis when
    there is one, else from ``[terrain] args``; relative ones resolve against ``spec.folder``."""
    axes = {a.path: a.values for a in spec.axes}
    builders = [spec.terrain["builder"], *axes.get("terrain.builder", ())]
    found: dict[str, str] = {}
    for builder in dict.fromkeys(b for b in builders if isinstance(b, str)):
        for name in registry.PATH_ARGS.get(builder, ()):
            values = axes.get(f"terrain.args.{name}", (spec.terrain["args"].get(name),))
            for value in values:
                if isinstance(value, str):
                    found[value] = registry.resolve_paths(builder, {name: value}, spec.folder)[name]
    return found


def file_digests(spec: Spec) -> dict[str, dict[str, str | None]]:
    """``named_files`` with each file's SHA-256 (hex; None when it cannot be read): {as given: {"path", "sha256"}}."""
    return {given: {"path": path, "sha256": file_sha256(path)} for given, path in named_files(spec).items()}


def file_sha256(path: str) -> str | None:
    """SHA-256 (hex) of the file at ``path``; None when it cannot be read."""
    try:
        with open(path, "rb") as f:
            return hashlib.file_digest(f, "sha256").hexdigest()
    except OSError:
        return None
