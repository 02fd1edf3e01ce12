"""The Ray backend of data generation on a local Ray instance: same episodes, same data."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from sim.datagen import DatagenConfig, generate

ray = pytest.importorskip("ray")


@pytest.fixture
def local_ray(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    yield
    ray.shutdown()


def test_ray_backend_gives_the_process_backends_dataset(local_ray: None, tmp_path: Path) -> None:
    cfg = DatagenConfig(episodes=3, seed=20, workers=2)
    ref, ref_out = generate(cfg, tmp_path / "process")
    got, got_out = generate(
        DatagenConfig(episodes=3, seed=20, workers=2, backend="ray"), tmp_path / "ray"
    )
    assert ray.is_initialized()
    assert ray.cluster_resources().get("CPU") == 2  # local instance sized by workers
    assert [o.seed for o in got_out] == [o.seed for o in ref_out] == [20, 21, 22]
    assert [o.ok for o in got_out] == [o.ok for o in ref_out]
    for name in ("X", "Y", "P", "episode"):
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name))
    lines = (tmp_path / "ray" / "episodes.jsonl").read_text().splitlines()
    assert len(lines) == 3
