"""`cell bench`: the paper's Table V protocol on the fake or the sim backend, as a table, a CSV and a plot.

Table V (section V.B): consecutive picking of 5, 10 and 15 objects (empty the bin), randomized picking from
bins of 18-20, 20-22 and 22-25 objects (reload and shuffle after every attempt), for the baselines DL, RAND,
TFS and the learned policy with the initial (IM) and final (FM) checkpoint of active learning, FM-R being FM
with the recovery module on. A cell of the table pools its seeds (all attempts and all cell time together,
`cell.experiment.pooled`).

PPH is successful picks per hour of the backend's clock. On the fake and sim backends that clock is
simulated: motion durations from the arm's trajectory source, the camera's modelled scan time, and the
planning time measured on the wall clock (`clock.add_compute_time`); on sim the physics does not step
through the planning time, so a run of a seed picks the same way however fast the machine plans.

    protocol  the rows, columns and protocols; one run (`run_job`); the bench into a folder (`run_bench`)
    referee   the randomized task's refills to a size drawn from its range
    parallel  the runs over a pool of worker processes
    records   `runs.jsonl`: every finished run, so a bench into the same folder goes on from it
    results   the table's cells and the bench's outcome
    report    table.md, table.csv, runs.csv, table.png and the progress line of a run
    paper     the paper's own Table V
"""

from cell.bench.paper import PAPER
from cell.bench.protocol import (
    BENCH_BACKENDS,
    DEFAULT_MODEL_FM,
    DEFAULT_MODEL_IM,
    DEFAULT_SEEDS,
    METHODS,
    QUICK_SEEDS,
    TABLE_V_SETTINGS,
    Job,
    Method,
    Protocol,
    Setting,
    method_config,
    part_of,
    quick,
    resolve_models,
    run_bench,
    run_job,
    table_v,
)
from cell.bench.referee import RangeReferee
from cell.bench.report import markdown, table_rows, write_outputs
from cell.bench.results import BenchResult, Cell

__all__ = [
    "BENCH_BACKENDS",
    "DEFAULT_MODEL_FM",
    "DEFAULT_MODEL_IM",
    "DEFAULT_SEEDS",
    "METHODS",
    "PAPER",
    "QUICK_SEEDS",
    "TABLE_V_SETTINGS",
    "BenchResult",
    "Cell",
    "Job",
    "Method",
    "Protocol",
    "RangeReferee",
    "Setting",
    "markdown",
    "method_config",
    "part_of",
    "quick",
    "resolve_models",
    "run_bench",
    "run_job",
    "table_rows",
    "table_v",
    "write_outputs",
]
