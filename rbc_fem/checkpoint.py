"""The checkpoint file: one ``.npz`` with every rank's state, written so that no cut leaves a bad one.

Layout (unchanged since the first checkpoints, so old files load): ``ranks`` (the number of ranks
that wrote it), ``scene`` (the scene's values as JSON text; absent before 2026-12-19) and
``r{rank}/{key}`` for each array of each rank's state. :func:`write_checkpoint` writes on rank 0 a
temporary file in the same folder (``NAME.partial``), flushes and fsyncs it, and renames it over
``NAME``; SIGTERM/SIGINT are deferred meanwhile (:func:`rbc_fem.interrupt.deferred_signals`), so a
signal never leaves a half-written file or loses the previous checkpoint; a ``.partial`` left by
SIGKILL is never read and is overwritten by the next write. :func:`read_checkpoint` refuses a
missing, empty, truncated, corrupt or foreign file with a :class:`CheckpointError` naming the file
and what is wrong, the same on every rank.
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from .interrupt import deferred_signals
from .scene import SceneError

__all__ = ["CheckpointError", "write_checkpoint", "read_checkpoint", "partial_path", "REQUIRED_KEYS"]

#: the arrays every rank's state holds (time, step, Δt, velocity, pressure)
REQUIRED_KEYS = ("t", "n", "dt", "u", "p")


#: the membrane's positions, velocities and forces: with the fluid's, finite in a state worth continuing
_STATE_KEYS = ("X", "U", "F")


class CheckpointError(SceneError):
    """A checkpoint file that cannot be continued from; the message names the file and why."""


def partial_path(path: Path) -> Path:
    """The temporary file :func:`write_checkpoint` writes before renaming it to ``path``."""
    path = Path(path)
    return path.with_name(path.name + ".partial")


def _flatten(parts: list[dict[str, np.ndarray]], scene_json: str) -> dict[str, np.ndarray]:
    flat = {"ranks": np.array(len(parts)), "scene": np.array(scene_json)}
    for r, part in enumerate(parts):
        flat.update({f"r{r}/{k}": np.asarray(v) for k, v in part.items()})
    return flat


def _save(tmp: Path, flat: dict[str, np.ndarray]) -> None:
    """``np.savez`` into ``tmp`` (truncating any earlier one), flushed and fsynced."""
    with open(tmp, "wb") as f:
        np.savez(f, **flat)
        f.flush()
        os.fsync(f.fileno())


def _fsync_folder(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)  # the rename itself reaches the disk
    except OSError:
        pass
    finally:
        os.close(fd)


def write_checkpoint(path: Path, parts: list[dict[str, np.ndarray]] | None, scene_json: str, comm) -> Path:
    """Write the gathered states ``parts`` (rank r's dict of arrays at index r, on rank 0; None
    elsewhere, as ``comm.gather(state, root=0)`` returns) and the scene's JSON to ``path``.

    Collective: every rank calls it; rank 0 writes ``NAME.partial``, fsyncs it and renames it to
    ``path`` (then fsyncs the folder), while SIGTERM/SIGINT are deferred on every rank until the
    new file is in place (a third signal abandons the write: the temporary file is removed and the
    previous checkpoint stays). An OSError on rank 0 (disk full, folder removed) is raised on every
    rank as a :class:`CheckpointError`, with no temporary file left.
    """
    path = Path(path)
    error = None
    with deferred_signals():
        if comm.rank == 0:
            tmp = partial_path(path)
            try:
                _save(tmp, _flatten(parts, scene_json))
                os.replace(tmp, path)
                _fsync_folder(path.parent)
            except BaseException as e:
                tmp.unlink(missing_ok=True)
                if not isinstance(e, OSError):
                    raise
                error = f"checkpoint {str(path)!r}: could not be written ({e}); the previous one is unchanged"
        error = comm.bcast(error, root=0)
    if error is not None:
        raise CheckpointError(error)
    return path


def _open_problem(path: Path) -> str | None:
    """Why ``path`` is not a file to read a checkpoint from (None: it is one)."""
    if not path.exists():
        return "no such checkpoint file"
    if path.is_dir():
        return "a directory, not a checkpoint file"
    if not path.is_file():
        return "not a regular file"
    if path.stat().st_size == 0:
        return "empty (0 bytes): not a checkpoint (a run killed while creating it?)"
    if not zipfile.is_zipfile(path):
        return ("not a checkpoint: not an .npz (zip) archive, or truncated (its end is missing: a copy or "
                "a run cut off while writing it)")
    return None


def _read(path: Path, rank: int, size: int) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """(meta, this rank's arrays); ValueError with the reason for every problem."""
    problem = _open_problem(path)
    if problem:
        raise ValueError(problem)
    try:
        z = np.load(path, allow_pickle=False)
    except Exception as e:  # noqa: BLE001 (any failure of the container is a bad file)
        raise ValueError(f"not a readable .npz archive ({type(e).__name__}: {e})") from None
    with z:
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise ValueError("a single .npy array, not a checkpoint archive")
        files = set(z.files)
        if "ranks" not in files or not any(k.startswith("r0/") for k in files):
            shown = ", ".join(sorted(files)[:6]) + (", ..." if len(files) > 6 else "")
            raise ValueError("not an rbc-fem checkpoint: an .npz without its 'ranks' and 'r0/...' arrays "
                             f"(it holds {shown or 'nothing'})")
        try:
            ranks = int(z["ranks"])
            scene = json.loads(str(z["scene"])) if "scene" in files else None
            prefix = f"r{rank}/"
            state = {k[len(prefix):]: z[k] for k in sorted(files) if k.startswith(prefix)}
        except (zipfile.BadZipFile, EOFError, OSError) as e:
            raise ValueError(f"corrupt: an array of the archive cannot be read ({e})") from None
        except (ValueError, TypeError, json.JSONDecodeError) as e:
            raise ValueError(f"not an rbc-fem checkpoint: its 'ranks' or 'scene' entry is not what one writes ({e})") from None
    if ranks != size:
        raise ValueError(f"written by {ranks} rank(s); this run has {size} (restart with mpiexec -n {ranks})")
    missing = [k for k in REQUIRED_KEYS if k not in state]
    if missing:
        raise ValueError(f"not a complete rbc-fem checkpoint: rank {rank}'s part lacks {', '.join(missing)} "
                         f"(it holds {', '.join(sorted(state)) or 'nothing'})")
    bad = [k for k in REQUIRED_KEYS if state[k].dtype.kind not in "biuf"]
    if bad:
        raise ValueError(f"not an rbc-fem checkpoint: rank {rank}'s arrays {', '.join(bad)} are not numbers")
    if any(state[k].ndim != 0 for k in ("t", "n", "dt")) or state["u"].ndim != 1 or state["p"].ndim != 1:
        raise ValueError(f"not an rbc-fem checkpoint: rank {rank}'s t, n, dt are not scalars or u, p not vectors")
    nonfinite = [k for k in (*REQUIRED_KEYS, *_STATE_KEYS) if k in state and state[k].dtype.kind in "fc"
                 and not np.all(np.isfinite(state[k]))]
    if nonfinite:
        raise ValueError(f"holds non-finite values (NaN or Inf) in {', '.join(nonfinite)}: a state after a "
                         "blow-up; restart from checkpoint_last_good.npz if the guard wrote one")
    meta = {"path": path, "ranks": ranks, "scene": scene, "keys": tuple(sorted(state))}
    return meta, state


def read_checkpoint(path: Path, comm) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """``(meta, state)`` from a file written by :func:`write_checkpoint`: ``meta`` holds ``path``,
    ``ranks``, ``scene`` (the writer's scene values as a dict, None in checkpoints before
    2026-12-19) and ``keys`` (this rank's array names); ``state`` is this rank's arrays, every one
    read and checked (zip CRC) here.

    Collective: each rank reads its own part; a problem on any rank raises the same
    :class:`CheckpointError` on all (missing, a directory, empty, truncated, corrupt, not a
    checkpoint, another number of ranks, incomplete, non-finite values).
    """
    path = Path(path)
    try:
        meta, state = _read(path, comm.rank, comm.size)
        error = None
    except ValueError as e:
        meta, state, error = {}, {}, str(e)
    except OSError as e:  # unreadable (permissions, I/O error)
        meta, state, error = {}, {}, f"cannot be read ({e})"
    errors = comm.allgather(error)
    first = next((e for e in errors if e is not None), None)
    if first is not None:
        raise CheckpointError(f"--restart {str(path)!r}: {first}")
    return meta, state
