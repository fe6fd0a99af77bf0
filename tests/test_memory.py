"""The allocator setting of training (grammargrasp.memory): in effect on glibc, and it changes no byte of what
a run trains."""

import json
import os
import platform
import subprocess
import sys

import pytest

GLIBC = sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc"

# one fresh interpreter per setting: glibc reads its allocator parameters per process
SCRIPT = """
import hashlib, json, sys
from grammargrasp.memory import allocator
from grammargrasp.train import AE1Config, train_ae1
cfg = AE1Config(data=sys.argv[1], out=sys.argv[2], epochs=2, batch_size=16, latent=6, threads=1, seed=3,
                downsample="strided", feature_weight=2.0, class_weight=1.0, augment="symmetries")
r = train_ae1(cfg)
with open(sys.argv[2] + "/ae1.safetensors", "rb") as f:
    digest = hashlib.sha256(f.read()).hexdigest()
rows = [line.split(",")[:9] for line in open(sys.argv[2] + "/log.csv").read().splitlines()]
print(json.dumps({"allocator": allocator(), "weights": digest, "log": rows}))
"""


@pytest.fixture(scope="module")
def targets32(tmp_path_factory):
    from grammargrasp.targets import TargetConfig, generate_targets

    d = tmp_path_factory.mktemp("mem")
    cfg = TargetConfig(parts=12, samples=48, grid=32, edge_range=(0.04, 0.055))
    return generate_targets(d / "t32.h5", cfg, seed=5, progress=False)


def _train(data, out, setting: str | None) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "GRAMMARGRASP_MALLOC"}
    if setting is not None:
        env["GRAMMARGRASP_MALLOC"] = setting
    p = subprocess.run([sys.executable, "-c", SCRIPT, str(data), str(out)], capture_output=True, text=True,
                       env=env, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not GLIBC, reason="the setting is glibc's")
def test_keeping_freed_memory_is_in_effect_by_default_and_trains_the_same_bytes(targets32, tmp_path):
    kept = _train(targets32, tmp_path / "keep", None)
    system = _train(targets32, tmp_path / "system", "system")
    assert kept["allocator"] == "keep"
    assert system["allocator"] == "system"
    assert kept["weights"] == system["weights"]
    assert kept["log"] == system["log"]
    assert len(kept["log"]) == 3  # header and two epochs


@pytest.mark.skipif(not GLIBC, reason="the setting is glibc's")
def test_the_setting_changes_the_allocator_of_this_process(monkeypatch):
    import ctypes

    from grammargrasp import memory

    monkeypatch.setattr(memory, "_applied", None)
    monkeypatch.setenv("GRAMMARGRASP_MALLOC", "system")
    assert memory.keep_freed_memory() is False
    assert memory.allocator() == "system"
    monkeypatch.setattr(memory, "_applied", None)
    monkeypatch.delenv("GRAMMARGRASP_MALLOC")
    assert memory.keep_freed_memory() is True
    assert memory.allocator() == "keep"
    assert memory.keep_freed_memory() is True  # idempotent
    # glibc's mallinfo2: with mmap off, a 64 MiB block comes from the heap, not from a mapping of its own
    libc = ctypes.CDLL(None)

    class MallInfo2(ctypes.Structure):
        _fields_ = [(n, ctypes.c_size_t) for n in
                    ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
                     "fordblks", "keepcost")]

    libc.mallinfo2.restype = MallInfo2
    libc.malloc.restype = ctypes.c_void_p
    libc.free.argtypes = (ctypes.c_void_p,)
    before = libc.mallinfo2().hblks
    block = libc.malloc(64 << 20)
    try:
        assert block
        info = libc.mallinfo2()
        assert info.hblks == before  # no new mmapped block
        assert info.uordblks >= 64 << 20  # it is in the heap
    finally:
        libc.free(block)
    assert libc.mallinfo2().fordblks >= 64 << 20  # and freed, it stays there for the next step
