"""evsc from Python: the stability controller of Liu et al. (2024), its simulator and test battery.

The same library as the ``evsc`` command line, so a run gives the same numbers and a refusal the
same message (raised as :class:`EvscError`)::

    import evsc
    r = evsc.simulate("dlc-decel", controller="adaptive", mu=0.6)
    r.summary["indices"]["p_gamma"]      # the summary JSON of docs/indices.md, as a dict
    r.timeseries[["t_s", "yaw_rate_radps"]]   # the CSV's columns (a pandas DataFrame)

Units are SI (m, s, kg, N, rad); the time series' columns carry their unit as a suffix.
``evsc.dist`` runs many specifications in parallel, locally or on a Ray cluster, into Parquet.
"""

from __future__ import annotations

import json
import os
from typing import Any, Dict, List, Mapping, Optional, Sequence, Union

import numpy as np

from ._native import (  # noqa: F401  (re-exported)
    Controller,
    EvscError,
    Params,
    Scenario,
    __version__,
    controllers,
)
from . import _native

__all__ = [
    "Controller",
    "EvscError",
    "Params",
    "Scenario",
    "Result",
    "Comparison",
    "CampaignResult",
    "simulate",
    "compare",
    "campaign",
    "controllers",
    "scenarios",
]

ScenarioLike = Union[str, "os.PathLike[str]", Scenario]

# Summary keys that depend on the machine's speed (wall-clock time), not on the run.
TIMING_KEYS = ("wall_time_s", "realtime_factor", "step_us")


def scenarios() -> List[str]:
    """The names of the built-in scenarios (``evsc scenarios``)."""
    return Scenario.builtins()


def _scenario(s: ScenarioLike) -> Scenario:
    if isinstance(s, Scenario):
        return s
    if isinstance(s, (str, os.PathLike)):
        return Scenario(s)
    raise TypeError(f"scenario must be a name, a path or an evsc.Scenario, not a {type(s).__name__}")


def _params(p: Union[None, str, "os.PathLike[str]", Params]) -> Optional[Params]:
    if p is None or isinstance(p, Params):
        return p
    if isinstance(p, (str, os.PathLike)):
        return Params(p)
    raise TypeError(f"params must be None, a built-in set's name, a path or an evsc.Params, not a {type(p).__name__}")


def _frame(columns: Sequence[str], array: np.ndarray):
    try:
        import pandas as pd
    except ImportError:
        return {c: array[:, k] for k, c in enumerate(columns)}
    return pd.DataFrame(array, columns=list(columns))


class Result:
    """One run: ``summary`` (dict, docs/indices.md), ``timeseries`` (a pandas DataFrame with the
    CSV's columns; a dict of NumPy arrays when pandas is not installed), ``array`` (the values,
    rows × ``columns``)."""

    def __init__(self, summary: Dict[str, Any], columns: List[str], array: np.ndarray):
        self.summary = summary
        self.columns = columns
        self.array = array
        self._frame = None

    @property
    def timeseries(self):
        if self._frame is None:
            self._frame = _frame(self.columns, self.array)
        return self._frame

    def __repr__(self) -> str:
        s = self.summary
        return (
            f"Result({s['scenario']} / {s['controller']}: completed {s['completed']}, spun {s['spun']}, "
            f"{len(self.array)} rows)"
        )


def simulate(
    scenario: ScenarioLike,
    controller: str = "adaptive",
    params: Union[None, str, "os.PathLike[str]", Params] = None,
    mu: Optional[float] = None,
    speed: Optional[float] = None,
) -> Result:
    """Runs one scenario with one controller, as ``evsc simulate`` does (nothing is written).

    ``mu`` replaces the road friction (the whole road), ``speed`` the initial speed [km/h];
    ``params`` is an :class:`evsc.Params`, a built-in set's name or a parameter file.
    """
    summary, columns, data, rows = _native.simulate(
        _scenario(scenario), controller, _params(params), _opt_float("mu", mu), _opt_float("speed", speed)
    )
    array = np.frombuffer(data, dtype="<f8").reshape(rows, len(columns))
    return Result(json.loads(summary), columns, array)


def _opt_float(name: str, v) -> Optional[float]:
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a number, not a {type(v).__name__}")
    return float(v)


class Comparison:
    """Several controllers on one scenario: ``summary`` (``{"scenario", "runs": [summary, …]}``,
    the JSON of ``evsc compare``), ``runs`` (controller → :class:`Result`) and ``timeseries``
    (controller → DataFrame)."""

    def __init__(self, scenario: str, runs: Dict[str, Result]):
        self.runs = runs
        self.summary = {"scenario": scenario, "runs": [r.summary for r in runs.values()]}

    @property
    def timeseries(self):
        return {c: r.timeseries for c, r in self.runs.items()}

    def table(self):
        """One row per controller: the four indices and the maneuver's figures."""
        rows = []
        for c, r in self.runs.items():
            s = r.summary
            rows.append({"controller": c, "completed": s["completed"], "spun": s["spun"],
                         "cone_hits": s["cone_hits"], **s["indices"],
                         "max_abs_beta_deg": s["max_abs_beta_deg"], "max_abs_vy_mps": s["max_abs_vy_mps"]})
        try:
            import pandas as pd
        except ImportError:
            return rows
        return pd.DataFrame(rows).set_index("controller")


def compare(
    scenario: ScenarioLike,
    controllers: Sequence[str] = ("off", "fixed", "adaptive"),
    params: Union[None, str, "os.PathLike[str]", Params] = None,
    mu: Optional[float] = None,
    speed: Optional[float] = None,
) -> Comparison:
    """One scenario under several controllers (by default the paper's three), as ``evsc compare``."""
    if isinstance(controllers, str):
        raise TypeError("controllers must be a list of names, e.g. ['off', 'adaptive']")
    s, p = _scenario(scenario), _params(params)
    unique = list(dict.fromkeys(controllers))
    for c in unique:  # refuse a bad name before anything runs
        Controller(c, p)
    runs = {c: simulate(s, c, p, mu, speed) for c in unique}
    return Comparison(s.name, runs)


class CampaignResult:
    """The ESC test battery's outcome: ``summary`` (the scorecard JSON, docs/campaign.md),
    ``dir`` (the campaign folder with the report), ``table()`` (verdicts, tests × controllers)."""

    def __init__(self, summary: Dict[str, Any], dir: str):
        self.summary = summary
        self.dir = dir

    @property
    def passed(self) -> Dict[str, str]:
        """Controller → "passed/judged" (judged: every cell with a verdict, errors and cells not
        run included, as the CLI's scorecard counts them)."""
        return {t["controller"]: f"{t['pass']}/{t['pass'] + t['fail'] + t['error'] + t['not_run']}" for t in self.summary["totals"]}

    def table(self):
        rows = {}
        for row in self.summary["tests"]:
            rows[row["id"]] = {c: cell["verdict"] for c, cell in zip(self.summary["controllers"], row["cells"])}
        try:
            import pandas as pd
        except ImportError:
            return rows
        return pd.DataFrame.from_dict(rows, orient="index")


def campaign(
    name: str = "default",
    controllers: Optional[Sequence[str]] = None,
    params: Union[None, str, "os.PathLike[str]", Params] = None,
    out: Union[str, "os.PathLike[str]"] = "out",
    runs: str = "key",
) -> CampaignResult:
    """The standard ESC test battery (``evsc campaign``): ``name`` a built-in campaign (``default``,
    ``smoke``) or a campaign file; writes ``out/campaign-NNN/`` as the CLI does."""
    cs = None if controllers is None else list(controllers)
    summary, folder = _native.campaign(str(name), cs, _params(params), os.fspath(out), runs)
    return CampaignResult(json.loads(summary), folder)


from . import dist  # noqa: E402,F401  (evsc.dist imports pyarrow and ray only when used)
