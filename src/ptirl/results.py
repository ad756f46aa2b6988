"""Results directories: written to a temporary sibling, then renamed into place.

A directory that exists is never overwritten unless ``force=True``. Nothing here does
numerics; it only stores what a run produced.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

import numpy as np


def write_results(out: Path, *, force: bool, writer: Callable[[Path], None]) -> Path:
    """Create ``out`` atomically: ``writer(tmp)`` fills a temporary sibling, then it is renamed.

    Raises ``ValueError`` if ``out`` exists and ``force`` is false, or if it cannot be written.
    """
    out = Path(out)
    if out.exists() and not force:
        raise ValueError(f"output directory {out} exists; pass --force to overwrite it")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    except OSError as exc:
        raise ValueError(f"cannot create output directory {out}: {exc.strerror}") from None
    try:
        writer(tmp)
        if out.exists():
            shutil.rmtree(out)
        tmp.rename(out)
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise ValueError(f"cannot write results to {out}: {exc.strerror}") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def write_json(path: Path, data: Any) -> None:
    path.write_text(json.dumps(data, indent=2, allow_nan=True) + "\n", encoding="utf-8")


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    np.savez(path, **cast(dict[str, Any], arrays))
