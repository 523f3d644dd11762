"""check_objects / decompose_new: a batch's objects checked one by one; a refusal refuses that object only."""

from __future__ import annotations

from pathlib import Path

import pytest

from dexgys.objects import ObjectError, make_object
from dexgys.objects.batch import Refusal, check_objects, decompose_new, load_checked
from dexgys.objects.io import write_dataset


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> tuple[Path, str, str]:
    """A shape folder with a good object and one whose mesh file is gone."""
    root = tmp_path_factory.mktemp("shapes")
    good, gone = make_object("bottle", 5), make_object("cup", 1)
    write_dataset([good, gone], root)
    for mesh in root.rglob("*.obj"):
        if gone.name in str(mesh):
            mesh.unlink()
    return root, good.obj_id, gone.obj_id


def test_refusals_and_the_usable_object(folder) -> None:
    root, good, gone = folder
    ticks: list[int] = []
    found = check_objects(root, [good, gone, "P999999"], "auto", keep=True, progress=ticks.append)
    assert ticks == [1, 1, 1]
    assert list(found.assets) == [good] and list(found.info) == [good]
    assert found.info[good][0] == found.assets[good].size_line()
    assert found.refused["P999999"] == Refusal(True, f"object 'P999999' is not in {root} (its metaV2/ lists 2 objects)")
    assert found.refused[gone].missing and "no .obj/.ply mesh" in found.refused[gone].why
    assert not check_objects(root, [good], "auto", keep=False).assets  # no mesh kept in memory


def test_load_checked_names_a_missing_object(folder) -> None:
    root, good, gone = folder
    assert load_checked(root, good).obj_id == good
    with pytest.raises(ObjectError, match="no .obj/.ply mesh"):
        load_checked(root, gone)


class _Broken:
    def convex_parts(self) -> None:
        raise RuntimeError("CoACD gave up")


def test_a_failed_decomposition_refuses_that_object_only() -> None:
    assets = {"P1": _Broken()}
    ticks: list[int] = []
    refused = decompose_new(Path("."), ["P1"], "auto", workers=4, assets=assets, progress=ticks.append)  # type: ignore[dict-item]
    assert refused == {"P1": Refusal(False, "object 'P1': convex decomposition failed (RuntimeError: CoACD gave up)")}
    assert assets == {} and ticks == [1]
    assert decompose_new(Path("."), [], "auto", workers=1, assets={}) == {}
