"""Run the notebook series headless through papermill: ``python -m esd_lib reproduce``.

Each notebook is one step of the data flow (00 environment, 01 captioner, 02 scoring, ...).
They run in order into ``DIR/notebooks/`` with the parameters each declares (read with
``papermill.inspect_notebook``): ``preset``, ``overrides`` (the ``--set key=value`` list) and
``run_dir``. The first failing notebook stops the run with its name and the failing cell.
Caches are shared, so re-running reuses every render, score and checkpoint still valid.
"""
from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import jupytext
import nbformat
import papermill as pm
from ipykernel.ipkernel import IPythonKernel
from ipykernel.kernelspec import install
from jupyter_client.kernelspec import KernelSpecManager, NoSuchKernel
from jupyter_client.manager import AsyncKernelManager

from esd_lib.config import RunConfig, load_config
from esd_lib.core.cache import REPO, atomic_write_text
from esd_lib.core.checkpoints import differences
from esd_lib.core.timings import TIMINGS, slowest_cells, write_timings
from esd_lib.evaluation.seeds import write_seed_folder

NOTEBOOKS = REPO / "notebooks"
KERNEL = "esd-kit"
RESULT_FILES = ("results.json", "results.csv", "results.md")
#: The other files of notebook 06's table.
TABLE_EXTRAS = ("results_meta.json", "results_extra.json")
#: Which notebook writes each key of ``perception.json``.
PERCEPTION_KEYS = {"segmentation": "00", "score": "02"}


class NotebookFailed(RuntimeError):
    """A notebook of the series raised; the message names the notebook and the cell."""


def notebook_series(notebooks_dir: Path = NOTEBOOKS) -> list[Path]:
    """The numbered notebooks' sources ``NN_name.py`` (jupytext percent format, the only committed
    form: the ``.ipynb`` beside them are made on demand and git-ignored) in order."""
    return sorted(Path(notebooks_dir).glob("[0-9][0-9]_*.py"))


def write_ipynb(source: Path, folder: Path) -> Path:
    """``folder/NN_name.ipynb`` made from the percent-format ``source`` (no outputs); returns its path."""
    path = Path(folder) / f"{Path(source).stem}.ipynb"
    nb = jupytext.read(source)
    # what JupyterLab writes into the notebook when the kernel (this interpreter) starts: without
    # it, merely opening and running a notebook marks it modified
    nb.metadata["language_info"] = IPythonKernel.language_info
    nbformat.write(nb, path)
    return path


def select_notebooks(only: list[str] | None, notebooks_dir: Path = NOTEBOOKS) -> list[Path]:
    """The series (``only`` None), or the notebooks whose names start with one of ``only``; ValueError
    naming what matched nothing, or for an empty list or prefix (which would mean every notebook)."""
    series = notebook_series(notebooks_dir)
    if only is None:
        return series
    if not only or any(not str(o).strip() for o in only):  # "" would match every notebook
        raise ValueError(f"--only needs notebook name prefixes such as 00 or 04_il, got {list(only)}")
    unknown = [o for o in only if not any(p.name.startswith(o) for p in series)]
    if unknown:
        names = ", ".join(p.stem for p in series)
        raise ValueError(f"--only {' '.join(unknown)} matches no notebook; the series is {names}")
    return [p for p in series if any(p.name.startswith(o) for o in only)]


def ensure_kernel(name: str = KERNEL) -> str:
    """Register this interpreter as a Jupyter kernel (in its own prefix) when missing.

    papermill starts notebooks in a named kernel; pointing it at this interpreter keeps the
    notebooks on the same environment as the command that runs them.
    """
    try:
        spec = KernelSpecManager().get_kernel_spec(name)
        if Path(spec.argv[0]).resolve() == Path(sys.executable).resolve():
            return name
    except NoSuchKernel:
        pass
    install(kernel_name=name, display_name="Python (ESD kit)", prefix=sys.prefix)
    return name


def notebook_parameters(path: Path) -> set[str]:
    """Names of the parameters a notebook's cell tagged ``parameters`` defines (``.ipynb`` or ``.py``)."""
    if Path(path).suffix == ".py":
        with tempfile.TemporaryDirectory() as tmp:
            return set(pm.inspect_notebook(str(write_ipynb(path, Path(tmp)))))
    return set(pm.inspect_notebook(str(path)))


def kernel_manager_logging_to(log: Path) -> type[AsyncKernelManager]:
    """A kernel manager whose kernels write their stderr to ``log`` instead of the terminal: the cells'
    errors reach the executed notebook anyway, and a kernel stopped by Ctrl-C would otherwise print
    its own ZMQError traceback after the run's one-line "interrupted"."""
    class LoggingKernelManager(AsyncKernelManager):
        async def _async_launch_kernel(self, kernel_cmd, **kw):
            with open(log, "ab") as stderr:  # the kernel keeps its own descriptor
                kw.setdefault("stderr", stderr)
                return await super()._async_launch_kernel(kernel_cmd, **kw)

    return LoggingKernelManager


def run_notebook(path: Path, out_dir: Path, parameters: dict, kernel: str) -> Path:
    """Execute one notebook with papermill (the kernel's own log in ``notebooks/<name>.kernel.log``);
    NotebookFailed names the failing cell."""
    path = Path(path)
    out = Path(out_dir) / "notebooks" / f"{path.stem}.ipynb"
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        source = write_ipynb(path, Path(tmp)) if path.suffix == ".py" else path  # always the committed text
        wanted = notebook_parameters(source)
        try:
            pm.execute_notebook(str(source), str(out), parameters={k: v for k, v in parameters.items() if k in wanted},
                                kernel_name=kernel, cwd=str(REPO), progress_bar=False,
                                kernel_manager_class=kernel_manager_logging_to(out.with_suffix(".kernel.log")))
        except pm.PapermillExecutionError as err:
            if err.ename == "KeyboardInterrupt":  # Ctrl-C reached the kernel first: the run was interrupted
                raise KeyboardInterrupt(f"{out.name} interrupted") from None
            raise NotebookFailed(
                f"{out.name} failed in cell {err.exec_count} ({err.ename}: {err.evalue}); "
                f"the executed notebook with the traceback is {out}"
            ) from err
    return out


def run_dir_of(config: RunConfig, out_dir: str | Path | None) -> Path:
    """The run folder: ``out_dir``, else ``runs/<preset>`` (``runs/<preset>-<describer>`` for a
    describer other than the captioner, so each task's results have their own folder); a relative
    path is taken from the repository root, as the notebooks take their ``run_dir`` and the cache
    its ``$ESD_CACHE``."""
    default = config.name if config.describer == "captioner" else f"{config.name}-{config.describer}"
    path = Path(out_dir).expanduser() if out_dir else Path("runs") / default
    return (path if path.is_absolute() else REPO / path).resolve()


def reproduce(preset: str = "quick", out_dir: str | Path | None = None, only: list[str] | None = None,
              overrides: list[str] | tuple = (), workers: int = 1, scheduler: str | None = None) -> Path:
    """Run the whole series (or the notebooks whose names start with ``only``) for a configuration.

    ``overrides`` are dotted settings (``"score.lam=1"``) applied to the preset in every
    notebook; ``workers`` / ``scheduler`` say where the training jobs of notebooks 04 and 05 run
    (:func:`esd_lib.pipeline.run_training_jobs`). After a full run the results table is in
    ``DIR/results.json``, ``results.csv`` and ``results.md`` (notebook 06), the segmentation and
    score figures in ``DIR/perception.json`` (notebooks 00 and 02), ``DIR/config.json`` holds
    the resolved configuration and ``DIR/timings.json`` the seconds per notebook, cell and training
    job (:mod:`esd_lib.core.timings`); the five slowest cells are printed at the end. A run of one
    seed that made the table also writes ``DIR/seeds/<seed>/`` (:mod:`esd_lib.evaluation.seeds`).
    """
    config = load_config(preset, overrides)  # ConfigError before any work
    series = select_notebooks(only)
    out_dir = run_dir_of(config, out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    kernel = ensure_kernel()
    params = {"preset": preset, "overrides": list(overrides), "run_dir": str(out_dir), "workers": workers,
              "scheduler": scheduler}
    started, seconds, timings = time.perf_counter(), {}, {}
    for path in series:
        start = time.perf_counter()
        print(f"[reproduce] {path.stem}.ipynb ...", flush=True)
        try:
            run_notebook(path, out_dir, params, kernel)
        finally:  # a failed notebook's cells up to the failure still say where its time went
            seconds[path.stem] = time.perf_counter() - start
            timings = write_timings(out_dir, seconds, preset)
        print(f"[reproduce] {path.stem}.ipynb done in {seconds[path.stem]:.1f} s", flush=True)
    print(f"[reproduce] {len(series)} notebooks in {(time.perf_counter() - started) / 60:.1f} min "
          f"(per notebook, cell and training job: {out_dir / TIMINGS})", flush=True)
    for c in slowest_cells(timings):
        print(f"[reproduce]   {c['seconds']:7.1f} s  {c['notebook']} cell {c['cell']}: {c['source']}", flush=True)
    check_outputs(out_dir, series)
    record_config(out_dir, {"preset": preset, "overrides": list(overrides), "config": config.to_dict()}, series)
    if any(p.name.startswith("06") for p in series):
        print((out_dir / "results.md").read_text(), flush=True)
        if len(config.seeds) == 1:  # a seed is a unit of work: kept whole in seeds/N/ for `table`
            kept = write_seed_folder(out_dir, config, notebook_seconds=seconds)  # this run's notebooks only
            print(f"[reproduce] seed {config.seeds[0]} kept in {kept}", flush=True)
    return out_dir


def check_outputs(out_dir: Path, series: list[Path]) -> None:
    """NotebookFailed when a notebook that ran did not write its outputs: its key of
    ``perception.json`` (:data:`PERCEPTION_KEYS`), or notebook 06's results files. A key whose
    notebook did not run is only noted: ``--only 02`` is not a failure of notebook 00."""
    ran = {p.name[:2] for p in series}
    path = out_dir / "perception.json"
    perception = read_json(path) if path.exists() else {}
    for key, notebook in PERCEPTION_KEYS.items():
        if key in perception:
            continue
        if notebook in ran:
            raise NotebookFailed(f"notebook {notebook} ran but {path} lacks {key!r}, which it writes")
        if ran & set(PERCEPTION_KEYS.values()):
            print(f"[reproduce] note: {path} has no {key!r} yet; notebook {notebook} writes it", flush=True)
    if "06" in ran:
        missing = [n for n in RESULT_FILES if not (out_dir / n).exists()]
        if missing:
            raise NotebookFailed(f"06_results_table.ipynb ran but did not write {missing} into {out_dir}")


def record_config(out_dir: Path, record: dict, series: list[Path]) -> None:
    """Write ``config.json`` (preset, overrides, resolved configuration) once the series has run.

    Written after the run, not before, so a refused or failed run leaves the record of the run
    whose results the folder holds. A run with other settings that does not remake the table
    removes the old table: those numbers were not made with the settings config.json now names."""
    path, record = out_dir / "config.json", json.loads(json.dumps(record))  # tuples as JSON reads them back
    old = read_json(path).get("config") if path.exists() else None
    if old is not None and old != record["config"] and not any(p.name.startswith("06") for p in series):
        stale = [n for n in (*RESULT_FILES, *TABLE_EXTRAS) if (out_dir / n).exists()]
        for name in stale:
            (out_dir / name).unlink()
        if stale:
            print(f"[reproduce] removed {', '.join(stale)}: made with other settings than this run's "
                  f"({', '.join(differences(old, record['config']))}); --only 06 makes them again", flush=True)
    atomic_write_text(path, json.dumps(record, indent=1) + "\n")


def read_json(path: Path) -> dict:
    """A JSON object file of the run folder; NotebookFailed naming it when it is not one."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as err:
        raise NotebookFailed(f"{path} is not valid JSON ({err}); delete it and rerun the notebook that "
                             "writes it") from None
    if not isinstance(data, dict):
        raise NotebookFailed(f"{path} holds a {type(data).__name__}, not a JSON object; delete it and rerun")
    return data
