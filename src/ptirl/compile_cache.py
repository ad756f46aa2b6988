"""JAX's persistent compilation cache for ptirl's commands: a closed loop compiled by one
command is loaded, not compiled again, by the next (and by the other workers of one
command).

The cache lives in the user's cache directory (:func:`user_cache_dir`):
``$PTIRL_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/ptirl/jax``, else
``~/.cache/ptirl/jax``. The commands that compile (``ptirl run``, ``reproduce``, ``sweep``,
``warmstart``) use it unless given ``--no-cache``; delete the directory to empty it. JAX
keys each entry on the computation, the JAX and XLA versions, the device and the compile
options, so a cache changes no number: an entry that does not match is not used. JAX is
imported only when a cache is switched on, so ``ptirl --help`` stays fast.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = ["compilation_cache", "user_cache_dir"]

_SETTINGS = (
    "jax_persistent_cache_min_compile_time_secs",
    "jax_persistent_cache_min_entry_size_bytes",
)


def user_cache_dir() -> Path:
    """Where the commands keep compiled programs: ``$PTIRL_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/ptirl/jax``, else ``~/.cache/ptirl/jax`` (not created here)."""
    own = os.environ.get("PTIRL_CACHE_DIR")
    if own:
        return Path(own).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "ptirl" / "jax"


@contextlib.contextmanager
def compilation_cache(path: str | os.PathLike[str] | None = None) -> Iterator[str]:
    """JAX's persistent compilation cache in ``path`` (a new temporary directory, removed at
    the end, when ``None``) for the ``with`` block, every program cached however fast it
    compiled; the previous settings come back at the end. A cache the user has configured
    already (``JAX_COMPILATION_CACHE_DIR`` or ``jax.config``) is left alone and yielded."""
    import jax
    from jax.experimental.compilation_cache import compilation_cache as cc

    current = getattr(jax.config, "jax_compilation_cache_dir", None)
    if current:
        yield str(current)
        return
    old = {key: getattr(jax.config, key) for key in _SETTINGS}
    with contextlib.ExitStack() as stack:
        if path is None:
            path = stack.enter_context(tempfile.TemporaryDirectory(prefix="ptirl-jax-cache-"))
        else:
            Path(path).mkdir(parents=True, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", str(path))
        for key in _SETTINGS:
            jax.config.update(key, 0.0 if key.endswith("secs") else 0)
        try:
            yield str(path)
        finally:
            jax.config.update("jax_compilation_cache_dir", None)
            for key, value in old.items():
                jax.config.update(key, value)
            cc.reset_cache()
