"""The Python API refuses what the CLI refuses (issue 28): bad arguments to `Generator.generate`, damaged model
folders, unknown devices, work that would not fit in memory; each a DexgysError naming the fault."""

from __future__ import annotations

import json
import warnings

import pytest

from dexgys.errors import DexgysError
from dexgys.inference import generator as generator_module
from dexgys.inference.generator import PRETRAINED_DIR, Generator, InferenceError, check_memory

TEXT = "To use the mug, hold its handle with the thumb and index finger."


@pytest.fixture(scope="module")
def gen() -> Generator:
    return Generator.from_pretrained()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(n=0), "n must be an integer >= 1"),
        (dict(n=2.5), "n must be an integer"),
        (dict(n=True), "n must be an integer"),
        (dict(seed=-1), "seed must be an integer in"),
        (dict(seed=2**70), "seed must be an integer in"),
        (dict(seed="7"), "seed must be an integer in"),
        (dict(steps=0), r"steps must be an integer in \[1, 100\]"),
        (dict(steps=101), r"steps must be an integer in \[1, 100\]"),
        (dict(refine_step=1000.0), r"refine_step must be a finite number >= 0 and <= 2"),
        (dict(refine_step=float("nan")), "refine_step must be a finite number"),
        (dict(eta=1.5), r"eta must be a number in \[0, 1\]"),
        (dict(sampler="euler"), "sampler must be 'ddpm' or 'ddim'"),
        (dict(scale=0.0), "scale must be a finite number > 0"),
        (dict(scale=float("inf")), "scale must be a finite number > 0"),
        (dict(scale=0.5), "scale applies to a mesh file"),
        (dict(batch_size=0), "batch_size must be an integer >= 1"),
        (dict(n_points=3), r"n_points must be an integer in \[16, 65536\]"),
        (dict(guidance_scale=-1.0), r"guidance_scale must be a number in \[0, 20\]"),
        (dict(candidates=16, settle=False), "they need settle on"),
        (dict(candidates=4, settle=True), r"candidates must be an integer >= n \(8\)"),
        (dict(n=100_000_000), "need about .* GiB of memory"),
    ],
)
def test_generate_refuses_bad_arguments(gen, kwargs, match):
    with pytest.raises(InferenceError, match=match):
        gen.generate("mug", TEXT, **kwargs)


@pytest.mark.parametrize(
    "text, match",
    [
        ("", "non-empty sentence"),
        ("   ", "non-empty sentence"),
        (["ok words", 3], "non-empty sentence"),
        ("?!... ---", "has no words"),
        ("a" * 5000, "5000 characters"),
    ],
)
def test_generate_refuses_bad_text(gen, text, match):
    with pytest.raises(InferenceError, match=match):
        gen.generate("mug", text)


def test_long_sentence_is_refused_by_the_check_and_warned_by_generate(gen):
    long = " ".join(["hold the mug by its handle with the thumb and index finger"] * 5)
    with pytest.raises(InferenceError, match="tokens; this model reads at most 40"):
        gen.check_sentence(long)
    gen._warned_long_text = False
    with pytest.warns(UserWarning, match="the rest is cut off"):
        gen.check_sentence(long, strict=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gen.check_sentence(TEXT)  # a sentence that fits says nothing
        gen.check_sentence(long + " again", strict=False)  # and the warning came once


def test_memory_check_names_the_largest_request(monkeypatch):
    monkeypatch.setattr(generator_module, "available_memory", lambda: 2 * 2**30)
    check_memory(1000)
    with pytest.raises(
        InferenceError,
        match=r"20000 grasps at once need about 5.9 GiB.*2.0 GiB is available: ask "
        r"for at most (\d+)",
    ) as err:
        check_memory(20000)
    fit = int(err.value.args[0].split("at most ")[1].split()[0])
    check_memory(fit)
    with pytest.raises(InferenceError):
        check_memory(fit + 100)
    monkeypatch.setattr(generator_module, "available_memory", lambda: None)
    check_memory(10**9)  # unknown memory: no refusal made up


@pytest.mark.parametrize("device", ["potato", "cuda:x", "", "gpu0"])
def test_unknown_device(device):
    with pytest.raises(InferenceError, match="is not a device"):
        Generator.from_pretrained(device=device)


def _damaged(
    tmp_path,
    edit=None,
    weights: bytes | None = None,  # type: ignore[no-untyped-def]
    text: str | None = None,
):
    folder = tmp_path / "model"
    folder.mkdir()
    doc = json.loads((PRETRAINED_DIR / "model.json").read_text())
    if edit is not None:
        edit(doc)
    (folder / "model.json").write_text(text if text is not None else json.dumps(doc))
    (folder / "qgc.safetensors").symlink_to(PRETRAINED_DIR / "qgc.safetensors")
    if weights is None:
        (folder / "idgc.safetensors").symlink_to(PRETRAINED_DIR / "idgc.safetensors")
    else:
        (folder / "idgc.safetensors").write_bytes(weights)
    return folder


@pytest.mark.parametrize(
    "damage, match",
    [
        (dict(weights=b""), "idgc.safetensors: the weights file is empty"),
        (dict(weights=b"\x08\x00\x00\x00\x00\x00\x00\x00{}garbage"), "idgc.safetensors: damaged weights file"),
        (dict(text="[1, 2]"), "model.json: expected a JSON object"),
        (dict(text='{"format"'), "model.json: not valid JSON"),
        (dict(text="\xff\xfe"), "model.json: not valid JSON|model.json: not UTF-8"),
        (dict(edit=lambda d: d["idgc"]["config"].update(width=64)), "weights do not fit the idgc model.*width 64"),
        (dict(edit=lambda d: d["qgc"]["config"].update(depth=7)), "qgc.safetensors: the weights do not fit"),
        (dict(edit=lambda d: d.update(hand=["shadow"])), "field 'hand' must name a hand"),
        (dict(edit=lambda d: d.update(hand="allegro")), "config is for hand 'shadow', got 'allegro'"),
        (dict(edit=lambda d: d["idgc"].update(weights=7)), "field 'idgc' must be an object"),
        (dict(edit=lambda d: d["idgc"]["config"].update(heads="four")), "the idgc config cannot build a model"),
    ],
)
def test_damaged_model_folder_is_one_error(tmp_path, damage, match):
    folder = _damaged(tmp_path, **damage)
    with pytest.raises(DexgysError, match=match) as err:
        Generator.from_pretrained(folder)
    assert "\n" not in str(err.value)
