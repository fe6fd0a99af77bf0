"""grammargrasp: grammarization-based grasping with multi-autoencoder latent spaces.

Data flow (see DESIGN.md): targets / fingertips -> datasets (HDF5) -> AE1, AE2 -> AE3 (Grammarizer)
-> PoWER exploration of z_C, each grasp executed in MuJoCo (sim) -> adaptation experiment -> report.
"""

__version__ = "0.1.0"
