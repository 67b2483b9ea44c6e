"""The domain-incremental image benchmark of the paper's Table III (after Mai et al. 2022).

Datasets (`datasets`), corruptions (`corruption`), streams of 10 tasks of rising corruption
(`stream`), and the study behind `arte bench ocl`: its runs (`spec`), one run and the sweep
(`run`), their typed records (`records`) and the report (`report`); `tuning` picks the
hyperparameters.
"""

from arte.experiments.ocl.corruption import CORRUPTIONS, corrupt, severity
from arte.experiments.ocl.datasets import (
    Core50NI,
    LabelledImages,
    load_core50_ni,
    load_mini_imagenet,
    load_mnist5k,
)
from arte.experiments.ocl.records import OclRun
from arte.experiments.ocl.run import OclStudy, run_one
from arte.experiments.ocl.spec import RunSpec, sweep_specs
from arte.experiments.ocl.stream import DomainIncrementalStream, Task, build_stream

__all__ = [
    "CORRUPTIONS",
    "Core50NI",
    "DomainIncrementalStream",
    "LabelledImages",
    "OclRun",
    "OclStudy",
    "RunSpec",
    "Task",
    "build_stream",
    "corrupt",
    "load_core50_ni",
    "load_mini_imagenet",
    "load_mnist5k",
    "run_one",
    "severity",
    "sweep_specs",
]
