"""Results directories: atomic, self-describing, verifiable; trajectory exports.

A results directory is filled in a temporary sibling (``.NAME.xxxx``) and renamed into place
only when every file, the manifest last, is written: a directory at the requested path is
therefore never half-written. An existing directory is replaced only with ``force=True``,
only if it is empty or a ptirl results directory whose manifest lists every file in it
(:func:`check_replaceable`: a user's own directory or file is never replaced), and then only
after the new one is complete.

Every directory carries ``manifest.json`` (:func:`write_manifest`): the ptirl version, the
dependency versions, Python and platform, the full resolved inputs and their SHA-256 (of a
canonical JSON), the seed, start/end time (ISO 8601, UTC), wall time, the status
(``complete``/``incomplete`` with the reason) and the SHA-256 of every other file.
:func:`verify_results` checks those hashes.

Trajectories are written as ``trajectory.npz`` (bit-deterministic), ``trajectory.mat``
(MATLAB, via SciPy) or ``trajectory/NAME.csv`` (one file per signal, a header row naming the
columns, ``%.17g`` so every float64 reads back exactly); :func:`read_trajectory` reads any of
them back. Nothing here does numerics; it only stores what a run produced.
"""

from __future__ import annotations

import dataclasses
import errno
import hashlib
import json
import platform
import secrets
import shutil
import sys
import tempfile
import time
import zipfile
from collections.abc import Callable, Mapping
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "DEPENDENCIES",
    "EXPORT_FORMATS",
    "MANIFEST",
    "ManifestStart",
    "Verification",
    "canonical_json",
    "check_replaceable",
    "check_writable",
    "environment",
    "read_manifest",
    "read_trajectory",
    "sha256_file",
    "sha256_json",
    "utc_now",
    "verify_results",
    "write_csv_signals",
    "write_json",
    "write_manifest",
    "write_mat",
    "write_npz",
    "write_results",
    "write_run",
    "write_trajectory",
]

#: The manifest's file name inside a results directory.
MANIFEST = "manifest.json"
#: Manifest layout version (bump when a key changes meaning).
MANIFEST_FORMAT = "ptirl-results/1"
#: Distributions whose versions the manifest records.
DEPENDENCIES = ("numpy", "scipy", "jax", "jaxlib", "pydantic", "matplotlib")
#: ``--format`` choices for trajectories.
EXPORT_FORMATS = ("npz", "mat", "csv")
#: Column prefixes of the CSV export that differ from the array name.
CSV_COLUMN_PREFIX = {"weights": "w"}
#: The MAT variable listing which arrays are 1-D (MATLAB has no 1-D arrays).
_MAT_VECTORS = "ptirl_vectors"


# --------------------------------------------------------------------------- hashing


def canonical_json(data: Any) -> bytes:
    """``data`` as canonical JSON bytes: sorted keys, no spaces, ASCII, no NaN.

    Raises ``ValueError`` for non-finite floats (they have no canonical JSON form).
    """
    return json.dumps(
        data, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False
    ).encode("ascii")


def sha256_json(data: Any) -> str:
    """SHA-256 (hex) of :func:`canonical_json` of ``data``."""
    return hashlib.sha256(canonical_json(data)).hexdigest()


def sha256_file(path: Path) -> str:
    """SHA-256 (hex) of a file's bytes."""
    digest = hashlib.sha256()
    with Path(path).open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


# --------------------------------------------------------------------------- environment


def utc_now() -> str:
    """The current time, ISO 8601 in UTC with microseconds (``2025-01-31T12:00:00.000001Z``)."""
    return datetime.now(UTC).isoformat(timespec="microseconds").replace("+00:00", "Z")


def _version(dist: str) -> str | None:
    try:
        return version(dist)
    except PackageNotFoundError:
        return None


def environment() -> dict[str, Any]:
    """ptirl's version, the dependency versions, Python and the platform."""
    return {
        "ptirl_version": _version("ptirl") or "0.0.0+unknown",
        "dependencies": {name: _version(name) for name in DEPENDENCIES},
        "python": {
            "version": platform.python_version(),
            "implementation": platform.python_implementation(),
            "executable": sys.executable,
        },
        "platform": {
            "system": platform.system(),
            "release": platform.release(),
            "machine": platform.machine(),
            "platform": platform.platform(),
        },
    }


# --------------------------------------------------------------------------- manifest


@dataclasses.dataclass(frozen=True)
class ManifestStart:
    """What a command knows when it starts: the manifest without the outcome and the files.

    Create it before the work (the start time is taken then) and pass it to
    :func:`write_results`.

    Parameters
    ----------
    command : str
        The command that produced the directory (``"run"``, ``"design"``, …).
    inputs : mapping of str to JSON-ready dict
        The full resolved inputs by kind, e.g. ``{"scenario": scenario.model_dump(mode="json")}``;
        each is stored under its key with its SHA-256 under ``KEY_sha256``.
    seed : int or None
        The seed the results depend on (``None`` when nothing is random).
    """

    command: str
    inputs: Mapping[str, Any]
    seed: int | None = None
    started: str = dataclasses.field(default_factory=utc_now)
    clock: float = dataclasses.field(default_factory=time.perf_counter)


def _listed_files(directory: Path) -> list[str]:
    return sorted(
        p.relative_to(directory).as_posix()
        for p in directory.rglob("*")
        if p.is_file() and p.relative_to(directory).as_posix() != MANIFEST
    )


def write_manifest(
    directory: Path,
    start: ManifestStart,
    *,
    complete: bool,
    reason: str | None = None,
) -> dict[str, Any]:
    """Write ``directory/manifest.json`` describing every other file there; return it.

    Parameters
    ----------
    directory : Path
        The (temporary) results directory, already holding every other file.
    start : ManifestStart
        Command, inputs, seed and start time.
    complete : bool
        ``False`` marks the directory ``incomplete`` (``reason`` says why).
    reason : str, optional
        Why the results are incomplete.
    """
    directory = Path(directory)
    manifest: dict[str, Any] = {"format": MANIFEST_FORMAT, "command": start.command}
    manifest.update(environment())
    for kind, data in start.inputs.items():
        manifest[kind] = data
        manifest[f"{kind}_sha256"] = sha256_json(data)
    manifest.update(
        {
            "seed": start.seed,
            "started": start.started,
            "finished": utc_now(),
            "wall_time_s": time.perf_counter() - start.clock,
            "status": "complete" if complete else "incomplete",
            "reason": reason,
            "files": {name: sha256_file(directory / name) for name in _listed_files(directory)},
        }
    )
    write_json(directory / MANIFEST, manifest)
    return manifest


def read_manifest(directory: Path) -> dict[str, Any]:
    """The manifest of a results directory; ``ValueError`` if it is missing or unreadable."""
    path = Path(directory) / MANIFEST
    if not Path(directory).is_dir():
        raise ValueError(f"results directory {directory} does not exist or is not a directory")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(
            f"{directory} has no {MANIFEST}: not a ptirl results directory, or one whose "
            "writing never finished"
        ) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"cannot read {path}: {exc}") from None
    if not isinstance(data, dict) or not isinstance(data.get("files"), dict):
        raise ValueError(f"{path} is not a ptirl manifest (no 'files' table)")
    return data


@dataclasses.dataclass(frozen=True)
class Verification:
    """The outcome of :func:`verify_results`.

    Attributes
    ----------
    manifest : dict
        The manifest as read.
    verified : list of str
        Files whose SHA-256 matches the manifest.
    mismatched, missing : list of str
        Files listed in the manifest whose bytes differ, or that are gone.
    unlisted : list of str
        Files in the directory that the manifest does not list (added afterwards).
    inputs_mismatched : list of str
        Input kinds whose stored hash does not match their stored data.
    """

    manifest: dict[str, Any]
    verified: list[str]
    mismatched: list[str]
    missing: list[str]
    unlisted: list[str]
    inputs_mismatched: list[str]

    @property
    def ok(self) -> bool:
        """Every listed file is present and unchanged, and the inputs match their hashes."""
        return not (self.mismatched or self.missing or self.inputs_mismatched)

    def problems(self) -> str:
        """The failures in one line (empty when :attr:`ok`)."""
        parts = []
        if self.mismatched:
            parts.append("SHA-256 mismatch: " + ", ".join(self.mismatched))
        if self.missing:
            parts.append("missing: " + ", ".join(self.missing))
        if self.inputs_mismatched:
            parts.append(
                "stored inputs do not match their hash: " + ", ".join(self.inputs_mismatched)
            )
        return "; ".join(parts)


def verify_results(directory: Path) -> Verification:
    """Check every file a results directory's manifest lists against its SHA-256.

    Raises ``ValueError`` if there is no readable manifest.
    """
    directory = Path(directory)
    manifest = read_manifest(directory)
    files: dict[str, Any] = manifest["files"]
    verified, mismatched, missing = [], [], []
    for name, digest in sorted(files.items()):
        path = directory / name
        if not path.is_file():
            missing.append(name)
        elif sha256_file(path) != digest:
            mismatched.append(name)
        else:
            verified.append(name)
    unlisted = [name for name in _listed_files(directory) if name not in files]
    inputs_bad = []
    for key in sorted(manifest):
        if key.endswith("_sha256"):
            kind = key.removesuffix("_sha256")
            try:
                same = sha256_json(manifest.get(kind)) == manifest[key]
            except (TypeError, ValueError):
                same = False
            if not same:
                inputs_bad.append(kind)
    return Verification(manifest, verified, mismatched, missing, unlisted, inputs_bad)


# --------------------------------------------------------------------------- directories


def check_replaceable(out: Path, *, force: bool) -> None:
    """Refuse, with the real reason, to put results at ``out`` if that could lose a file.

    Nothing is refused when ``out`` does not exist. An existing ``out`` is replaced only with
    ``force`` and only if it is an empty directory or a ptirl results directory: one with a
    readable manifest that lists every file in it. A file, a symbolic link, a directory
    without a manifest, or a results directory to which other files were added is never
    replaced, with or without ``force``.

    Raises ``ValueError`` (one line) otherwise.
    """
    out = Path(out)
    if out.is_symlink():
        raise ValueError(f"output path {out} is a symbolic link; ptirl never replaces one")
    if not out.exists():
        return
    if not out.is_dir():
        raise ValueError(
            f"output path {out} exists and is not a directory; ptirl never replaces it "
            "(choose another --out)"
        )
    if not any(out.iterdir()):
        if not force:
            raise ValueError(f"output directory {out} exists; pass --force to overwrite it")
        return
    try:
        listed = read_manifest(out)["files"]
    except ValueError:
        raise ValueError(
            f"output directory {out} exists and is not a ptirl results directory (no "
            f"readable {MANIFEST}); ptirl never replaces it, with or without --force "
            "(choose another --out)"
        ) from None
    extra = [name for name in _listed_files(out) if name not in listed]
    if extra:
        shown = ", ".join(extra[:3]) + (f" and {len(extra) - 3} more" if len(extra) > 3 else "")
        raise ValueError(
            f"output directory {out} holds files its {MANIFEST} does not list ({shown}); "
            "ptirl never replaces it, with or without --force (move them or choose another --out)"
        )
    if not force:
        raise ValueError(f"output directory {out} exists; pass --force to overwrite it")


def check_writable(out: Path, *, force: bool) -> None:
    """Fail early, before any work, if ``out`` cannot be created.

    Raises ``ValueError`` if ``out`` may not be replaced (:func:`check_replaceable`), or if
    its nearest existing parent is not a writable directory.
    """
    out = Path(out)
    check_replaceable(out, force=force)
    parent = out.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise ValueError(f"cannot create output directory {out}: {parent} is not a directory")
    # A probe, not os.access: it sees read-only mounts, ACLs and a full disk the same way.
    try:
        probe = tempfile.TemporaryDirectory(prefix=".ptirl-probe.", dir=parent)
    except OSError as exc:
        raise ValueError(
            f"cannot create output directory {out}: {exc.strerror or exc} ({parent})"
        ) from None
    probe.cleanup()


def _oserror(exc: OSError) -> str:
    if exc.errno == errno.ENOSPC:
        return "no space left on the device"
    return exc.strerror or str(exc) or type(exc).__name__


def _make_sibling(out: Path, tag: str) -> Path:
    """A new hidden directory next to ``out`` (``mkdir`` honours the umask, unlike mkdtemp)."""
    for _ in range(100):
        path = out.parent / f".{out.name}.{tag}{secrets.token_hex(4)}"
        try:
            path.mkdir()
        except FileExistsError:
            continue
        return path
    raise FileExistsError(errno.EEXIST, "no free temporary name", str(out))


def write_results(
    out: Path,
    *,
    force: bool,
    writer: Callable[[Path], None],
    manifest: ManifestStart | None = None,
    complete: bool = True,
    reason: str | None = None,
) -> Path:
    """Create ``out`` atomically: ``writer(tmp)`` fills a temporary sibling, then it is renamed.

    With ``manifest``, ``manifest.json`` is written last (:func:`write_manifest`) and marks
    the directory ``complete`` or ``incomplete`` with ``reason``. An existing ``out`` is
    replaced only when ``force`` is true, and only after the new directory is complete.

    Raises ``ValueError`` if ``out`` may not be replaced (:func:`check_replaceable`), or if
    it cannot be written (read-only, disk full, …); the temporary sibling is removed then.
    """
    out = Path(out)
    check_replaceable(out, force=force)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = _make_sibling(out, "")
    except OSError as exc:
        raise ValueError(f"cannot create output directory {out}: {_oserror(exc)}") from None
    old: Path | None = None
    try:
        writer(tmp)
        if manifest is not None:
            write_manifest(tmp, manifest, complete=complete, reason=reason)
        if out.exists():
            # Move the old directory aside first so that a failure leaves it intact.
            old = _make_sibling(out, "old.")
            out.rename(old / "d")
        tmp.rename(out)
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        if old is not None and not out.exists() and (old / "d").exists():
            (old / "d").rename(out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        raise ValueError(
            f"cannot write results to {out}: {_oserror(exc)}; nothing was written there "
            "(the temporary directory was removed)"
        ) from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if old is not None and not out.exists() and (old / "d").exists():
            (old / "d").rename(out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return out


# --------------------------------------------------------------------------- files


def _json_ready(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_ready(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value


def write_json(path: Path, data: Any) -> None:
    """Pretty JSON (NaN and ±inf written as ``NaN``/``Infinity``, as Python reads them)."""
    Path(path).write_text(
        json.dumps(_json_ready(data), indent=2, allow_nan=True) + "\n", encoding="utf-8"
    )


def write_npz(path: Path, arrays: Mapping[str, np.ndarray]) -> None:
    """An uncompressed ``.npz`` whose bytes depend only on the arrays and their order.

    ``numpy.savez`` writes the members in the mapping's order, each with the zip format's
    fixed default timestamp (1980-01-01), so equal arrays give bit-identical files
    (``tests/test_results.py`` checks this against a moving clock).
    """
    members: dict[str, Any] = {str(k): np.asanyarray(v) for k, v in arrays.items()}
    np.savez(path, **members)


def write_mat(path: Path, arrays: Mapping[str, np.ndarray]) -> None:
    """A MATLAB ``.mat`` file (v5, via :func:`scipy.io.savemat`).

    1-D arrays become column vectors; their names are listed in the char variable
    ``ptirl_vectors`` (comma-separated) so that :func:`read_trajectory` restores them.
    """
    from scipy.io import savemat

    vectors = [name for name, a in arrays.items() if np.ndim(a) == 1]
    data: dict[str, Any] = {name: np.asarray(a) for name, a in arrays.items()}
    data[_MAT_VECTORS] = ",".join(vectors)
    savemat(path, data, oned_as="column", do_compression=False)


def _csv_columns(name: str, a: np.ndarray) -> list[str]:
    if a.ndim == 1:
        return [name]
    prefix = CSV_COLUMN_PREFIX.get(name, name)
    return [f"{prefix}{i + 1}" for i in range(a.shape[1])]


def write_csv_signals(
    directory: Path, arrays: Mapping[str, np.ndarray], *, time_key: str = "t"
) -> list[str]:
    """One CSV per signal in ``directory``: ``NAME.csv`` with columns ``t,NAME1,NAME2,…``.

    A header row names the columns (a 1-D signal has the single column ``NAME``; the
    critic weights are ``w1, w2, …``). Values are written with ``%.17g``, which reads back
    to the same float64. Returns the file names written.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    t = np.asarray(arrays[time_key], dtype=np.float64)
    names = []
    for name, value in arrays.items():
        if name == time_key:
            continue
        a = np.asarray(value, dtype=np.float64)
        if a.ndim not in (1, 2) or a.shape[0] != t.shape[0]:
            raise ValueError(
                f"array {name!r} has shape {a.shape}; allowed: ({t.shape[0]},) or "
                f"({t.shape[0]}, k) like {time_key!r}"
            )
        table = np.column_stack([t, a])
        header = ",".join([time_key, *_csv_columns(name, a)])
        np.savetxt(
            directory / f"{name}.csv", table, fmt="%.17g", delimiter=",", header=header, comments=""
        )
        names.append(f"{name}.csv")
    return names


def write_trajectory(directory: Path, arrays: Mapping[str, np.ndarray], fmt: str) -> list[str]:
    """Write a trajectory's arrays in one of :data:`EXPORT_FORMATS`; return the paths written
    (relative to ``directory``): ``trajectory.npz``, ``trajectory.mat`` or
    ``trajectory/NAME.csv``."""
    directory = Path(directory)
    if fmt == "npz":
        write_npz(directory / "trajectory.npz", arrays)
        return ["trajectory.npz"]
    if fmt == "mat":
        write_mat(directory / "trajectory.mat", arrays)
        return ["trajectory.mat"]
    if fmt == "csv":
        return [f"trajectory/{n}" for n in write_csv_signals(directory / "trajectory", arrays)]
    raise ValueError(f"format = {fmt!r}; allowed: {', '.join(EXPORT_FORMATS)}")


def write_run(
    out: Path,
    *,
    force: bool,
    manifest: ManifestStart,
    summary: Mapping[str, Any],
    arrays: Mapping[str, np.ndarray],
    fmt: str = "npz",
    files: Mapping[str, str] | None = None,
    figures: Callable[[Path], Any] | None = None,
) -> Path:
    """Write one run's results directory atomically, with its manifest.

    Parameters
    ----------
    out : Path
        The results directory.
    force : bool
        Replace an existing ``out`` (only once the new one is complete).
    manifest : ManifestStart
        Command, inputs, seed and start time.
    summary : mapping
        The run's summary; ``summary["complete"]`` (or ``status == "ok"``) and
        ``summary["reason"]`` mark the manifest. Written as ``summary.json`` with an
        ``outputs`` entry naming the trajectory and figure files.
    arrays : mapping of str to array
        The trajectory (``t`` first); not written when it has no samples (a run stopped before
        the compiled loop returned), which ``outputs`` then says.
    fmt : {"npz", "mat", "csv"}
        Trajectory format (:func:`write_trajectory`).
    files : mapping of str to str, optional
        Further text files by name (e.g. ``scenario.toml``).
    figures : callable, optional
        ``figures(directory)`` draws the figures there (skipped with fewer than 2 samples).
    """
    if fmt not in EXPORT_FORMATS:
        raise ValueError(f"format = {fmt!r}; allowed: {', '.join(EXPORT_FORMATS)}")
    complete = bool(summary.get("complete", summary.get("status") == "ok"))
    reason = summary.get("reason")
    samples = len(arrays["t"]) if "t" in arrays else 0

    def writer(tmp: Path) -> None:
        for name, text in (files or {}).items():
            (tmp / name).write_text(text, encoding="utf-8")
        written = write_trajectory(tmp, arrays, fmt) if samples else []
        before = set(_listed_files(tmp))
        if figures is not None and samples > 1:
            figures(tmp)
        drawn = sorted(set(_listed_files(tmp)) - before)
        outputs = {
            "format": fmt,
            "trajectory": written,
            "figures": drawn,
            "note": None
            if samples
            else "no trajectory: the run stopped before the compiled loop returned any samples",
        }
        write_json(tmp / "summary.json", {**summary, "outputs": outputs})

    return write_results(
        out, force=force, writer=writer, manifest=manifest, complete=complete, reason=reason
    )


def _read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    lines = path.read_text(encoding="utf-8").splitlines()
    if not lines:
        raise ValueError(f"{path} is empty; expected a header row")
    header = lines[0].split(",")
    rows = [line for line in lines[1:] if line.strip()]
    if not rows:
        return header, np.empty((0, len(header)))
    table = np.array([[float(v) for v in row.split(",")] for row in rows], dtype=np.float64)
    if table.shape[1] != len(header):
        raise ValueError(f"{path}: {table.shape[1]} columns but {len(header)} header names")
    return header, table


def read_trajectory(directory: Path) -> dict[str, np.ndarray]:
    """Read the trajectory of a results directory, whichever format it was written in.

    Returns the arrays by name with their original shapes. Raises ``ValueError`` if the
    directory holds no trajectory or it cannot be read.
    """
    directory = Path(directory)
    try:
        if (directory / "trajectory.npz").is_file():
            with np.load(directory / "trajectory.npz", allow_pickle=False) as data:
                return {name: data[name] for name in data.files}
        if (directory / "trajectory.mat").is_file():
            from scipy.io import loadmat

            raw = loadmat(directory / "trajectory.mat")
            vectors = set(str(np.squeeze(raw.pop(_MAT_VECTORS, ""))).split(","))
            out = {}
            for name, value in raw.items():
                if name.startswith("__"):
                    continue
                out[name] = value.reshape(-1) if name in vectors else value
            return out
        folder = directory / "trajectory"
        if folder.is_dir():
            out = {}
            for path in sorted(folder.glob("*.csv")):
                header, table = _read_csv(path)
                if "t" not in out:
                    out["t"] = table[:, 0]
                one_d = header[1:] == [path.stem]
                out[path.stem] = table[:, 1] if one_d else table[:, 1:]
            if out:
                return out
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise ValueError(f"cannot read the trajectory in {directory}: {exc}") from None
    raise ValueError(
        f"{directory} holds no trajectory (trajectory.npz, trajectory.mat or trajectory/*.csv)"
    )
