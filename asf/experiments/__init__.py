"""Runs, trials, methods and the command line's building blocks."""

from asf.experiments.backends import (
    BACKENDS,
    Backend,
    Done,
    Job,
    ProcessBackend,
    RayBackend,
    execute,
    get_backend,
)
from asf.experiments.compare import (
    compare_markdown,
    compare_methods,
    result_file_name,
    write_finished,
)
from asf.experiments.experiment import (
    Experiment,
    ExperimentError,
    experiment_toml,
    load_experiment,
)
from asf.experiments.maps import (
    MAP_DPI,
    MAX_MAP_CELLS,
    MAX_PROBE_VALUES,
    ExpansionMap,
    MapError,
    PolicyMap,
    TrainedAgents,
    components_seen,
    draw_expansion_maps,
    draw_policy,
    expansion_map,
    greedy_policy,
    map_file_names,
    trained_agents,
    write_maps,
)
from asf.experiments.methods import (
    ENTRY_POINT_GROUP,
    ROLES,
    Component,
    Method,
    MethodParameter,
    available_methods,
    class_path,
    get_method,
    import_object,
    make_agents,
    register_method,
)
from asf.experiments.output import Output, OutputError, OutputLockedError, check_out
from asf.experiments.parallel import (
    DENSE_LIMIT,
    ENGINES,
    SEED_DERIVATION,
    RunsInterrupted,
    RunSpec,
    SignalRecorder,
    engine_reason,
    make_env,
    make_results,
    prepare,
    run_many,
    run_one,
    run_seed,
)
from asf.experiments.plots import (
    FORMATS,
    PlotDependencyError,
    compare_figure,
    figure1,
    figure3,
    require_matplotlib,
    save_figure,
)
from asf.experiments.progress import Progress, format_duration
from asf.experiments.report import (
    METRICS,
    Report,
    ReportFigure,
    bootstrap_ci,
    heatmap_figure,
    interval_figure,
    line_figure,
    report_markdown,
    run_metrics,
    summarize_runs,
    wilson_interval,
    write_report,
)
from asf.experiments.reproduce import (
    HORIZON,
    Reproduction,
    horizon_folder,
    horizon_specs,
    reproduce_paper,
    reproduce_specs,
)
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
from asf.experiments.saved_agents import RunAgentsSaver, SaveAgents, agents_file_name
from asf.experiments.store import (
    STORE_FILE,
    STORE_VERSION,
    Store,
    StoreError,
    StoreLockedError,
    SweepEntry,
    is_sweep_folder,
    read_sweep,
)
from asf.experiments.summary import (
    Check,
    Claim,
    ConfigStats,
    check_claims,
    config_stats,
    summary_markdown,
    verdict_counts,
)
from asf.experiments.sweep import (
    MAX_CONFIGURATIONS,
    Sweep,
    SweepError,
    config_hash,
    load_sweep,
)
from asf.experiments.sweep_run import Plan, SweepOutcome, plan_sweep, run_sweep
from asf.experiments.tidy import (
    CSV_DTYPES,
    RUN_COLUMNS,
    TRIAL_COLUMNS,
    export_csv,
    load,
    load_csv,
    runs_table,
)

__all__ = ["ENTRY_POINT_GROUP", "Component", "Method", "MethodParameter", "available_methods"]
__all__ += ["get_method", "make_agents", "register_method"]
__all__ += ["CSVLogger", "Callback", "RunResult", "TrialRecord", "run_trials"]
__all__ += ["RunsInterrupted", "make_env"]
__all__ += ["FORMAT", "FORMAT_VERSION", "SIGNAL_COLUMNS", "Results", "ResultsFormatError"]
__all__ += ["RunRecord", "read_results", "validate_results", "write_results"]
__all__ += [
    "DENSE_LIMIT",
    "ENGINES",
    "SEED_DERIVATION",
    "RunSpec",
    "SignalRecorder",
    "engine_reason",
    "make_results",
]
__all__ += ["prepare", "run_many", "run_one", "run_seed"]
__all__ += [
    "HORIZON",
    "Reproduction",
    "horizon_folder",
    "horizon_specs",
    "reproduce_paper",
    "reproduce_specs",
]
__all__ += [
    "Check",
    "Claim",
    "ConfigStats",
    "check_claims",
    "config_stats",
    "summary_markdown",
    "verdict_counts",
]
__all__ += ["FORMATS", "PlotDependencyError", "compare_figure", "figure1", "figure3"]
__all__ += ["require_matplotlib", "save_figure"]
__all__ += ["compare_markdown", "compare_methods", "result_file_name"]
__all__ += ["Experiment", "ExperimentError", "experiment_toml", "load_experiment"]
__all__ += ["Progress", "format_duration"]
__all__ += ["CSV_DTYPES", "export_csv", "load", "load_csv", "runs_table"]
__all__ += ["ROLES", "class_path", "import_object"]
__all__ += ["RUN_COLUMNS", "TRIAL_COLUMNS"]
__all__ += ["Output", "OutputError", "OutputLockedError", "check_out"]
__all__ += ["write_finished"]
__all__ += ["RunAgentsSaver", "SaveAgents", "agents_file_name"]
__all__ += ["Store", "StoreError", "StoreLockedError", "SweepEntry", "is_sweep_folder"]
__all__ += ["Sweep", "SweepError", "config_hash", "load_sweep", "read_sweep"]
__all__ += ["Plan", "SweepOutcome", "plan_sweep", "run_sweep"]
__all__ += ["MAX_CONFIGURATIONS", "STORE_FILE", "STORE_VERSION"]
__all__ += ["METRICS", "Report", "ReportFigure", "bootstrap_ci", "heatmap_figure"]
__all__ += ["interval_figure", "line_figure", "report_markdown", "run_metrics"]
__all__ += ["summarize_runs", "wilson_interval", "write_report"]
__all__ += ["BACKENDS", "Backend", "Done", "Job", "ProcessBackend", "RayBackend", "execute"]
__all__ += ["get_backend"]
__all__ += ["MAP_DPI", "MAX_MAP_CELLS", "MAX_PROBE_VALUES", "ExpansionMap", "MapError"]
__all__ += ["PolicyMap", "TrainedAgents", "components_seen", "draw_expansion_maps"]
__all__ += ["draw_policy", "expansion_map", "greedy_policy", "map_file_names", "trained_agents"]
__all__ += ["write_maps"]
