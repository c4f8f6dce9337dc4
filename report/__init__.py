"""simreal.report: what a researcher looks at after a run, and the paper's experiments reproduced.

    from simreal.report import write_report, load_run
    write_report(Path("runs/ankle2d"))          # DIR/report.md + DIR/figures/*.png (+ evaluation.json)

Modules, one job each: `run_data` (load a run folder), `posterior` (the GP rebuilt from the ledger),
`plots_posterior` (Fig. 3), `plots_progress` (Fig. 2, costs, recommendation), `evaluation` (walks on
the fake robot), `plots_gait` (Fig. 4), `table`, `markdown`, `build`; `experiment` + `experiment_cli`
(MF-ES against real-only ES, random search and the transferred sim optimum).
"""
from simreal.report.build import write_report
from simreal.report.run_data import RunData, RunError, load_run

__all__ = ["RunData", "RunError", "load_run", "write_report"]
