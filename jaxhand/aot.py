"""Serialized exports of the frame step's two halves, so that a later process skips tracing.

The persistent compilation cache (``jaxhand.compile_cache``) saves XLA's compilation, but every
process still traces the step (runs the Python that builds the JAX program) and lowers it,
several seconds for the refinement. With the cache on, :func:`call` exports a jitted function
(``jax.export``) the first time a configuration runs on a machine, stores it under
``<cache>/export/``, and later processes load it and compile it, which the compilation cache
answers. The key holds the function's name, its static arguments, the structure, shapes and
dtypes of its inputs, the versions of jax, jaxlib, equinox, lineax and optimistix, and a hash of
jaxhand's own source, so a changed program never meets an old export. With the cache off (as in
the tests), or without ``flatbuffers`` (which serialization needs), :func:`call` is the plain
call.
"""

from __future__ import annotations

import functools
import hashlib
import os
import re
from collections.abc import Callable, Mapping
from importlib import metadata
from pathlib import Path

import jax

from jaxhand import compile_cache

__all__ = ["call"]

_LAPACK = ("geqrf", "orgqr", "ormqr", "trsm", "getrf", "potrf", "syevd", "gesdd", "gesvd")
_KNOWN_CALLS = tuple(f"lapack_{t}{k}_ffi" for t in "sd" for k in _LAPACK)
"""Custom calls of the CPU's linear algebra: their compatibility across versions does not matter
here, since an export is only ever loaded by the versions that wrote it (its key)."""

_loaded: dict[str, Callable] = {}


@functools.cache
def _serializable() -> bool:
    """Whether jax.export can serialize here (it needs the ``flatbuffers`` package)."""
    try:
        import flatbuffers  # noqa: F401
    except ImportError:
        return False
    return True


@functools.cache
def _versions() -> str:
    names = ("jax", "jaxlib", "equinox", "lineax", "optimistix")
    out = []
    for n in names:
        try:
            out.append(f"{n}={metadata.version(n)}")
        except metadata.PackageNotFoundError:
            out.append(f"{n}=-")
    return ",".join(out)


@functools.cache
def _source_hash() -> str:
    """sha256 of jaxhand's Python source, every file in a fixed order."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def _key(name: str, static: Mapping, treedef, leaves) -> str:
    avals = [(tuple(x.shape), str(x.dtype)) for x in leaves]
    text = "|".join([name, repr(sorted(static.items())), str(treedef), repr(avals),
                     _versions(), _source_hash(), jax.default_backend()])  # fmt: skip
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def _export(fn, treedef, static, leaves):
    """``jax.export`` of ``fn`` on flat inputs and outputs (its pytrees need no registration)."""
    from jax import export

    inner = getattr(fn, "__wrapped__", fn)  # a jitted fn's own code: options apply at the top

    def flat(*lv):
        args, kwargs = jax.tree_util.tree_unflatten(treedef, lv)
        return jax.tree_util.tree_leaves(inner(*args, **kwargs, **static))

    names = set(_KNOWN_CALLS)
    while True:
        checks = [export.DisabledSafetyCheck.custom_call(n) for n in sorted(names)]
        try:
            return export.export(jax.jit(flat), disabled_checks=checks)(*leaves)
        except ValueError as e:
            more = set(re.findall(r"custom_call @(\w+)", str(e))) - names
            if not more:
                raise
            names |= more


def _compiled(folder: Path, key: str, fn, treedef, static, leaves, options):
    """The compiled export for ``key``: loaded from ``folder`` or exported and stored there."""
    from jax import export

    path = folder / f"{key}.bin"
    exported = None
    if path.exists():
        try:
            exported = export.deserialize(bytearray(path.read_bytes()))
        except Exception:  # a damaged or foreign file: export again
            exported = None
    if exported is None:
        exported = _export(fn, treedef, static, leaves)
        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        tmp.write_bytes(exported.serialize())
        os.replace(tmp, path)
    return jax.jit(exported.call).lower(*leaves).compile(compiler_options=options)


def call(name: str, fn, args: tuple, kwargs: Mapping, static: Mapping, out_template,
         compiler_options=None):  # fmt: skip
    """``fn(*args, **kwargs, **static)`` through a stored export when the compilation cache is
    on (module doc), else directly. ``static``: ``fn``'s static arguments (hashable, with a
    faithful repr); ``out_template``: an instance of ``fn``'s output pytree type with any leaves,
    whose structure rebuilds the output; ``compiler_options``: XLA's, as ``fn`` is jitted with.
    """
    folder = compile_cache.current()
    if folder is None or not _serializable():
        return fn(*args, **kwargs, **static)
    leaves, treedef = jax.tree_util.tree_flatten((args, dict(kwargs)))
    key = _key(name, static, treedef, leaves)
    compiled = _loaded.get(key)
    if compiled is None:
        store = folder / "export"
        store.mkdir(parents=True, exist_ok=True)
        compiled = _compiled(store, key, fn, treedef, static, leaves, compiler_options)
        _loaded[key] = compiled
    out = compiled(*leaves)
    return jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(out_template), out)
