import tomllib
from pathlib import Path

import pytest

from dexgys.hands import HandConfigError, available_hands, load_config, load_hand
from dexgys.hands.config import parse_config


@pytest.mark.parametrize("name", ["shadow", "allegro", "leap", "human"])
def test_shipped_configs_parse(name):
    cfg = load_config(name)
    assert cfg.name == name
    assert cfg.fingers[0].name == "thumb" and cfg.fingers[1].name == "index"
    assert all(f.words for f in cfg.fingers)
    assert abs(sum(v * v for v in cfg.palm_normal) - 1.0) < 1e-9


def test_unknown_hand_lists_available():
    with pytest.raises(HandConfigError, match="available"):
        load_config("no-such-hand")


def test_missing_field_is_named(tmp_path: Path):
    src = Path(str(load_config("human").source)).read_text().replace('root = "wrist"\n', "")
    bad = tmp_path / "bad.toml"
    bad.write_text(src)
    with pytest.raises(HandConfigError, match=r"bad\.toml.*root"):
        load_config(bad)


def test_bad_toml_and_bad_vector(tmp_path: Path):
    bad = tmp_path / "broken.toml"
    bad.write_text("name = [")
    with pytest.raises(HandConfigError, match="not valid TOML"):
        load_config(bad)
    data = tomllib.loads(Path(str(load_config("human").source)).read_text())
    data["palm_normal"] = [0, 1]
    with pytest.raises(HandConfigError, match="palm_normal"):
        parse_config(data)


def test_config_file_path_loads_a_hand(tmp_path: Path):
    src = Path(str(load_config("human").source)).read_text().replace('name = "human"', 'name = "big_human"')
    src = src.replace("hand_length = 0.185", "hand_length = 0.205")
    p = tmp_path / "big_human.toml"
    p.write_text(src)
    big = load_hand(p)
    small = load_hand("human")
    assert big.name == "big_human"
    ratio = big.fingertips(big.open_pose())[0, 2, 2] / small.fingertips(small.open_pose())[0, 2, 2]
    assert float(ratio) == pytest.approx(0.205 / 0.185, rel=0.02)
    assert "big_human" not in available_hands()
