"""DexGYSNet dataset construction: the builder (objects -> human grasps -> HOIR -> quality filter -> guidance ->
files), and verify, filter and stats of built datasets, and the facts grounded guidance is measured from.

The package imports nothing itself: each command loads only the module it runs.
"""
