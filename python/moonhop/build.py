"""Build a moonhop database from Python, on this machine or as Dask tasks on a cluster.

:func:`build` runs the same resumable build driver as ``moonhop build`` (crate ``moonhop-db``):
the work items of a config are its (v-infinity level, departure) pairs, each finished item is
kept in ``OUT.parts/`` until ``out`` is written, so an interrupted build resumes where it
stopped, and the same config always gives the same bytes.

With a ``dask.distributed.Client`` the items are split into N shards ``K/N`` (item ``id`` goes
to shard ``id % N + 1``), each shard is one Dask task that builds ``OUT.shards/shard-K-of-N.parquet``
on a worker, and the shards are merged (``moonhop merge``) into ``out`` on the client. The
workers must see ``out``'s directory at the same path (one machine, or a shared file system).
"""

from __future__ import annotations

import json
import os
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Tuple, Union

from . import _moonhop
from ._moonhop import InvalidInputError
from ._checks import InvalidTypeError, switch, whole

__all__ = ["BuildSummary", "build"]

#: A build config: the path of a TOML file (every key documented in ``data/default-build.toml``)
#: or a mapping with the same keys (missing keys take their defaults; unknown keys are errors).
Config = Union[str, "os.PathLike[str]", Mapping[str, Any]]


@dataclass(frozen=True)
class BuildSummary:
    """What :func:`build` wrote.

    Attributes:
        path: the database file.
        rows: rows of the database (every status).
        converged: rows with status ``converged``.
        names: the distinct family names, sorted.
        branches: distinct continuation branches.
        vinf_levels_kms: departure v-infinity levels present, km/s.
        items: work items of the config.
        items_computed: work items computed by this call (the rest were reused from parts or
            shards of an interrupted run, or ``out`` was already this build).
        up_to_date: ``out`` already held this build and nothing was computed.
        shards: number of Dask tasks (0 for a single-process build).
        seconds: wall time of the call, s.
        config_hash: SHA-256 (hex) of the canonical config, as stored in the file's metadata.
    """

    path: Path
    rows: int
    converged: int
    names: Tuple[str, ...]
    branches: int
    vinf_levels_kms: Tuple[float, ...]
    items: int
    items_computed: int
    up_to_date: bool
    shards: int
    seconds: float
    config_hash: str


def _json_default(value: Any) -> Any:
    """numpy scalars and arrays in a config mapping become plain numbers and lists."""
    for attr in ("tolist", "item"):
        f = getattr(value, attr, None)
        if callable(f):
            return f()
    raise TypeError(f"{type(value).__name__} is not a number, string, list or bool")


def _config_args(config: Config) -> Tuple[Optional[str], Optional[str]]:
    """``(config_path, config_json)`` for the compiled functions (one of them None)."""
    if isinstance(config, (str, os.PathLike)):
        return os.fspath(config), None
    if isinstance(config, Mapping):
        try:
            text = json.dumps(dict(config), allow_nan=False, default=_json_default)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(f"config: cannot be written as JSON: {exc}") from exc
        return None, text
    raise InvalidTypeError(
        "config must be the path of a TOML file (str or os.PathLike) or a dict, "
        f"not {type(config).__name__}"
    )


def _check_threads(threads: Optional[int]) -> Optional[int]:
    return None if threads is None else whole("threads", threads)


def _out_path(out: Any) -> Path:
    if not isinstance(out, (str, os.PathLike)):
        raise InvalidTypeError(f"invalid out = {out!r}: expected a str or os.PathLike")
    p = os.fspath(out)
    if not isinstance(p, str) or not p or "\0" in p:
        raise InvalidInputError(f"invalid out = {p!r}: expected a file name")
    return Path(p).absolute()


def _summary(d: Dict[str, Any], path: Path, items: int, computed: int, shards: int, start: float) -> BuildSummary:
    return BuildSummary(
        path=path,
        rows=int(d["rows"]),
        converged=int(d["converged"]),
        names=tuple(d["names"]),
        branches=int(d["branches"]),
        vinf_levels_kms=tuple(float(v) for v in d["vinf_levels_kms"]),
        items=items,
        items_computed=computed,
        up_to_date=bool(d.get("up_to_date", False)),
        shards=shards,
        seconds=time.perf_counter() - start,
        config_hash=str(d["config_hash"]),
    )


def shards_dir(out: Union[str, "os.PathLike[str]"]) -> Path:
    """The directory of the shard files of a distributed build of ``out``: ``OUT.shards``."""
    p = Path(out)
    return p.with_name(p.name + ".shards")


def _build_shard(
    config_json: str, path: str, shard: str, threads: Optional[int], force: bool
) -> Dict[str, Any]:
    """One Dask task: build shard ``K/N`` into ``path`` (resuming from its parts)."""
    if threads is None:
        # One thread per task slot of the worker running this task.
        try:
            from distributed import get_worker

            threads = max(1, int(get_worker().state.nthreads))
        except (ImportError, ValueError, AttributeError):
            threads = None  # not on a Dask worker: one thread per core
    return _moonhop.build(
        path, config_json=config_json, threads=threads, shard=shard,
        force=force, progress=False,
    )


def _worker_count(client: Any) -> int:
    info = client.scheduler_info()
    return len(info.get("workers", {}))


def build(
    config: Config,
    out: Union[str, "os.PathLike[str]"],
    client: Any = None,
    threads: Optional[int] = None,
    progress: bool = True,
    force: bool = False,
    shards: Optional[int] = None,
) -> BuildSummary:
    """Build the database of ``config`` into the Parquet file ``out``.

    Args:
        config: the path of a TOML build config (``str`` or ``os.PathLike``; a ``str`` is always
            a path, never TOML text), or a dict with the same keys (``vinf_kms`` in km/s,
            ``departures``, ``max_tof_days`` in days, ``lat_step_deg`` and ``seed_theta0_deg`` in
            degrees, ``miss_tol_km`` in km, ...; see ``data/default-build.toml``). Missing keys
            take the defaults of the shipped database's config; unknown keys are errors.
        out: the database file to write. Its directory must exist. An ``out`` built with another
            config is refused unless ``force``; an ``out`` that already holds this build is left
            as it is (``up_to_date``).
        client: a ``dask.distributed.Client``: run the build as one Dask task per shard and
            merge the shards on this side. ``None``: build in this process.
        threads: worker threads of each build (default: one per core in this process; one per
            task slot of the worker under Dask). The result does not depend on it.
        progress: draw a progress bar of the work items on stderr when it is a terminal
            (single-process builds only).
        force: replace an ``out`` (and discard parts or shards) of another config or that is not
            a moonhop database, and rebuild even an ``out`` that already holds this build (as
            ``moonhop build --force``; finished parts of this config are still reused).
        shards: number of Dask tasks (default: the number of workers); at most the number of
            work items. Only with ``client``.

    Returns:
        A :class:`BuildSummary` (rows, family names, wall time in s, path, config hash).

    Raises:
        NotFoundError: the config file or ``out``'s directory does not exist (also a
            ``FileNotFoundError``).
        InvalidInputError: a bad config key or argument, or an ``out`` of another config (also a
            ``ValueError``).
        MoonhopError: a failed write or computation (every error above is one too).
    """
    start = time.perf_counter()
    config_path, config_json = _config_args(config)
    out_path = _out_path(out)
    threads = _check_threads(threads)
    force = switch("force", force)
    if client is None:
        if shards is not None:
            raise InvalidInputError("shards= needs a client= (a dask.distributed.Client)")
        d = _moonhop.build(
            os.fspath(out_path), config_path=config_path, config_json=config_json,
            threads=threads, force=force, progress=bool(progress),
        )
        return _summary(d, out_path, int(d["items_total"]), int(d["items_computed"]), 0, start)
    return _build_distributed(config_path, config_json, out_path, client, threads, force, shards, start)


def _build_distributed(
    config_path: Optional[str],
    config_json: Optional[str],
    out: Path,
    client: Any,
    threads: Optional[int],
    force: bool,
    shards: Optional[int],
    start: float,
) -> BuildSummary:
    plan = _moonhop.build_plan(
        os.fspath(out), config_path=config_path, config_json=config_json, force=force
    )
    n_items = len(plan["work_items"])
    if plan["out_status"] == "up_to_date":
        d = _moonhop.build(os.fspath(out), config_json=plan["config_json"], progress=False)
        return _summary(d, out, n_items, 0, 0, start)
    if shards is None:
        n = _worker_count(client)
    elif isinstance(shards, bool) or not isinstance(shards, int) or shards < 1:
        raise InvalidInputError(f"invalid shards = {shards!r}: must be a whole number >= 1")
    else:
        n = shards
    n = max(1, min(n, n_items))

    sdir = shards_dir(out)
    sdir.mkdir(exist_ok=True)
    paths: List[Path] = [sdir / f"shard-{k}-of-{n}.parquet" for k in range(1, n + 1)]
    token = uuid.uuid4().hex[:12]
    futures = [
        client.submit(
            _build_shard, plan["config_json"], os.fspath(p), f"{k}/{n}", threads, force,
            key=f"moonhop-build-{plan['config_hash'][:12]}-shard-{k}-of-{n}-{token}",
            pure=False,
        )
        for k, p in enumerate(paths, start=1)
    ]
    try:
        results = client.gather(futures)
    except Exception:
        # A running task cannot be stopped: wait for the other shards so that none is still
        # writing into OUT.shards/ when this raises (their files let a re-run resume).
        for f in futures:
            try:
                f.result()
            except Exception:
                pass
        raise
    computed = sum(int(r["items_computed"]) for r in results)

    # Merge next to the shards, then move over `out` (which may be an old build under `force`).
    merged = sdir / "merged.parquet"
    if merged.exists():
        merged.unlink()  # left by a merge that was killed
    d = _moonhop.merge(os.fspath(merged), [os.fspath(p) for p in paths])
    os.replace(merged, out)
    for p in paths:
        p.unlink()
    try:
        sdir.rmdir()
    except OSError:
        pass  # something else (stale files of another shard count) is still there
    return _summary(d, out, n_items, computed, n, start)
