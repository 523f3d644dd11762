import numpy as np
from PIL import Image

from dexgys.cli.main import main


def test_hands_list(capsys):
    assert main(["hands", "list"]) == 0
    out = capsys.readouterr().out
    for name in ("shadow", "allegro", "leap", "human"):
        assert name in out


def test_hands_show_renders_a_hand(tmp_path, capsys):
    out = tmp_path / "shadow.png"
    assert (
        main(["hands", "show", "shadow", "--pose", "random", "--out", str(out), "--width", "160", "--height", "160"])
        == 0
    )
    img = np.asarray(Image.open(out).convert("RGB")).astype(float)
    assert img.shape == (160, 160, 3)
    # The hand is there: a real share of pixels differs from the background corners.
    bg = img[0, 0]
    assert (np.abs(img - bg).sum(-1) > 40).mean() > 0.03


def test_unknown_hand_is_a_clear_error(tmp_path, capsys):
    assert main(["hands", "show", "nope", "--out", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert "unknown hand 'nope'" in err and "Traceback" not in err
    assert not (tmp_path / "x.png").exists()


def test_export_mjcf_compiles(tmp_path):
    import mujoco

    out = tmp_path / "leap.xml"
    assert main(["hands", "export", "leap", "--out", str(out)]) == 0
    m = mujoco.MjModel.from_xml_path(str(out))
    assert m.njnt == 16
