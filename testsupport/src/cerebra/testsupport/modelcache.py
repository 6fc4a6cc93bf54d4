"""Tiny models built once and cached by content hash: the key covers the builder's source file, its name and
arguments, and the versions of the libraries that build and load it, so a change to any of them builds anew.

    policy = cached_model(tiny_act_policy, steps=3)   # tiny_act_policy(out, work, steps=3) once, then its `out`

The cache lives in $CEREBRA_TEST_CACHE (default: .test-cache/ at the repository root). Treat what it returns as
read-only: copy it before changing a file in it."""

from __future__ import annotations

import fcntl
import hashlib
import importlib.metadata
import inspect
import os
import shutil
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[4]
LIBRARIES = ("torch", "lerobot", "transformers", "safetensors")
DONE = ".complete"


def cache_root() -> Path:
    return Path(os.environ.get("CEREBRA_TEST_CACHE") or ROOT / ".test-cache")


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "-"


def model_key(builder: Callable[..., object], params: dict[str, object]) -> str:
    """The content hash of one build: builder source file, qualified name, arguments, library versions."""
    h = hashlib.sha256()
    source = inspect.getsourcefile(builder)
    h.update(Path(source).read_bytes() if source else b"")
    h.update(f"{builder.__module__}.{builder.__qualname__}".encode())
    h.update(repr(sorted(params.items())).encode())
    h.update(repr([(lib, _version(lib)) for lib in LIBRARIES]).encode())
    return h.hexdigest()[:16]


def cached_model(builder: Callable[..., object], **params: object) -> Path:
    """`builder(out, work, **params)`'s `out`, built on the first call for this key and reused afterwards.
    Built in place (a saved model may name its `work` files by absolute path), one builder at a time
    (a lock file); a build that died half-way is removed and done again."""
    key = f"{builder.__name__}-{model_key(builder, params)}"
    final = cache_root() / key
    if (final / DONE).exists():
        return final / "out"
    final.parent.mkdir(parents=True, exist_ok=True)
    with open(final.parent / f"{key}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (final / DONE).exists():
            shutil.rmtree(final, ignore_errors=True)
            (final / "work").mkdir(parents=True)
            try:
                builder(final / "out", final / "work", **params)
            except BaseException:
                shutil.rmtree(final, ignore_errors=True)
                raise
            (final / DONE).write_text(key)
    return final / "out"
