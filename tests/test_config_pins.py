"""The values that configs feed into hashes, pinned: build stage keys, build sizes, settling presets.

A change here redoes built datasets (stage keys name their work folders) or changes generated grasps; the
presets moved from Python literals to TOML files read by dexgys.config, and these pins keep them what they were.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from dexgys.build.builder import BUILD_SETTLE, PRESETS, STAGES, BuildConfig, Preset, stage_key
from dexgys.synthesis.settle import SettleConfig, SettleError, settle_preset, settle_preset_names

# (hand, settle): the keys of the human, robot and sim stages (protocol dexgys-gravity6), as of issue 29.
STAGE_KEYS = {
    ("shadow", True): ("a52c79d8", "880659ee", "9ed8e083"),
    ("shadow", False): ("a52c79d8", "3f3ded75", "38c14a4d"),
    ("allegro", True): ("a52c79d8", "a03b42e0", "468c0837"),
    ("allegro", False): ("a52c79d8", "c44f7022", "9b3784ba"),
    ("leap", True): ("a52c79d8", "204b966f", "130f96a6"),
    ("leap", False): ("a52c79d8", "18443f54", "2acf6d0d"),
}


@pytest.mark.parametrize(("hand", "settle"), sorted(STAGE_KEYS))
def test_stage_keys_are_pinned(hand: str, settle: bool) -> None:
    cfg = BuildConfig(out=Path("unused"), hand=hand, settle=settle)
    assert tuple(stage_key(cfg, s) for s in STAGES) == STAGE_KEYS[hand, settle]


def test_build_presets_are_the_sizes_they_were() -> None:
    assert PRESETS == {
        "tiny": Preset(2, 2, 2),
        "small": Preset(12, 8, 6),
        "default": Preset(18, 33, 20),
        "large": Preset(18, 120, 16),
    }
    assert list(PRESETS) == ["tiny", "small", "default", "large"]


def test_settling_presets_are_the_configs_they_were() -> None:
    from dexgys.inference.contact import BEFORE_ISSUE_31, GENERATED_SETTLE

    # The Python expressions these presets replaced.
    before = replace(SettleConfig(), contact_threshold=0.05, thumb_threshold=0.08, lambda_self=3000.0, iterations=300)
    assert BEFORE_ISSUE_31 == before
    fast = replace(before, iterations=150, lr_t=1.6e-3, lr_r=6e-3, lr_q=3e-2, lr_final=0.3)  # issue 31
    assert GENERATED_SETTLE == replace(fast, named_threshold=0.07, named_weight=10.0)  # issue 35
    assert BUILD_SETTLE == replace(SettleConfig(), lambda_self=3000.0) == settle_preset("build")
    assert type(BUILD_SETTLE.lambda_self) is float and type(GENERATED_SETTLE.iterations) is int
    assert set(settle_preset_names()) == {"build", "generated", "generated_before_issue_31"}
    with pytest.raises(SettleError, match="unknown settling preset 'fast'; known: build"):
        settle_preset("fast")
