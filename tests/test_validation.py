"""Bad arguments found by the consolidation review: each is a one-line error naming the fix."""

from __future__ import annotations

import pytest
import torch

from grammargrasp.environment import Environment
from grammargrasp.errors import InputError


@pytest.mark.parametrize("text, message", [("rh=10,rh=90", "given twice"), ("", "empty environment"),
                                           (" , ", "empty environment")])
def test_environment_duplicates_and_empty_are_refused(text, message):
    with pytest.raises(InputError, match=message):
        Environment.parse(text)


@pytest.mark.skipif(torch.cuda.is_available(), reason="the machine has a GPU")
def test_cuda_without_a_gpu_is_refused_before_training():
    from grammargrasp.train import AE1Config
    from grammargrasp.train.loop import setup

    with pytest.raises(InputError, match="no CUDA GPU"):
        setup(AE1Config(data="x.h5", device="cuda"))


def test_resume_onto_a_model_of_another_shape_is_refused(tmp_path):
    import numpy as np

    from grammargrasp.checkpoint import load_training_state, save_training_state

    a, b = torch.nn.Linear(3, 2), torch.nn.Linear(4, 2)
    opt_a = torch.optim.Adam(a.parameters())
    save_training_state(tmp_path / "s.safetensors", a, opt_a, torch.Generator(), np.random.default_rng(0), {})
    with pytest.raises(InputError, match="another shape"):
        load_training_state(tmp_path / "s.safetensors", b, torch.optim.Adam(b.parameters()), torch.Generator(),
                            np.random.default_rng(0))


def test_bench_explore_refuses_named_weights_that_do_not_load(tmp_path):
    from grammargrasp.commands.bench_explore import bench_explore

    (tmp_path / "w.safetensors").write_bytes(b"truncated")
    (tmp_path / "w.json").write_text("{}")
    with pytest.raises(InputError):
        bench_explore(budget=1, weights=str(tmp_path / "w.safetensors"))
