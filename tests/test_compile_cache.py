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


AOT_PROGRAM = """
import functools, sys
import jax, jax.numpy as jnp
from jaxhand import aot, compile_cache
from jaxhand import hand as H
if sys.argv[1] == "on":
    compile_cache.enable()
traced = []

@functools.partial(jax.jit, static_argnames=("scale",))
def f(parts, w, scale):
    traced.append(1)
    return H.PartPoses(parts.centre * scale + w, jnp.swapaxes(parts.rotation, -1, -2))

parts = H.PartPoses(jnp.arange(48.0).reshape(16, 3), jnp.ones((16, 3, 3)) * jnp.arange(3.0))
out = aot.call("test_f", f, (parts,), {"w": jnp.float32(2.0)}, {"scale": 3.0},
               H.PartPoses(0, 0))
print(len(traced), float(out.centre.sum()), float(out.rotation[0, 0, 2]))
"""


def test_an_export_lets_a_later_process_skip_tracing(tmp_path):
    env = {"JAXHAND_CACHE_DIR": str(tmp_path / "cache"), "PATH": "/usr/bin:/bin",
           "JAX_PLATFORMS": "cpu", "HOME": str(tmp_path)}  # fmt: skip

    def run(mode):
        r = subprocess.run([sys.executable, "-c", AOT_PROGRAM, mode], env=env,
                           capture_output=True, text=True, timeout=300)  # fmt: skip
        assert r.returncode == 0, r.stderr
        return r.stdout.split()

    first, second, plain = run("on"), run("on"), run("off")
    assert first[0] == "1" and second[0] == "0" and plain[0] == "1"  # the second never traced
    assert first[1:] == second[1:] == plain[1:]  # the same values through an export
    assert float(first[1]) == 3 * sum(range(48)) + 2 * 48 and float(first[2]) == 0.0
    assert len(list((tmp_path / "cache" / "export").glob("*.bin"))) == 1
