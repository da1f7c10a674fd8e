"""Run the notebook series headless through papermill: ``python -m esd_lib reproduce``.

Each notebook is one step of the data flow (00 environment, 01 captioner, 02 scoring, ...).
They run in order with the parameters ``preset`` and ``run_dir`` into ``DIR/notebooks/``; the
first failing notebook stops the run with its name and the failing cell. Caches are shared, so
re-running reuses every render, score and checkpoint that is still valid.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
NOTEBOOKS = REPO / "notebooks"
KERNEL = "esd-kit"


class NotebookFailed(RuntimeError):
    """A notebook of the series raised; the message names the notebook and the cell."""


def notebook_series(notebooks_dir: Path = NOTEBOOKS) -> list[Path]:
    """The numbered notebooks ``NN_name.ipynb`` in order."""
    return sorted(p for p in Path(notebooks_dir).glob("[0-9][0-9]_*.ipynb"))


def ensure_kernel(name: str = KERNEL) -> str:
    """Register this interpreter as a Jupyter kernel (in its own prefix) when missing.

    papermill starts notebooks in a named kernel; pointing it at this interpreter keeps the
    notebooks on the same environment as the command that runs them.
    """
    from jupyter_client.kernelspec import KernelSpecManager, NoSuchKernel

    try:
        spec = KernelSpecManager().get_kernel_spec(name)
        if Path(spec.argv[0]).resolve() == Path(sys.executable).resolve():
            return name
    except NoSuchKernel:
        pass
    from ipykernel.kernelspec import install

    install(kernel_name=name, display_name="Python (ESD kit)", prefix=sys.prefix)
    return name


def run_notebook(path: Path, out_dir: Path, parameters: dict, kernel: str) -> Path:
    """Execute one notebook with papermill; NotebookFailed names the failing cell."""
    import papermill as pm

    out = Path(out_dir) / "notebooks" / path.name
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        pm.execute_notebook(str(path), str(out), parameters=parameters, kernel_name=kernel,
                            cwd=str(REPO), progress_bar=False)
    except pm.PapermillExecutionError as err:
        raise NotebookFailed(
            f"{path.name} failed in cell {err.exec_count} ({err.ename}: {err.evalue}); "
            f"the executed notebook with the traceback is {out}"
        ) from err
    return out


def reproduce(preset: str = "quick", out_dir: str | Path | None = None, only: list[str] | None = None,
              seeds: list[int] | None = None) -> Path:
    """Run the whole series (or the notebooks whose names start with ``only``) for a preset.

    ``seeds`` overrides the preset's training seeds of the learned rows. After a full run the
    results table is in ``DIR/results.json``, ``results.csv`` and ``results.md`` (notebook 06).
    """
    from esd_lib.config import get_preset

    get_preset(preset)  # fail fast on a bad preset name
    out_dir = Path(out_dir) if out_dir else REPO / "runs" / preset
    out_dir = out_dir.resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    kernel = ensure_kernel()
    series = notebook_series()
    if only:
        series = [p for p in series if any(p.name.startswith(o) for o in only)]
    if not series:
        raise NotebookFailed(f"no notebooks to run in {NOTEBOOKS}")
    params = {"preset": preset, "run_dir": str(out_dir)}
    started = time.perf_counter()
    for path in series:
        start = time.perf_counter()
        print(f"[reproduce] {path.name} ...", flush=True)
        run_notebook(path, out_dir, {**params, "seeds": list(seeds)} if seeds and _takes(path, "seeds") else params,
                     kernel)
        print(f"[reproduce] {path.name} done in {time.perf_counter() - start:.1f} s", flush=True)
    print(f"[reproduce] {len(series)} notebooks in {(time.perf_counter() - started) / 60:.1f} min", flush=True)
    if any(p.name.startswith("06") for p in series):
        missing = [n for n in ("results.json", "results.csv", "results.md") if not (out_dir / n).exists()]
        if missing:
            raise NotebookFailed(f"06_results_table.ipynb ran but did not write {missing} into {out_dir}")
        print((out_dir / "results.md").read_text(), flush=True)
    return out_dir


def _takes(path: Path, name: str) -> bool:
    """Whether a notebook's parameters cell defines ``name``."""
    import nbformat

    nb = nbformat.read(str(path), as_version=4)
    cells = [c for c in nb.cells if "parameters" in c.get("metadata", {}).get("tags", [])]
    return any(line.split("=")[0].strip() == name for c in cells for line in c.source.splitlines())
