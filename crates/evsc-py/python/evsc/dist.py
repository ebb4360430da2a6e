"""Many runs at once: locally (all cores, Rust threads) or on a Ray cluster, streamed into Parquet.

A run is a specification (a dict; see :func:`spec`)::

    {"scenario": "dlc-decel", "controller": "adaptive", "mu": 0.6, "speed": 80,
     "params": "realistic", "overrides": {"vehicle.mass": 1500}, "seed": 7}

Only ``scenario`` is needed (``controller`` defaults to ``adaptive``). Each run has an ``id``:
the one given, or a hash of the rest (so the same run has the same id in every session).
:func:`run` executes a list or a generator of them and returns one row per run (the columns of
:data:`COLUMNS`); with ``out=`` it streams the rows into a Parquet file as batches complete and,
run again with the same ``out``, skips the runs already stored. A run that cannot be set up or
fails is a row with its ``error``; the others go on. :func:`montecarlo` draws parameter
dispersions and tabulates the outcomes.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import shutil
import time
import uuid
from typing import Any, Callable, Dict, Iterable, Iterator, List, Mapping, Optional, Sequence, Union

from . import _native
from ._native import EvscError

__all__ = ["spec", "run", "read", "montecarlo", "failed", "Normal", "Uniform", "Relative", "Choice", "COLUMNS"]

# The columns of a result row: the specification, then the outcome (the summary's figures; null
# when the run could not be set up), then the whole summary as JSON.
COLUMNS = [
    ("id", "string"),
    ("scenario", "string"),
    ("controller", "string"),
    ("mu", "float64"),
    ("speed", "float64"),
    ("params", "string"),
    ("seed", "uint64"),
    ("overrides", "string"),
    ("error", "string"),
    ("completed", "bool"),
    ("spun", "bool"),
    ("cone_hits", "int64"),
    ("road_mu", "float64"),
    ("duration_s", "float64"),
    ("p_gamma", "float64"),
    ("p_vy", "float64"),
    ("p_t", "float64"),
    ("p_kappa", "float64"),
    ("max_abs_beta_deg", "float64"),
    ("max_abs_vy_mps", "float64"),
    ("max_abs_yaw_err_radps", "float64"),
    ("max_abs_slip", "float64"),
    ("min_stability_index", "float64"),
    ("longest_wheel_slip_s", "float64"),
    ("mean_abs_torque_add_nm", "float64"),
    ("fallbacks", "int64"),
    ("failure", "string"),
    ("wall_time_s", "float64"),
    ("summary", "string"),
]


def spec(
    scenario: str,
    controller: str = "adaptive",
    mu: Optional[float] = None,
    speed: Optional[float] = None,
    params: Optional[str] = None,
    overrides: Optional[Mapping[str, Any]] = None,
    seed: Optional[int] = None,
    id: Optional[str] = None,
) -> Dict[str, Any]:
    """A run specification (the keys left ``None`` out)."""
    d = {"id": id, "scenario": os.fspath(scenario), "controller": controller, "mu": mu, "speed": speed,
         "params": None if params is None else os.fspath(params), "overrides": dict(overrides or {}), "seed": seed}
    return {k: v for k, v in d.items() if v is not None and v != {}}


def _non_finite(v, where=""):
    """The first key path holding a NaN or an infinity, if any."""
    if isinstance(v, float) and not math.isfinite(v):
        return where or "value"
    if isinstance(v, Mapping):
        for k, x in v.items():
            w = _non_finite(x, f"{where}.{k}" if where else str(k))
            if w:
                return w
    if isinstance(v, (list, tuple)):
        for x in v:
            w = _non_finite(x, where)
            if w:
                return w
    return None


def _normalize(s: Mapping[str, Any], index: int) -> Dict[str, Any]:
    if not isinstance(s, Mapping):
        raise TypeError(f"run {index}: a run specification is a dict, not a {type(s).__name__}")
    try:
        text = json.dumps(dict(s), allow_nan=False, default=_json_default)
    except ValueError:
        raise EvscError(f"run {index}: {_non_finite(json.loads(json.dumps(dict(s), default=_json_default)))} "
                        "is not a finite number") from None
    except TypeError as e:
        raise TypeError(f"run {index}: {e}") from None
    try:
        return json.loads(_native.normalize_spec(text))
    except EvscError as e:
        raise EvscError(f"run {index}: {e}") from None


def _json_default(v):
    # NumPy scalars (what montecarlo's draws and user arrays give).
    if hasattr(v, "item"):
        return v.item()
    raise TypeError(f"{v!r} ({type(v).__name__}) is not a JSON value")


def _row(rec: Dict[str, Any]) -> Dict[str, Any]:
    sp = rec["spec"]
    s = rec.get("summary")
    row = {
        "id": rec["id"],
        "scenario": sp["scenario"],
        "controller": sp.get("controller", "adaptive"),
        "mu": sp.get("mu"),
        "speed": sp.get("speed"),
        "params": sp.get("params"),
        "seed": sp.get("seed"),
        "overrides": json.dumps(sp.get("overrides", {}), sort_keys=True),
        "error": rec.get("error"),
    }
    if s is None:
        row.update({name: None for name, _ in COLUMNS if name not in row})
        return row
    ix = s["indices"]
    row.update({
        "completed": s["completed"], "spun": s["spun"], "cone_hits": s["cone_hits"], "road_mu": s["mu"],
        "duration_s": s["duration_s"], "p_gamma": ix["p_gamma"], "p_vy": ix["p_vy"], "p_t": ix["p_t"],
        "p_kappa": ix["p_kappa"], "max_abs_beta_deg": s["max_abs_beta_deg"], "max_abs_vy_mps": s["max_abs_vy_mps"],
        "max_abs_yaw_err_radps": s["max_abs_yaw_err_radps"], "max_abs_slip": s["max_abs_slip"],
        "min_stability_index": s.get("min_stability_index"), "longest_wheel_slip_s": s["longest_wheel_slip_s"],
        "mean_abs_torque_add_nm": s["mean_abs_torque_add_nm"], "fallbacks": s["fallbacks"],
        "failure": s.get("failure"), "wall_time_s": s["wall_time_s"], "summary": json.dumps(s),
    })
    return row


def _schema():
    import pyarrow as pa

    kinds = {"string": pa.string(), "float64": pa.float64(), "int64": pa.int64(), "uint64": pa.uint64(),
             "bool": pa.bool_()}
    return pa.schema([(n, kinds[k]) for n, k in COLUMNS])


class _Store:
    """Rows into ``out`` (a Parquet file): the completed batches' rows go, every ``flush_s``
    seconds at the latest, into a part file in the hidden folder ``.<name>.parts`` beside it
    (written under a temporary name, then renamed), merged into ``out`` at the end. Without
    ``out`` the rows stay in memory."""

    def __init__(self, out: Optional[Union[str, "os.PathLike[str]"]], flush_s: float = 1.0):
        self.out = None if out is None else os.fspath(out)
        self.rows: List[Dict[str, Any]] = []
        self.buffer: List[Dict[str, Any]] = []
        self.flush_s = flush_s
        self.flushed = time.monotonic()
        if self.out is not None:
            import pyarrow.parquet  # noqa: F401  (fail before anything runs)

            d, name = os.path.split(os.path.abspath(self.out))
            if not os.path.isdir(d):
                raise EvscError(f"cannot write {self.out}: the folder {d} does not exist")
            # Before the first run, not after the last: a folder it cannot write into, or a file
            # there that is not evsc's results (it would be merged into and replaced).
            if not os.access(d, os.W_OK | os.X_OK):
                raise EvscError(f"cannot write {self.out}: the folder {d} is not writable")
            if os.path.lexists(self.out):
                if not os.path.isfile(self.out):
                    raise EvscError(f"cannot write {self.out}: it exists and is not a regular file")
                if os.path.exists(self.out) and not os.access(self.out, os.W_OK):
                    raise EvscError(f"cannot write {self.out}: the file is not writable")
                _check_results_file(self.out)
            self.parts = os.path.join(d, f".{name}.parts")

    def done_ids(self) -> set:
        if self.out is None:
            return set()
        import pyarrow.parquet as pq

        ids = set()
        for f in self._files():
            ids.update(pq.read_table(f, columns=["id"]).column("id").to_pylist())
        return ids

    def _files(self) -> List[str]:
        return _stored_files(self.out, self.parts)

    def add(self, rows: List[Dict[str, Any]]) -> None:
        if self.out is None:
            self.rows.extend(rows)
            return
        self.buffer.extend(rows)
        if time.monotonic() - self.flushed >= self.flush_s:
            self.flush()

    def flush(self) -> None:
        """Stores the rows received so far (one part file)."""
        self.flushed = time.monotonic()
        if self.out is None or not self.buffer:
            return
        import pyarrow as pa
        import pyarrow.parquet as pq

        os.makedirs(self.parts, exist_ok=True)
        name = f"part-{time.time_ns():020d}-{uuid.uuid4().hex[:8]}.parquet"
        tmp = os.path.join(self.parts, f".{name}.tmp")
        pq.write_table(pa.Table.from_pylist(self.buffer, schema=_schema()), tmp)
        os.replace(tmp, os.path.join(self.parts, name))
        self.buffer = []

    def finish(self):
        """Every row once (the first stored of an id), as a pyarrow Table."""
        import pyarrow as pa

        self.flush()
        if self.out is None:
            return _dedupe(pa.Table.from_pylist(self.rows, schema=_schema()))
        import pyarrow.parquet as pq

        files = self._files()
        table = _dedupe(pa.concat_tables([pq.read_table(f, schema=_schema()) for f in files])) if files else \
            pa.Table.from_pylist([], schema=_schema())
        tmp = os.path.join(os.path.dirname(os.path.abspath(self.out)), f".{os.path.basename(self.out)}.{uuid.uuid4().hex[:8]}.tmp")
        pq.write_table(table, tmp)
        os.replace(tmp, self.out)
        shutil.rmtree(self.parts, ignore_errors=True)
        return table


def _check_results_file(path: str) -> None:
    """Refuses a Parquet file that is not one of evsc's results (or not Parquet at all)."""
    import pyarrow.parquet as pq

    try:
        names = set(pq.read_schema(path).names)
    except Exception as e:  # not Parquet
        raise EvscError(f"{path} exists and is not evsc's results file (not Parquet: {e}); "
                        "choose another path or remove it") from None
    mine = {"id", "scenario", "controller", "error"}
    if not mine <= names:
        raise EvscError(f"{path} exists and is not evsc's results file (it lacks the columns "
                        f"{sorted(mine - names)}); choose another path or remove it")


def _stored_files(out: str, parts: str) -> List[str]:
    """The merged file (if any) and the part files of ``out``."""
    files = [out] if os.path.exists(out) else []
    if os.path.isdir(parts):
        files += sorted(os.path.join(parts, f) for f in os.listdir(parts) if f.endswith(".parquet"))
    return files


def _dedupe(table):
    import pyarrow as pa

    seen, keep = set(), []
    for k, i in enumerate(table.column("id").to_pylist()):
        if i not in seen:
            seen.add(i)
            keep.append(k)
    return table.take(pa.array(keep, type=pa.int64())) if len(keep) != table.num_rows else table


def read(out: Union[str, "os.PathLike[str]"]):
    """The rows stored in ``out`` so far, also those of a campaign that has not finished (its
    part files), as a pandas DataFrame."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    out = os.fspath(out)
    d, name = os.path.split(os.path.abspath(out))
    parts = os.path.join(d, f".{name}.parts")
    files = _stored_files(out, parts)
    if not files:
        raise EvscError(f"{out}: no results stored there (nor in {parts})")
    return _dedupe(pa.concat_tables([pq.read_table(f, schema=_schema()) for f in files])).to_pandas()


def _ray_batch(specs_json: str):
    """A Ray task: a batch of runs in one worker, one thread (Ray places one task per CPU);
    returns ``_native.run_batch``'s (records JSON, interrupted)."""
    return _native.run_batch(specs_json, 1)


def run(
    runs: Iterable[Mapping[str, Any]],
    out: Optional[Union[str, "os.PathLike[str]"]] = None,
    backend: str = "local",
    batch_size: int = 8,
    address: Optional[str] = None,
    threads: int = 0,
    max_in_flight: Optional[int] = None,
    max_retries: int = 3,
    progress: Optional[Callable[[int, Optional[int]], None]] = None,
):
    """Runs every specification; returns one row per run (a pandas DataFrame; a pyarrow Table
    when pandas is not installed; pyarrow is needed): for a list in its order, for a generator in
    the order the runs completed; with ``out``, also the rows stored there before for other runs,
    after them.

    ``backend="local"`` runs them in this process on ``threads`` threads (0: one per core);
    ``backend="ray"`` as Ray tasks of ``batch_size`` runs each, at most ``max_in_flight``
    (by default twice the cluster's CPUs) submitted at a time, on the cluster at ``address`` (a
    local one when none is running and no address is given; ``ray.init`` beforehand for any
    other set-up). A task whose worker dies is retried up to ``max_retries`` times; runs the
    cluster could not carry out (retries spent, a node lost, evsc missing on a worker) are not
    stored: the call ends with an EvscError naming them after storing the rest, and a call with
    the same ``out`` runs them. With ``out`` (a ``.parquet`` path) the completed batches are
    stored within a second (and at once when the run is interrupted) and, run again, the runs already stored are skipped (a stored error too:
    remove its row to retry it). ``progress(done, total)`` is called after each batch (``total``
    is ``None`` for a generator).
    """
    import pyarrow  # noqa: F401  (the rows are a pyarrow table before anything else)

    if backend not in ("local", "ray"):
        raise EvscError(f"backend {backend!r}: 'local' or 'ray'")
    if not isinstance(batch_size, int) or batch_size < 1:
        raise EvscError(f"batch_size = {batch_size!r}: a positive integer")
    store = _Store(out)
    done = store.done_ids()
    total = len(runs) if hasattr(runs, "__len__") else None
    if total is not None:  # a list is checked whole before anything runs
        runs = [_normalize(s, k) for k, s in enumerate(runs)]
        first: Dict[str, int] = {}
        for k, s in enumerate(runs):
            if s["id"] in first:
                raise EvscError(f"runs {first[s['id']]} and {k} have the same id {s['id']!r}: "
                                "each run needs its own (give \"id\", or drop the repeated run)")
            first[s["id"]] = k
        pending = (s for s in runs)
    else:
        pending = (_normalize(s, k) for k, s in enumerate(runs))
    skipped = [0]

    def todo() -> Iterator[Dict[str, Any]]:
        seen = set()
        for s in pending:
            if s["id"] in done or s["id"] in seen:
                skipped[0] += 1
                continue
            seen.add(s["id"])
            yield s

    counter = {"done": 0, "reported": None}

    def report():
        if progress is not None and counter["reported"] != counter["done"] + skipped[0]:
            counter["reported"] = counter["done"] + skipped[0]
            progress(counter["reported"], total)

    def store_batch(records):
        store.add([_row(r) for r in records])
        counter["done"] += len(records)
        report()

    not_run: List[str] = []
    try:
        if backend == "local":
            chunk = 32 * (threads or os.cpu_count() or 1)
            it = todo()
            while True:
                batch = list(itertools.islice(it, chunk))
                if not batch:
                    break
                text, interrupted = _native.run_batch(json.dumps(batch), threads)
                records = json.loads(text)
                if interrupted:
                    store_batch([r for r in records if r["error"] != "cancelled"])
                    raise KeyboardInterrupt
                store_batch(records)
        else:
            _run_ray(todo(), batch_size, address, max_in_flight, max_retries, store_batch, store, not_run)
        report()
    finally:
        # Interrupted (Ctrl-C, an error, a progress callback that raises): what finished is kept.
        store.flush()
    table = store.finish()
    if not_run:
        raise EvscError(
            f"{len(not_run)} runs were not run: {not_run[0]}; the others are stored"
            + (f" in {store.out}: call again with the same out to run these" if store.out else "")
        )
    if total is not None:
        # A list's runs in its order; rows stored before for other runs after them.
        order = {s["id"]: k for k, s in enumerate(runs)}
        import pyarrow as pa

        keys = [order.get(i, len(runs) + k) for k, i in enumerate(table.column("id").to_pylist())]
        table = table.take(pa.array(sorted(range(len(keys)), key=keys.__getitem__), type=pa.int64()))
    try:
        return table.to_pandas()
    except ImportError:
        return table


def _run_ray(specs: Iterator[Dict[str, Any]], batch_size, address, max_in_flight, max_retries, store_batch,
             store, not_run):
    import ray

    if not ray.is_initialized():
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    task = ray.remote(num_cpus=1, max_retries=max_retries)(_ray_batch)
    if max_in_flight is None:
        max_in_flight = max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))
    in_flight: Dict[Any, List[Dict[str, Any]]] = {}
    exhausted = False
    while True:
        while not exhausted and len(in_flight) < max_in_flight:
            batch = list(itertools.islice(specs, batch_size))
            if not batch:
                exhausted = True
                break
            in_flight[task.remote(json.dumps(batch))] = batch
        if not in_flight:
            return
        # At most a second between stores, however long a batch takes.
        ready, _ = ray.wait(list(in_flight), num_returns=1, timeout=store.flush_s)
        if not ready:
            store.add([])
        for ref in ready:
            batch = in_flight.pop(ref)
            try:
                text, _ = ray.get(ref)
            except ray.exceptions.RayError as e:
                # Not a run's failure (those are records) but the cluster's: a worker that died
                # more than max_retries times, a node lost, evsc missing on a node. Not stored,
                # so that a call with the same out runs them.
                first = (str(e).strip().splitlines() or [""])[0]
                not_run.extend(f"{s['id']} ({type(e).__name__}: {first})" for s in batch)
                continue
            store_batch(json.loads(text))


# Parameter dispersions for montecarlo: each draws one value from a NumPy Generator.


class Normal:
    """Normal(mean, sd), redrawn outside [low, high] when given."""

    def __init__(self, mean: float, sd: float, low: float = -math.inf, high: float = math.inf):
        if not (sd >= 0 and low < high):
            raise EvscError(f"Normal({mean}, {sd}, {low}, {high}): sd ≥ 0 and low < high")
        self.mean, self.sd, self.low, self.high = mean, sd, low, high

    def draw(self, rng, nominal):
        for _ in range(1000):
            x = rng.normal(self.mean, self.sd)
            if self.low <= x <= self.high:
                return float(x)
        raise EvscError(f"{self!r}: no draw inside [{self.low}, {self.high}] in 1000 tries")

    def __repr__(self):
        return f"Normal({self.mean}, {self.sd}, low={self.low}, high={self.high})"


class Uniform:
    """Uniform on [low, high]."""

    def __init__(self, low: float, high: float):
        if not low <= high:
            raise EvscError(f"Uniform({low}, {high}): low ≤ high")
        self.low, self.high = low, high

    def draw(self, rng, nominal):
        return float(rng.uniform(self.low, self.high))

    def __repr__(self):
        return f"Uniform({self.low}, {self.high})"


class Relative:
    """The parameter's nominal value (of the run's parameter set) times 1 + Normal(0, sd), the
    factor redrawn outside [1 - clip, 1 + clip] (clip = min(3 sd, 0.9) by default, below 1 so
    that the factor stays positive)."""

    def __init__(self, sd: float, clip: Optional[float] = None):
        clip = min(3 * sd, 0.9) if clip is None else clip
        if not (sd >= 0 and 0 <= clip < 1):
            raise EvscError(f"Relative({sd}, clip={clip}): sd ≥ 0 and 0 ≤ clip < 1")
        self.sd, self.clip = sd, clip

    def draw(self, rng, nominal):
        if not isinstance(nominal, (int, float)) or isinstance(nominal, bool):
            raise EvscError(f"Relative({self.sd}) needs a numeric parameter, not {nominal!r}")
        if self.sd == 0 or self.clip == 0:
            return float(nominal)
        for _ in range(1000):
            f = 1.0 + self.sd * rng.standard_normal()
            if abs(f - 1.0) <= self.clip:
                return float(nominal * f)
        raise EvscError(f"{self!r}: no draw inside 1 ± {self.clip} in 1000 tries")

    def __repr__(self):
        return f"Relative({self.sd}, clip={self.clip})"


class Choice:
    """One of ``values``, equally likely."""

    def __init__(self, values: Sequence[Any]):
        if len(values) == 0:
            raise EvscError("Choice([]): at least one value")
        self.values = list(values)

    def draw(self, rng, nominal):
        return self.values[int(rng.integers(len(self.values)))]

    def __repr__(self):
        return f"Choice({self.values})"


def failed(df):
    """Whether each run failed: it could not run or ended in a fault, spun, did not complete the
    maneuver, or hit a cone (ISO 3888's verdict for the lane changes)."""
    return df["error"].notna() | df["spun"].fillna(True).astype(bool) | ~df["completed"].fillna(False).astype(bool) | \
        (df["cone_hits"].fillna(0) > 0)


def montecarlo(
    scenario: str,
    n: int,
    dispersions: Optional[Mapping[str, Any]] = None,
    controllers: Sequence[str] = ("off", "adaptive"),
    mu: Union[None, float, Sequence[float], Any] = None,
    speed: Union[None, float, Sequence[float], Any] = None,
    params: Optional[str] = None,
    seed: int = 0,
    out: Optional[Union[str, "os.PathLike[str]"]] = None,
    backend: str = "local",
    **run_options,
):
    """``n`` samples of the parameter dispersions, each run with every controller (the same
    draws for each: a paired comparison), and the table of outcomes (a pandas DataFrame).

    ``dispersions`` maps a dotted parameter key (``vehicle.mass``) to a :class:`Normal`,
    :class:`Uniform`, :class:`Relative` or :class:`Choice`. ``mu`` and ``speed`` are a number, a
    list (every sample at each value: a grid) or one of those distributions. Sample ``i`` draws
    from ``numpy.random.default_rng((seed, i))`` in a fixed order (the keys sorted, then μ, then
    the speed, then the sensor seed), so a sample does not change when ``n`` grows. The table
    has :data:`COLUMNS`, ``sample``, one column per dispersed key and ``failed`` (:func:`failed`).
    """
    import numpy as np
    import pandas as pd

    if not isinstance(n, int) or n < 1:
        raise EvscError(f"n = {n!r}: a positive integer")
    if isinstance(controllers, str):
        raise TypeError("controllers must be a list of names, e.g. ['off', 'adaptive']")
    controllers = list(dict.fromkeys(controllers))
    if not controllers:
        raise EvscError("controllers: at least one")
    for c in controllers:  # a bad name is refused before anything runs
        _native.Controller(c)
    _native.Scenario(scenario)
    dispersions = dict(dispersions or {})
    base = _native.Params(params) if params is not None else _native.Params()
    for k, d in dispersions.items():
        if not hasattr(d, "draw"):
            raise TypeError(f"dispersion of {k}: a Normal, Uniform, Relative or Choice, not {d!r}")
        if k not in base:
            raise EvscError(f"dispersion of `{k}`: no such parameter; evsc.Params().keys() lists them")
    def grid(name, v):
        if not isinstance(v, (list, tuple, np.ndarray)):
            return None
        if len(v) == 0:
            raise EvscError(f"{name} = []: at least one value")
        return list(v)

    specs, samples = [], []
    for i in range(n):
        rng = np.random.default_rng((seed, i))
        draws = {k: dispersions[k].draw(rng, base[k]) for k in sorted(dispersions)}
        mus = grid("mu", mu) or [mu.draw(rng, None) if hasattr(mu, "draw") else mu]
        speeds = grid("speed", speed) or [speed.draw(rng, None) if hasattr(speed, "draw") else speed]
        sensor_seed = int(rng.integers(2**63 - 1))
        for m, v, c in itertools.product(mus, speeds, controllers):
            s = _normalize(spec(scenario, c, mu=m, speed=v, params=params, overrides=draws, seed=sensor_seed), len(specs))
            specs.append(s)
            samples.append({"id": s["id"], "sample": i, **draws})
    df = run(specs, out=out, backend=backend, **run_options)
    if not isinstance(df, pd.DataFrame):
        df = df.to_pandas()
    table = pd.DataFrame(samples).drop_duplicates("id").merge(df, on="id", how="left")
    table["failed"] = failed(table)
    return table
