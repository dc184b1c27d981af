"""The persistent compilation cache (jaxhand.compile_cache): where it lives, how it is turned
off, and that a process using it writes entries a later process finds."""

import subprocess
import sys
from pathlib import Path

from jaxhand import compile_cache

PROGRAM = """
import jax, jax.numpy as jnp
from jaxhand import compile_cache
folder = compile_cache.enable(min_compile_s=0.0)
events = []
jax.monitoring.register_event_listener(lambda name, **kw: events.append(name))
f = jax.jit(lambda x: jnp.sin(x) * jnp.cos(x) + x)
f(jnp.ones(7)).block_until_ready()
print(folder)
print("hit" if "/jax/compilation_cache/cache_hits" in events else "miss")
"""


def test_the_folder_comes_from_the_environment(monkeypatch, tmp_path):
    monkeypatch.delenv("JAXHAND_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert compile_cache.cache_dir() == tmp_path / "xdg" / "jaxhand" / "xla"
    monkeypatch.setenv("JAXHAND_CACHE_DIR", str(tmp_path / "mine"))
    assert compile_cache.cache_dir() == tmp_path / "mine"
    for off in ("off", "OFF", "0", ""):
        monkeypatch.setenv("JAXHAND_CACHE_DIR", off)
        assert compile_cache.cache_dir() is None and compile_cache.enable() is None


def test_a_second_process_finds_the_first_ones_entries(tmp_path):
    env = {"JAXHAND_CACHE_DIR": str(tmp_path / "cache"), "PATH": "/usr/bin:/bin",
           "JAX_PLATFORMS": "cpu", "HOME": str(tmp_path)}  # fmt: skip
    runs = [subprocess.run([sys.executable, "-c", PROGRAM], env=env, capture_output=True,
                           text=True, timeout=300) for _ in range(2)]  # fmt: skip
    for r in runs:
        assert r.returncode == 0, r.stderr
    (folder, first), (_, second) = (r.stdout.split() for r in runs)
    assert Path(folder) == tmp_path / "cache" and any((tmp_path / "cache").iterdir())
    assert (first, second) == ("miss", "hit")  # the second process read the first's entry
