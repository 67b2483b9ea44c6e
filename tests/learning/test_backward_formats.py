"""No model the project ships crashes in training, in either memory format, on any x86-64 CPU.

oneDNN's channels-last convolutions have aborted or segfaulted in `backward` on tensors whose
spatial size reaches 1 × 1 (a reduced ResNet18 on 8 × 8 images), in 5 of 10 runs on one AMD
EPYC and never on another machine. The learners therefore run the contiguous format by default
and take channels-last only where `channels_last_safe` finds every convolution above 1 × 1.

A crash kills the process, so the training runs in subprocesses: a dead worker is a failed test
that names the case, not a dead pytest worker.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
import warnings

import pytest
import torch

from arte.learning import OCLConfig, ReducedResNet18, RTEModel, make_learner
from arte.learning.learners import channels_last_safe
from arte.learning.wheelnet import WheelPatchNet
from arte.pipeline import ArteConfig, make_model

# (name, the model's constructor as code, example shape): every model at the shapes it is
# trained on in the project (terrain patches, MNIST-5k, the learning benchmark, the tests).
CASES = [
    ("wheelnet-terrain", "make_model(ArteConfig())", "(3, 10, 10)", 8),
    ("rtemodel-terrain", "RTEModel(4, 3, 10, 8)", "(3, 10, 10)", 8),
    ("resnet-tests", "ReducedResNet18(4, in_channels=3, nf=4)", "(3, 8, 8)", 8),
    ("resnet-mnist", "ReducedResNet18(10, in_channels=1, nf=20)", "(1, 28, 28)", 2),
    ("resnet-bench", "ReducedResNet18(10, in_channels=3, nf=20)", "(3, 32, 32)", 2),
]

_WORKER = textwrap.dedent(
    """
    import sys, warnings
    import torch
    from arte.learning import OCLConfig, OfflineConfig, ReducedResNet18, RTEModel, make_learner
    from arte.learning.learners import Offline
    from arte.pipeline import ArteConfig, make_model

    warnings.simplefilter("ignore", RuntimeWarning)
    torch.set_num_threads(1)
    build, shape, repeats = {build!r}, {shape}, {repeats}
    for channels_last in (False, True):
        for method in ("ft", "er", "mir", "eru"):
            torch.manual_seed(0)
            model = eval(build)
            k = model.num_classes
            cfg = OCLConfig(lr=0.03, memory_capacity=40, channels_last=channels_last)
            lrn = make_learner(method, model, shape, k, cfg, seed=1)
            g = torch.Generator().manual_seed(2)
            for _ in range(repeats):
                x = torch.rand((10, *shape), generator=g)
                lrn.observe(x, torch.randint(0, k, (10,), generator=g))
            print(method, channels_last, lrn.memory_format, flush=True)
        torch.manual_seed(0)
        model = eval(build)
        off = Offline(model, shape, model.num_classes,
                      OfflineConfig(epochs=2, batch_size=10, channels_last=channels_last), seed=1)
        g = torch.Generator().manual_seed(3)
        off.fit(torch.rand((40, *shape), generator=g),
                torch.randint(0, model.num_classes, (40,), generator=g))
        print("offline", channels_last, off.memory_format, flush=True)
    print("done", flush=True)
    """
)


@pytest.mark.parametrize(("name", "build", "shape", "repeats"), CASES, ids=[c[0] for c in CASES])
def test_backward_of_every_shipped_model_survives_both_formats(name, build, shape, repeats):
    """Two fresh processes each train every learner of this model (and the offline fit),
    contiguous and channels-last requested; every process must finish."""
    assert make_model(ArteConfig()).patch_size == 10  # the terrain cases' patch
    script = _WORKER.format(build=build, shape=shape, repeats=repeats)
    for attempt in range(2):
        proc = subprocess.run(
            [sys.executable, "-c", script], capture_output=True, text=True, timeout=300
        )
        assert proc.returncode == 0 and proc.stdout.rstrip().endswith("done"), (
            f"{name}: training process {attempt} died with status {proc.returncode} "
            f"(negative: killed by signal {-proc.returncode})\n"
            f"stdout: {proc.stdout[-800:]}\nstderr: {proc.stderr[-1500:]}"
        )


def test_channels_last_is_taken_only_where_every_convolution_stays_above_one_pixel():
    assert channels_last_safe(ReducedResNet18(10, in_channels=3, nf=4), (3, 32, 32))
    assert channels_last_safe(ReducedResNet18(10, in_channels=1, nf=4), (1, 28, 28))
    assert not channels_last_safe(ReducedResNet18(4, in_channels=3, nf=4), (3, 8, 8))
    assert not channels_last_safe(RTEModel(4, 3, 10, 8), (3, 10, 10))
    assert not channels_last_safe(WheelPatchNet(4, 3, 10, 8), (3, 10, 10))
    assert not channels_last_safe(make_model(ArteConfig()), (3, 10, 10))


def test_learner_falls_back_to_contiguous_with_a_warning_where_channels_last_is_unsafe():
    cfg = OCLConfig(memory_capacity=10, channels_last=True)
    with pytest.warns(RuntimeWarning, match="channels_last ignored"):
        lrn = make_learner("er", ReducedResNet18(4, in_channels=3, nf=4), (3, 8, 8), 4, cfg)
    assert lrn.memory_format is torch.contiguous_format
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        safe = make_learner("er", ReducedResNet18(4, in_channels=3, nf=4), (3, 32, 32), 4, cfg)
    assert safe.memory_format is torch.channels_last
    default = make_learner(
        "er", ReducedResNet18(4, in_channels=3, nf=4), (3, 32, 32), 4, OCLConfig()
    )
    assert default.memory_format is torch.contiguous_format
