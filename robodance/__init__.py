"""robodance: songs in, safe servo-humanoid dances out.

Pipeline (see README): audio -> motion library -> choreography -> robot
(retarget + limits) -> sim (MuJoCo checks) -> hardware (servo buses).
Heavy dependencies (librosa, mujoco, torch, serial) are imported lazily by the
stages that use them, so ``import robodance`` and ``robodance --help`` stay fast.
"""

__version__ = "0.1.0"
