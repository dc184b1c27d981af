"""JAX's persistent compilation cache for jaxhand's kernels, so that only the first run of a
configuration on a machine pays for compiling the step, the refinement and the detector.

The cache folder is ``JAXHAND_CACHE_DIR`` if set (``off`` disables it), else
``$XDG_CACHE_HOME/jaxhand/xla`` (``~/.cache/jaxhand/xla``). Entries are keyed by the program,
the JAX version and the machine, so a stale entry is never used; the folder can be deleted at
any time. Only compilations of at least ``min_compile_s`` are stored (the big kernels, not the
many small ones). Tracing is not cached, so a warm start still takes some seconds.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["cache_dir", "current", "enable"]

OFF = ("off", "0", "no", "none", "")


def cache_dir() -> Path | None:
    """The cache folder this environment asks for (module doc), or None when it is off."""
    env = os.environ.get("JAXHAND_CACHE_DIR")
    if env is not None:
        return None if env.strip().lower() in OFF else Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "jaxhand" / "xla"


_current: Path | None = None


def current() -> Path | None:
    """The folder :func:`enable` turned on in this process, or None (the cache is off)."""
    return _current


def enable(path: str | os.PathLike | None = None, *, min_compile_s: float = 1.0) -> Path | None:
    """Use the persistent cache in ``path`` (default :func:`cache_dir`) for this process and
    return it; None when off or the folder cannot be made. Call it before the first jit
    compilation (the command line does, first thing)."""
    import jax

    folder = cache_dir() if path is None else Path(path)
    if folder is None:
        return None
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float(min_compile_s))
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    global _current
    _current = folder
    return folder
