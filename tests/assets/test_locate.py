import hashlib
import io
from pathlib import Path

import pytest

from dexgys.assets import AssetError, asset_path, locate


def test_mirror_lookup(mirror):
    p = asset_path("hands/dex-urdf/allegro_hand/allegro_hand_right.urdf")
    assert p.is_file() and str(p).startswith(str(mirror))


def test_unknown_asset():
    with pytest.raises(AssetError, match="not listed"):
        asset_path("hands/nothing.urdf")


def _fake_mirror(tmp_path: Path, rel: str, data: bytes) -> Path:
    p = tmp_path / "mirror" / rel
    p.parent.mkdir(parents=True)
    p.write_bytes(data)
    return tmp_path / "mirror"


def test_checksum_mismatch_in_mirror(tmp_path, monkeypatch):
    rel = "hands/dex-urdf/leap_hand/LICENSE.txt"
    monkeypatch.setenv("DEXGYS_ASSET_DIR", str(_fake_mirror(tmp_path, rel, b"tampered")))
    with pytest.raises(AssetError, match="SHA-256"):
        asset_path(rel)


def test_missing_offline_says_where_it_looked(tmp_path, monkeypatch):
    monkeypatch.setenv("DEXGYS_ASSET_DIR", str(tmp_path / "empty"))
    monkeypatch.setenv("DEXGYS_OFFLINE", "1")
    monkeypatch.setattr(locate, "cache_dir", lambda: tmp_path / "cache")
    with pytest.raises(AssetError) as err:
        asset_path("hands/dex-urdf/leap_hand/leap_hand_right.urdf")
    msg = str(err.value)
    assert str(tmp_path / "empty") in msg and "DEXGYS_ASSET_DIR" in msg


def test_download_is_verified_and_cached(tmp_path, monkeypatch, mirror):
    rel = "hands/dex-urdf/leap_hand/LICENSE.txt"
    good = (mirror / rel).read_bytes()
    calls = []

    def fake_urlopen(url, timeout):
        calls.append(url)
        return io.BytesIO(fake_urlopen.payload)

    monkeypatch.delenv("DEXGYS_ASSET_DIR", raising=False)
    monkeypatch.delenv("DEXGYS_OFFLINE", raising=False)
    monkeypatch.setattr(locate, "cache_dir", lambda: tmp_path / "cache")
    monkeypatch.setattr(locate.urllib.request, "urlopen", fake_urlopen)
    fake_urlopen.payload = b"wrong bytes"
    with pytest.raises(AssetError, match="expected"):
        asset_path(rel)
    assert not (tmp_path / "cache" / rel).exists()  # nothing half-written
    fake_urlopen.payload = good
    p = asset_path(rel)
    assert p == tmp_path / "cache" / rel and hashlib.sha256(p.read_bytes()).hexdigest() == locate.checksums()[rel]
    assert calls[-1].endswith("/robots/hands/leap_hand/LICENSE.txt") and "93505db3" in calls[-1]
    asset_path(rel)  # served from the cache now
    assert len(calls) == 2


def test_every_listed_asset_has_an_upstream_address():
    for rel in locate.checksums():
        url = locate.upstream_url(rel)
        assert url and url.startswith("https://raw.githubusercontent.com/"), rel
