"""Trade studies: sweeps of plans over problem fields, resumable output, Pareto fronts and plots.

- ``spec``: the SPEC file (fixed values and swept axes) validated into a :class:`SweepSpec`;
- ``runner``: one row per plan, and the chunk of plans that is the unit of work;
- ``engine``: runs the chunks in this process (:class:`SerialEngine`) or on Dask
  (:class:`DaskEngine`);
- ``store``: the output directory (Parquet parts, CSV, the consolidated Parquet), resumable;
- ``study``: :func:`run_sweep`, which ties them together with a progress bar;
- ``pareto``: non-dominated plans per (v0, T_f); ``plots``: Delta E vs an axis and a heatmap.

Dask, pyarrow and matplotlib are imported only when used, so importing this package costs little.
"""

from .engine import DaskEngine, SerialEngine
from .spec import SpecError, SweepSpec, load_spec, parse_spec
from .store import StoreError, SweepStore
from .study import SweepResult, run_sweep

__all__ = [
    "DaskEngine",
    "SerialEngine",
    "SpecError",
    "StoreError",
    "SweepResult",
    "SweepSpec",
    "SweepStore",
    "load_spec",
    "parse_spec",
    "run_sweep",
]
