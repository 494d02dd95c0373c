"""perception: hand tracker (WhyCon roundels), box tracker (model-based), people perception.

Pure numpy/OpenCV; never imports ``mujoco`` or ``py_trees``. Poses are 4x4 numpy arrays.
"""
