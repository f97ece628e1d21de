"""Running a campaign in parallel (joblib or a Dask cluster), resumably, into a dataset."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from collections.abc import Callable, Iterable
from pathlib import Path

from joblib import Parallel, delayed
from tqdm import tqdm

from prcontact.data.store import CampaignStore, sha256
from prcontact.errors import ConfigError, PlantError
from prcontact.monitor.config import MonitorConfig, load_monitor_config, require_model_files
from prcontact.monitor.monitor import ContactMonitor
from prcontact.robot.config import load_robot_sets
from prcontact.robot.parameters import RobotParameters
from prcontact.sim.bench import run_scenario
from prcontact.sim.campaign import CampaignConfig, Run, catalogue, load_campaign
from prcontact.sim.config import BenchConfig, load_bench
from prcontact.sim.episode import failed_event, run_event
from prcontact.sim.scenario import Scenario
from prcontact.sim.workspace import draw_configurations
from prcontact.tomlio import read_toml


@dataclasses.dataclass(frozen=True)
class CampaignInputs:
    """Everything a campaign needs, loaded and checked.

    Attributes
    ----------
    config : CampaignConfig
        The campaign (reduced if quick).
    model, plant : RobotParameters
        The stack's model and the plant.
    bench : BenchConfig
        Bench configuration.
    definition : dict
        What binds an output directory to this campaign (configuration and file hashes).
    monitor : MonitorSpec or None
        The monitor that decides live in a closed-loop campaign.
    """

    config: CampaignConfig
    model: RobotParameters
    plant: RobotParameters
    bench: BenchConfig
    definition: dict
    monitor: MonitorSpec | None = None


def load_inputs(
    path: str | Path, quick: bool = False, monitor: MonitorSpec | None = None
) -> CampaignInputs:
    """Load a campaign file and the robot and bench files it names.

    Parameters
    ----------
    path : str or Path
        Campaign file.
    quick : bool
        Reduce it to :meth:`CampaignConfig.quick`.
    monitor : MonitorSpec, optional
        The monitor of a closed-loop campaign (part of its definition).

    Returns
    -------
    CampaignInputs
        The loaded inputs.

    Raises
    ------
    ConfigError
        For a bad file, or a robot file without ``model`` and ``plant`` sets.
    """
    path = Path(path)
    config = load_campaign(path)
    robot_path = path.parent / config.robot
    bench_path = path.parent / config.bench
    for key, named in (("robot", robot_path), ("bench", bench_path)):
        if not named.is_file():
            raise ConfigError(
                f"{path}: its {key} file {named} does not exist; set '{key}' to a file "
                f"relative to {path.parent}"
            )
    sets = load_robot_sets(robot_path)
    for name in ("model", "plant"):
        if name not in sets:
            raise ConfigError(f"{robot_path}: needs a '{name}' parameter set for a campaign")
    bench = load_bench(bench_path)
    if config.workspace is not None:
        drawn = draw_configurations(config.workspace, config, sets["plant"], bench)
        config = dataclasses.replace(config, configurations=drawn)
    if quick:
        config = config.quick()
    # the robot's and the bench's settings as read, the stack's file included (not the
    # files' bytes: a comment is no other campaign, a changed value is)
    settings = json.dumps(dataclasses.asdict(bench), sort_keys=True).encode()
    robot = json.dumps(read_toml(robot_path), sort_keys=True).encode()
    definition = {
        "campaign": json.loads(json.dumps(dataclasses.asdict(config))),
        "robot_sha256": hashlib.sha256(robot).hexdigest(),
        "bench_sha256": hashlib.sha256(settings).hexdigest(),
    }
    if monitor is not None:
        definition["monitor"] = monitor.definition()
    return CampaignInputs(config, sets["model"], sets["plant"], bench, definition, monitor)


@dataclasses.dataclass(frozen=True)
class MonitorSpec:
    """The contact monitor of a closed-loop campaign: it decides live in every run.

    Attributes
    ----------
    models : Path
        The models directory (``prcontact train --out``).
    config : MonitorConfig
        The monitor's settings.
    """

    models: Path
    config: MonitorConfig

    def factory(self, model: RobotParameters) -> Callable:
        """The monitor's maker for :meth:`~prcontact.sim.bench.ClosedLoop.attach`.

        Parameters
        ----------
        model : RobotParameters
            The robot's model (the ``model`` set).

        Returns
        -------
        callable
            ``make(stack) -> ContactMonitor``, driving the given stack.
        """

        def make(stack):
            return ContactMonitor.from_files(model, stack.config, self.models, self.config, stack)

        return make

    def definition(self) -> dict:
        """What binds a campaign directory to this monitor.

        Returns
        -------
        dict
            Its settings and the SHA-256 of each model file.
        """
        names = self.config.model_files()
        return {
            "config": json.loads(json.dumps(dataclasses.asdict(self.config))),
            "models_sha256": {n: sha256(self.models / n) for n in names},
        }


def load_monitor(models: str | Path, config: str | Path) -> MonitorSpec:
    """The monitor of a closed-loop campaign, its files checked.

    Parameters
    ----------
    models : str or Path
        The models directory.
    config : str or Path
        The monitor file (``configs/monitor.toml``).

    Returns
    -------
    MonitorSpec
        The monitor.

    Raises
    ------
    ConfigError
        For a bad monitor file, or a model file it names that is missing.
    """
    models = Path(models)
    monitor_config = load_monitor_config(config)
    require_model_files(models, monitor_config)
    return MonitorSpec(models, monitor_config)


def _run_and_write(root: str, run: Run, model, plant, bench, config, monitor=None) -> dict:
    try:
        factory = None if monitor is None else monitor.factory(model)
        result = run_event(run, model, plant, bench, config, monitor=factory)
    except PlantError as e:  # the watchdogs stopped it: record why, keep the campaign going
        result = failed_event(run, str(e), bench)
    CampaignStore(root).write_run(
        run.scenario.name, result.samples, result.event, result.counterfactuals
    )
    return result.event


def _warm_up(model: RobotParameters, plant: RobotParameters, bench: BenchConfig) -> None:
    """Compile (or load from the on-disk cache) the kernels once before workers start."""
    scenario = Scenario("warm-up", (0.0, 0.0, 0.0), (0.01, 0.0, 0.0), duration=0.01)
    run_scenario(scenario, model, plant, bench)


def run_campaign(
    campaign_file: str | Path,
    out: str | Path,
    n_jobs: int = 1,
    scheduler: str | None = None,
    quick: bool = False,
    progress: bool = True,
    on_event: Callable[[dict], None] | None = None,
    monitor: MonitorSpec | None = None,
) -> dict:
    """Run every unfinished run of a campaign, then write the dataset and its manifest.

    Parameters
    ----------
    campaign_file : str or Path
        The campaign (``configs/campaign.toml``).
    out : str or Path
        Output directory; a directory of the same campaign is resumed.
    n_jobs : int
        Parallel worker processes (joblib); -1 for all cores.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:8786``) to run on instead.
    quick : bool
        Run the quick campaign (first configuration, one repetition).
    progress : bool
        Show a progress bar (runs done, rate, time left).
    on_event : callable, optional
        Called with each finished run's event row.
    monitor : MonitorSpec, optional
        A closed-loop test: the contact monitor decides live in every run
        (:func:`load_monitor`); the events get its decision and the person's outcome.

    Returns
    -------
    dict
        The manifest, with ``"timing"`` (seconds, runs done now and before).
    """
    t0 = time.perf_counter()
    inputs = load_inputs(campaign_file, quick, monitor)
    store = CampaignStore(out)
    store.prepare(inputs.definition)
    runs = catalogue(inputs.config, inputs.plant, inputs.bench)
    todo = [r for r in runs if not store.is_done(r.scenario.name)]
    code, known = code_fingerprint(), store.codes()
    codes = store.record_code(code) if todo else known
    args = (inputs.model, inputs.plant, inputs.bench, inputs.config, inputs.monitor)
    if todo:
        _warm_up(inputs.model, inputs.plant, inputs.bench)
    bar = tqdm(
        total=len(runs),
        initial=len(runs) - len(todo),
        unit="run",
        desc="campaign",
        disable=not progress,
    )
    try:
        for event in _execute(todo, str(store.root), args, n_jobs, scheduler):
            bar.update(1)
            if on_event is not None:
                on_event(event)
    finally:
        bar.close()
    manifest = store.combine([r.scenario.name for r in runs], inputs.definition)
    manifest["timing"] = {
        "seconds": time.perf_counter() - t0,
        "runs_now": len(todo),
        "runs_before": len(runs) - len(todo),
    }
    manifest["code"] = codes
    if len(codes) > 1:
        why = f"{len(codes)} versions of the code (it changed between a start and a resume)"
    elif (codes and codes[-1] != code) or (len(runs) > len(todo) and not known):
        why = "other code than this (its sources changed since, or were not recorded)"
    else:
        why = ""
    if why:
        manifest["warnings"] = [
            f"the runs in {store.root} were simulated by {why}: delete the directory and "
            "run again for data of this code"
        ]
    return manifest


# the packages whose code makes a campaign's data
SIMULATION_SOURCES = ("compiled.py", "robot", "control", "monitor", "sim")


def code_fingerprint() -> str:
    """A hash of the source files that simulate a campaign (bench, stack, monitor, model).

    Returns
    -------
    str
        16 hexadecimal digits; any edit of those files changes it.
    """
    package = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for name in SIMULATION_SOURCES:
        path = package / name
        for source in sorted(path.rglob("*.py")) if path.is_dir() else [path]:
            digest.update(source.relative_to(package).as_posix().encode())
            digest.update(source.read_bytes())
    return digest.hexdigest()[:16]


def _execute(
    runs: list[Run], root: str, args: tuple, n_jobs: int, scheduler: str | None
) -> Iterable[dict]:
    if not runs:
        return
    if scheduler is not None:
        yield from _execute_dask(runs, root, args, scheduler)
        return
    if n_jobs == 1:
        for run in runs:
            yield _run_and_write(root, run, *args)
        return
    parallel = Parallel(n_jobs=n_jobs, return_as="generator_unordered")
    yield from parallel(delayed(_run_and_write)(root, run, *args) for run in runs)


def _execute_dask(runs: list[Run], root: str, args: tuple, scheduler: str) -> Iterable[dict]:
    try:
        from distributed import Client, as_completed
    except ImportError:  # pragma: no cover - depends on the installation
        raise ConfigError(
            "--scheduler needs dask.distributed: pip install 'prcontact[dask]'"
        ) from None
    with Client(scheduler) as client:
        shared = client.scatter(list(args), broadcast=True)
        futures = [client.submit(_run_and_write, root, run, *shared, pure=False) for run in runs]
        for future in as_completed(futures):
            yield future.result()
