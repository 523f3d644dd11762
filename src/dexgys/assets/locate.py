"""Find an upstream asset file: a local mirror, the user cache, or a download checked against SHA256SUMS.

Relative paths are those of `SHA256SUMS` (a copy of the mirror's list, shipped with the package), e.g.
``hands/dex-urdf/allegro_hand/allegro_hand_right.urdf``.
"""

from __future__ import annotations

import hashlib
import os
import urllib.error
import urllib.request
from functools import lru_cache
from importlib import resources
from pathlib import Path

import platformdirs

from dexgys.atomic import write_bytes_atomic
from dexgys.errors import DexgysError

ENV_VAR = "DEXGYS_ASSET_DIR"

# Pinned upstream commits: (prefix inside the mirror, raw-file base address).
_UPSTREAM = [
    (
        "hands/dex-urdf/",
        "https://raw.githubusercontent.com/dexsuite/dex-urdf/93505db3c0b29b4a80bd359048de7d39c9ea3218/robots/hands/",
    ),
    (
        "hands/shadow_dexgys/",
        "https://raw.githubusercontent.com/iSEE-Laboratory/DGTR/d7fdf96a5f3c99896618f66789855c0c119928e7/data/mjcf/",
    ),
]
# The repo-level licence lives at the repository root upstream, not under robots/hands/.
_SPECIAL = {
    "hands/dex-urdf/LICENSE": "https://raw.githubusercontent.com/dexsuite/dex-urdf/93505db3c0b29b4a80bd359048de7d39c9ea3218/LICENSE"
}


class AssetError(DexgysError, FileNotFoundError):
    """An asset file could not be found, fetched or verified."""


@lru_cache(maxsize=1)
def checksums() -> dict[str, str]:
    """Map relative asset path -> expected SHA-256 (hex)."""
    text = resources.files("dexgys.assets").joinpath("SHA256SUMS").read_text()
    out: dict[str, str] = {}
    for line in text.splitlines():
        if not line.strip():
            continue
        digest, rel = line.split(maxsplit=1)
        out[rel.strip().removeprefix("./")] = digest
    return out


def cache_dir() -> Path:
    """The per-user cache folder that downloaded assets land in."""
    return Path(platformdirs.user_cache_dir("dexgys")) / "assets"


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def upstream_url(rel: str) -> str | None:
    """The pinned upstream address of an asset, or None where it has none."""
    if rel in _SPECIAL:
        return _SPECIAL[rel]
    for prefix, base in _UPSTREAM:
        if rel.startswith(prefix):
            return base + rel[len(prefix) :]
    return None


def _download(rel: str, dest: Path, expected: str) -> None:
    url = upstream_url(rel)
    if url is None:
        raise AssetError(f"asset {rel!r} has no upstream address; provide it through ${ENV_VAR}")
    dest.parent.mkdir(parents=True, exist_ok=True)
    try:
        with urllib.request.urlopen(url, timeout=30) as resp:
            data = resp.read()
    except (urllib.error.URLError, OSError) as exc:
        raise AssetError(
            f"could not download asset {rel!r} from {url}: {exc}. Set ${ENV_VAR} to a folder holding a copy "
            f"(the layout of SHA256SUMS), or place the file at {dest}"
        ) from exc
    digest = hashlib.sha256(data).hexdigest()
    if digest != expected:
        raise AssetError(f"downloaded asset {rel!r} from {url} has SHA-256 {digest}, expected {expected}")
    write_bytes_atomic(dest, data)


def asset_path(rel: str, *, verify: bool = True) -> Path:
    """Local path of asset `rel`: from ${DEXGYS_ASSET_DIR}, else the cache, else downloaded and checked."""
    rel = rel.removeprefix("./")
    sums = checksums()
    if rel not in sums:
        raise AssetError(f"unknown asset {rel!r}: not listed in the package's SHA256SUMS")
    expected = sums[rel]
    looked: list[str] = []
    mirror = os.environ.get(ENV_VAR)
    if mirror:
        cand = Path(mirror).expanduser() / rel
        looked.append(str(cand))
        if cand.is_file():
            if verify and _sha256(cand) != expected:
                raise AssetError(f"asset {cand} does not match its SHA-256 in SHA256SUMS ({expected})")
            return cand
    cached = cache_dir() / rel
    looked.append(str(cached))
    if cached.is_file() and _sha256(cached) == expected:
        return cached
    if os.environ.get("DEXGYS_OFFLINE") == "1":
        raise AssetError(
            f"asset {rel!r} not found (looked in: {', '.join(looked)}) and DEXGYS_OFFLINE=1 forbids a download. "
            f"Set ${ENV_VAR} to a mirror folder (e.g. the project's shared/assets)"
        )
    try:
        _download(rel, cached, expected)
    except AssetError as exc:
        raise AssetError(f"{exc} (also looked in: {', '.join(looked)})") from None
    return cached


def asset_dir_for(prefix: str) -> Path:
    """Fetch every asset under `prefix` and return the local folder holding them all."""
    prefix = prefix.rstrip("/") + "/"
    rels = [r for r in checksums() if r.startswith(prefix)]
    if not rels:
        raise AssetError(f"no assets listed under {prefix!r}")
    paths = [asset_path(r) for r in rels]
    root = {str(p)[: -len(r)] for p, r in zip(paths, rels)}
    if len(root) != 1:
        # Mixed sources (part mirror, part cache) cannot serve as one folder; copy into the cache.
        for p, r in zip(paths, rels):
            dest = cache_dir() / r
            if p != dest:
                dest.parent.mkdir(parents=True, exist_ok=True)
                dest.write_bytes(p.read_bytes())
        return cache_dir() / prefix
    return Path(root.pop()) / prefix
