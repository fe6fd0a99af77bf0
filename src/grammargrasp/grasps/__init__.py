"""The simulated grasp dataset: candidate poses on exact meshes, every one run in MuJoCo (docs/grasps.md)."""

from .data import FAILURES, SPLIT_CODES, GraspDataConfig, generate_grasps, grasp_chunk, grasp_summary, split_pools
from .sampler import SAMPLERS, SamplerConfig, antipodal_poses, propose, top_down_poses

__all__ = ["FAILURES", "SAMPLERS", "SPLIT_CODES", "GraspDataConfig", "SamplerConfig", "antipodal_poses",
           "generate_grasps", "grasp_chunk", "grasp_summary", "propose", "split_pools", "top_down_poses"]
