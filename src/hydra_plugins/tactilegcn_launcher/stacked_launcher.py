"""``hydra/launcher=stacked``: a multirun's configurations that differ only in ``graph.k`` train
as one stack of fold-models, then each job logs its own MLflow run (see
:mod:`tactilegcn.experiments.stack_groups`). Jobs run in this process, one stack after another::

    python train.py -m hydra/launcher=stacked train=authors graph.k=0,1,3,5,7,9,11,13,15,17,19,21,23
    python train.py -m hydra/launcher=stacked hydra.launcher.max_members=300 ...

The launcher hands each job of a stack what the stack trained: it calls the task function
(train.py's ``main``) with ``stacked=`` the group's
:class:`~tactilegcn.experiments.stacked_results.StackedResults`, which ``main`` passes on to
:func:`tactilegcn.experiments.configuration.train`; a group of one calls it as Hydra's basic
launcher does.

Each configuration's run has the numbers of a sweep without it, up to rounding; its
``time/train_s`` is its share (by fold-models) of the stack's time. It pays where a step is bound
by kernel launches (a GPU at the authors' batch size 1); see README ("Scaling out") for what it
measured on a CPU.

Hydra imports every module of ``hydra_plugins`` at start-up: keep this one light (torch and
the library are imported only when a sweep launches).
"""

# No `from __future__ import annotations` here: Hydra's plugin scan executes this module before
# it is in sys.modules, and @dataclass then fails on string annotations.
import copy
import functools
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from hydra.core.config_store import ConfigStore
from hydra.core.utils import JobReturn, configure_log, filter_overrides, run_job, setup_globals
from hydra.plugins.launcher import Launcher
from hydra.types import HydraContext, TaskFunction
from omegaconf import DictConfig, OmegaConf, open_dict, read_write

log = logging.getLogger(__name__)


@dataclass
class StackedLauncherConf:
    _target_: str = "hydra_plugins.tactilegcn_launcher.stacked_launcher.StackedLauncher"
    max_members: int = 1000  # fold-models per stack at most (memory); larger groups are split


ConfigStore.instance().store(
    group="hydra/launcher", name="stacked", node=StackedLauncherConf, provider="tactilegcn"
)


class StackedLauncher(Launcher):
    """Groups the jobs (:func:`tactilegcn.experiments.stack_groups.plan_groups`), trains each group
    as one stack of at most ``max_members`` fold-models, then runs its jobs as the basic launcher
    does."""

    def __init__(self, max_members: int = 1000) -> None:
        super().__init__()
        if int(max_members) < 1:
            raise ValueError(f"hydra.launcher.max_members must be >= 1, got {max_members}")
        self.max_members = int(max_members)
        self.config: DictConfig | None = None
        self.task_function: TaskFunction | None = None
        self.hydra_context: HydraContext | None = None

    def setup(
        self, *, hydra_context: HydraContext, task_function: TaskFunction, config: DictConfig
    ) -> None:
        self.config = config
        self.hydra_context = hydra_context
        self.task_function = task_function

    def launch(
        self, job_overrides: Sequence[Sequence[str]], initial_job_idx: int
    ) -> Sequence[JobReturn]:
        from tactilegcn.config.views import ConfigError
        from tactilegcn.data.graphs import CacheError
        from tactilegcn.experiments.stack_groups import plan_groups, train_group

        setup_globals()
        assert self.config is not None and self.hydra_context is not None
        assert self.task_function is not None
        configure_log(self.config.hydra.hydra_logging, self.config.hydra.verbose)
        Path(str(self.config.hydra.sweep.dir)).mkdir(parents=True, exist_ok=True)
        sweep_configs = []
        for idx, overrides in enumerate(job_overrides, initial_job_idx):
            cfg = self.hydra_context.config_loader.load_sweep_config(self.config, list(overrides))
            with open_dict(cfg):
                cfg.hydra.job.id = idx
                cfg.hydra.job.num = idx
            sweep_configs.append(cfg)
        confs = [_task_config(cfg) for cfg in sweep_configs]
        groups = plan_groups(confs, self.max_members)
        log.info(
            "Launching %d jobs locally, as %d stacks (at most %d fold-models each)",
            len(job_overrides),
            len(groups),
            self.max_members,
        )
        runs: list[JobReturn | None] = [None] * len(sweep_configs)
        for group in groups:
            stacked = None
            if len(group) > 1:
                try:
                    stacked = train_group([confs[i] for i in group])
                except (ConfigError, CacheError) as exc:  # each job reports it on its own
                    log.warning("not stacked (%s): the jobs run one by one", exc)
            task_function = self.task_function
            if stacked is not None:  # the jobs log what the stack trained
                task_function = functools.partial(self.task_function, stacked=stacked)
            for i in group:
                cfg = sweep_configs[i]
                lst = " ".join(filter_overrides(job_overrides[i]))
                log.info("\t#%d : %s", cfg.hydra.job.num, lst)
                runs[i] = run_job(
                    hydra_context=self.hydra_context,
                    task_function=task_function,
                    config=cfg,
                    job_dir_key="hydra.sweep.dir",
                    job_subdir_key="hydra.sweep.subdir",
                )
                configure_log(self.config.hydra.hydra_logging, self.config.hydra.verbose)
            if stacked is not None and stacked.checkpoint is not None:
                stacked.checkpoint.remove()  # every run of the stack is logged
        return runs  # type: ignore[return-value]


def _task_config(cfg: DictConfig) -> dict:
    """The job's configuration as its task function sees it (without ``hydra``), resolved."""
    task = copy.deepcopy(cfg)
    with read_write(task), open_dict(task):
        del task["hydra"]
    return OmegaConf.to_container(task, resolve=True)
