import hashlib

from dexgys.objects import make_object
from dexgys.objects.io import write_dataset


def _digest(root):
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(root)).encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def test_byte_identical_and_no_temp_files(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    write_dataset([make_object("bottle", 5), make_object("pincer", 0)], a)
    write_dataset([make_object("bottle", 5), make_object("pincer", 0)], b)
    assert _digest(a) == _digest(b)
    assert not [p for p in a.rglob("*.tmp")]
    # Adding objects merges into the existing meta file.
    write_dataset([make_object("cup", 1)], a)
    assert "P010001" in (a / "metaV2" / "object_id.json").read_text()
    assert "P020005" in (a / "metaV2" / "object_id.json").read_text()
