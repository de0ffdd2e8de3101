"""Runs, trials, methods and the command line's building blocks."""

from asf.experiments.compare import compare_figure, compare_markdown, compare_methods
from asf.experiments.methods import (
    ENTRY_POINT_GROUP,
    Component,
    Method,
    MethodParameter,
    available_methods,
    get_method,
    make_agents,
    register_method,
)
from asf.experiments.parallel import (
    DENSE_LIMIT,
    SEED_DERIVATION,
    RunsInterrupted,
    RunSpec,
    SignalRecorder,
    make_env,
    make_results,
    prepare,
    run_many,
    run_one,
    run_seed,
)
from asf.experiments.plots import PlotDependencyError, figure1, figure3, require_matplotlib
from asf.experiments.reproduce import Reproduction, reproduce_paper, reproduce_specs
from asf.experiments.results import (
    FORMAT,
    FORMAT_VERSION,
    SIGNAL_COLUMNS,
    Results,
    ResultsFormatError,
    RunRecord,
    read_results,
    validate_results,
    write_results,
)
from asf.experiments.runner import Callback, CSVLogger, RunResult, TrialRecord, run_trials
from asf.experiments.summary import (
    Check,
    Claim,
    ConfigStats,
    check_claims,
    config_stats,
    summary_markdown,
)

__all__ = ["ENTRY_POINT_GROUP", "Component", "Method", "MethodParameter", "available_methods"]
__all__ += ["get_method", "make_agents", "register_method"]
__all__ += ["CSVLogger", "Callback", "RunResult", "TrialRecord", "run_trials"]
__all__ += ["RunsInterrupted", "make_env"]
__all__ += ["FORMAT", "FORMAT_VERSION", "SIGNAL_COLUMNS", "Results", "ResultsFormatError"]
__all__ += ["RunRecord", "read_results", "validate_results", "write_results"]
__all__ += ["DENSE_LIMIT", "SEED_DERIVATION", "RunSpec", "SignalRecorder", "make_results"]
__all__ += ["prepare", "run_many", "run_one", "run_seed"]
__all__ += ["Reproduction", "reproduce_paper", "reproduce_specs"]
__all__ += ["Check", "Claim", "ConfigStats", "check_claims", "config_stats", "summary_markdown"]
__all__ += ["PlotDependencyError", "figure1", "figure3", "require_matplotlib"]
__all__ += ["compare_figure", "compare_markdown", "compare_methods"]
