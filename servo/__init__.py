"""servo: control laws (PBVS, adaptive gain, joint-space servo, base servo, trajectories).

Pure numpy/Pinocchio; never imports ``mujoco`` or ``py_trees``. Poses are 4x4 numpy arrays.
"""
