"""Thin ament wrapper: the nodes live in the ddmpc package (pip install it into the same Python)."""
