"""Upstream asset files (robot-hand descriptions): lookup in a mirror, a cache, or a checked download."""

from dexgys.assets.locate import AssetError, asset_dir_for, asset_path

__all__ = ["AssetError", "asset_path", "asset_dir_for"]
