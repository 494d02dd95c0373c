"""behaviours: py_trees leaves, one class per file; each adapts one perception or control module."""
