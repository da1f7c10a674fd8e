"""The view cache built on a dask.distributed LocalCluster equals a local build, array for array."""
import sys

import numpy as np
import pytest

from esd_lib.config import RenderSpec
from esd_lib.core.cache import load_npz
from esd_lib.core.cluster import DaskMissing, dask_executor, require_distributed
from esd_lib.renders.views import build_views

ROOMS = ("FloorPlan401", "FloorPlan426")  # two small bathrooms
SPEC = RenderSpec(size=16)


def test_dask_build_equals_local_build(tmp_path):
    remote_root, local_root = tmp_path / "dask", tmp_path / "local"
    with dask_executor(n_workers=2, threads_per_worker=1) as executor:
        remote = build_views(ROOMS, SPEC, executor=executor, root=remote_root, progress=False)
        assert type(executor).__module__.startswith("distributed")
    local = build_views(ROOMS, SPEC, root=local_root, progress=False)
    for rid in ROOMS:
        assert remote[rid].path.parent == remote_root / "views" and remote[rid].path.name == local[rid].path.name
        a, b = load_npz(remote[rid].path, remote[rid].key), load_npz(local[rid].path, local[rid].key)
        assert set(a) == set(b) == {"viewpoints", "rgb", "class_ids", "instance_ids", "depth"}
        for name in a:
            assert a[name].dtype == b[name].dtype and a[name].shape == b[name].shape, (rid, name)
            assert a[name].tobytes() == b[name].tobytes(), (rid, name)
            np.testing.assert_array_equal(a[name], b[name])


def test_missing_dask_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # "import distributed" fails
    with pytest.raises(DaskMissing, match=r"pip install -e \.\[dask\]"):
        require_distributed()
    with pytest.raises(RuntimeError, match="not installed"):  # the CLI prints RuntimeErrors in one line
        with dask_executor():
            pass


def test_local_workers_start_without_dasks_malloc_trim_threshold():
    """dask's nanny sets MALLOC_TRIM_THRESHOLD_=65536, which made a training job on a worker cost
    1.8x its time in the kernel; the kit's local workers start without it and with one malloc arena."""
    import os

    from esd_lib.core.cluster import dask_client, worker_environ

    assert worker_environ()["MALLOC_TRIM_THRESHOLD_"] is None and worker_environ()["OMP_NUM_THREADS"] == 1
    with dask_client(None, 1) as client:
        env = client.run(lambda: {k: os.environ.get(k) for k in ("MALLOC_TRIM_THRESHOLD_", "MALLOC_ARENA_MAX",
                                                                "OMP_NUM_THREADS")})
    assert list(env.values()) == [{"MALLOC_TRIM_THRESHOLD_": None, "MALLOC_ARENA_MAX": "1", "OMP_NUM_THREADS": "1"}]
