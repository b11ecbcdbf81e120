"""The study's cluster launchers compose (Hydra's compose API, no job run): submitit's local
executor and SLURM (docs/study.md "Scaling past one process"); the jobs run through them
end to end in tests/apps/test_evaluate_engine.py (make test-slow)."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_module
from hydra.utils import instantiate
from omegaconf import OmegaConf

from torchhmc.evaluate.progress import sweep_size

pytest.importorskip("hydra_plugins.hydra_submitit_launcher", reason="pip install -e '.[cluster]'")


def _compose(*overrides: str) -> dict:
    with initialize_config_module("torchhmc.conf", version_base="1.3"):
        cfg = compose(
            "evaluate",
            overrides=["study=quick", "out=/shared/study", *overrides],
            return_hydra_config=True,
        )
    hydra = cfg.hydra
    return {
        k: OmegaConf.to_container(hydra[k], resolve=True) for k in ("launcher", "sweeper", "job")
    } | {"mode": str(hydra.mode).rsplit(".", 1)[-1], "sweep": {"dir": str(hydra.sweep.dir)}}


@pytest.mark.parametrize(
    ("launcher", "extra", "target"),
    [
        ("submitit_local", ("hydra.launcher.timeout_min=30",), "LocalLauncher"),
        (
            "submitit_slurm",
            ("hydra.launcher.partition=cpu", "hydra.launcher.cpus_per_task=4"),
            "SlurmLauncher",
        ),
    ],
)
def test_the_submitit_launchers_compose(launcher: str, extra: tuple[str, ...], target: str) -> None:
    hydra = _compose(f"hydra/launcher={launcher}", "threads=4", *extra)
    assert hydra["launcher"]["_target_"].endswith(f"submitit_launcher.{target}")
    # submitit's job files stay inside the study's hydra/ folder (the only entry that
    # may be there unmarked), beside the sitting's multirun.yaml
    folder = hydra["launcher"]["submitit_folder"]
    assert folder.startswith(hydra["sweep"]["dir"] + "/") and hydra["sweep"]["dir"].startswith(
        "/shared/study/hydra/"
    )
    assert hydra["mode"] == "MULTIRUN" and hydra["job"]["chdir"] is False
    instantiate(OmegaConf.create(hydra["launcher"]))  # the plugin takes these parameters
    # the progress line's grid size: the quick preset's 5 filters x 2 budgets
    assert sweep_size(hydra["sweeper"], ["study=quick", "out=/shared/study"]) == 10
