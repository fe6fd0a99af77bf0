"""Training of AE1, AE2 and AE3 (paper section III) and the training-throughput benchmark.

``train_ae1/ae2/ae3(config, resume=False) -> TrainResult``; ``bench_train(...)`` for
``grammargrasp bench train``. See docs/autoencoders.md.
"""

from .bench import bench_train
from .config import AE1Config, AE2Config, AE3Config, TrainConfig, TrainResult
from .data import FingertipArrays, TargetArrays, load_fingertips, load_targets, split_by_group
from .jobs import train_ae1, train_ae2, train_ae3
from .loop import LOG_FILE, STATE_FILE

__all__ = [
    "LOG_FILE",
    "STATE_FILE",
    "AE1Config",
    "AE2Config",
    "AE3Config",
    "FingertipArrays",
    "TargetArrays",
    "TrainConfig",
    "TrainResult",
    "bench_train",
    "load_fingertips",
    "load_targets",
    "split_by_group",
    "train_ae1",
    "train_ae2",
    "train_ae3",
]
