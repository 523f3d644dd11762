"""Text encoders: MiniLM token features, padding mask, per-sentence cache, adapter-only checkpoints, CLIP errors."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import torch

from dexgys.models import text as tx
from dexgys.models.text import CLIP_VOCAB_SIZE, TextBackbone, TextEncoder, TextEncoderError, get_backbone

SENTENCES = ["grasp the mug by its handle with the whole hand", "hold the bottle", "pinch the knife blade"]


@pytest.fixture(scope="module")
def enc() -> TextEncoder:
    """One MiniLM encoder for the module (the backbone is shared anyway)."""
    torch.manual_seed(0)
    return TextEncoder("minilm", out_dim=64, max_tokens=40).load()


def n_tokens(sentence: str) -> int:
    """MiniLM tokens of a sentence, [CLS] and [SEP] included."""
    return len(get_backbone("minilm").tokenizer(sentence)["input_ids"])


def test_shapes_mask_and_zeroed_padding(enc: TextEncoder) -> None:
    out, mask = enc(SENTENCES)
    lengths = [n_tokens(s) for s in SENTENCES]
    assert out.shape == (3, max(lengths), 64) and out.dtype == torch.float32
    assert mask.dtype == torch.bool
    for row, n in zip(mask, lengths):
        assert row.tolist() == [False] * n + [True] * (max(lengths) - n)
    assert (out[mask] == 0).all()
    assert (out[~mask].abs().sum(-1) > 0).all()


def test_token_limit_caps_the_length() -> None:
    short = TextEncoder("minilm", out_dim=8, max_tokens=12)
    out, mask = short([" ".join(["grasp"] * 60), "hold it"])
    assert out.shape == (2, 12, 8) and not mask[0].any() and mask[1].sum() == 12 - n_tokens("hold it")
    assert TextEncoder("minilm", max_tokens=4000).max_tokens == 512  # MiniLM's position table


def test_features_differ_between_sentences_and_ignore_batch_partners(enc: TextEncoder) -> None:
    feats = get_backbone("minilm").token_features(["hold the mug", "hold the pan"], 40, torch.device("cpu"))
    assert feats[0].shape == feats[1].shape == (n_tokens("hold the mug"), 384)
    assert (feats[0] - feats[1]).abs().amax() > 0.1
    alone, _ = enc([SENTENCES[1]])
    together, _ = enc(SENTENCES)
    torch.testing.assert_close(together[1, : alone.shape[1]], alone[0])


def test_cache_runs_the_transformer_once_per_sentence(enc: TextEncoder, monkeypatch: pytest.MonkeyPatch) -> None:
    runs: list[list[str]] = []
    real = TextBackbone._run

    def counting(self: TextBackbone, sentences: list[str], max_length: int, device: torch.device):
        runs.append(sorted(sentences))
        return real(self, sentences, max_length, device)

    monkeypatch.setattr(TextBackbone, "_run", counting)
    enc.backbone.clear_cache()
    first, _ = enc(["lift the cup", "squeeze the lotion pump", "lift the cup"])
    assert runs == [["lift the cup", "squeeze the lotion pump"]]
    again, _ = enc(["squeeze the lotion pump", "lift the cup", "lift the cup"])
    assert len(runs) == 1
    torch.testing.assert_close(again[1], first[0], rtol=0, atol=0)  # hits read the same float16 copy as misses
    enc(["lift the cup", "open the scissors"])
    assert runs[1:] == [["open the scissors"]]
    monkeypatch.setattr(enc.backbone, "cache_size", 1)
    enc(["use the drill", "use the sprayer"])  # a one-entry cache keeps only the last sentence stored
    enc(["use the sprayer"])
    enc(["use the drill"])
    assert runs[2:] == [["use the drill", "use the sprayer"], ["use the drill"]]


def test_state_dict_holds_only_the_adapter(enc: TextEncoder) -> None:
    keys = list(enc.state_dict())
    assert keys and all(k.startswith("adapter.") for k in keys)
    assert sum(p.numel() for p in enc.parameters()) == sum(p.numel() for p in enc.adapter.parameters())
    torch.manual_seed(1)
    fresh = TextEncoder("minilm", out_dim=64)
    assert not torch.equal(fresh(SENTENCES)[0], enc(SENTENCES)[0])
    fresh.load_state_dict(enc.state_dict())
    torch.testing.assert_close(fresh(SENTENCES)[0], enc(SENTENCES)[0])
    assert fresh.backbone is enc.backbone  # one backbone per process


def test_backbone_frozen_and_always_eval(enc: TextEncoder) -> None:
    enc.train()
    backbone = enc.backbone
    assert not backbone.model.training and not any(p.requires_grad for p in backbone.model.parameters())
    backbone.clear_cache()
    a, _ = enc(["hand over the hammer"])
    backbone.clear_cache()
    b, _ = enc(["hand over the hammer"])
    torch.testing.assert_close(a, b)  # a backbone in train mode would apply dropout
    a.sum().backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in enc.adapter.parameters())
    enc.zero_grad()


def test_float64_and_device_follow_the_adapter(enc: TextEncoder) -> None:
    twin = TextEncoder("minilm", out_dim=64)
    twin.load_state_dict(enc.state_dict())
    twin.double()
    out, mask = twin(SENTENCES)
    assert out.dtype == torch.float64 and mask.device == out.device == twin.adapter[1].weight.device
    torch.testing.assert_close(out.float(), enc(SENTENCES)[0], rtol=1e-5, atol=1e-5)


def test_sentence_embedding_matches_sentence_transformers(enc: TextEncoder) -> None:
    from sentence_transformers import SentenceTransformer

    ref = SentenceTransformer(str(enc.model_dir), device="cpu").encode(SENTENCES, convert_to_tensor=True)
    emb = enc.sentence_embedding(SENTENCES)
    assert emb.shape == (3, 384)
    torch.testing.assert_close(emb.norm(dim=-1), torch.ones(3))
    torch.testing.assert_close(emb, ref.float(), rtol=1e-4, atol=1e-5)
    assert enc.sentence_embedding([]).shape == (0, 384)


def test_empty_batch_and_bad_inputs(enc: TextEncoder) -> None:
    out, mask = enc([])
    assert out.shape == (0, 0, 64) and mask.shape == (0, 0) and mask.dtype == torch.bool
    with pytest.raises(TypeError, match="one string"):
        enc("hold the mug")
    with pytest.raises(TypeError, match="str"):
        enc(["hold the mug", 3])  # type: ignore[list-item]
    with pytest.raises(ValueError, match=r"'bert'.*minilm.*clip"):
        TextEncoder("bert")


# --- CLIP: no real weights exist offline; a tiny random CLIP text tower with a full-size vocabulary stands in.


def _bytes_to_unicode() -> list[str]:
    """The 256 printable stand-ins of byte-level BPE (GPT-2 / CLIP)."""
    keep = list(range(ord("!"), ord("~") + 1)) + list(range(ord("¡"), ord("¬") + 1)) + list(range(ord("®"), 256))
    extra = iter(range(256, 512))
    return [chr(b) if b in keep else chr(next(extra)) for b in range(256)]


def _write_tokenizer(folder: Path, size: int) -> None:
    base = _bytes_to_unicode()
    tokens = (base + [b + "</w>" for b in base])[: max(0, size - 2)]
    tokens += [f"zz{i}</w>" for i in range(size - 2 - len(tokens))] + ["<|startoftext|>", "<|endoftext|>"]
    (folder / "vocab.json").write_text(json.dumps({t: i for i, t in enumerate(tokens)}))
    (folder / "merges.txt").write_text("#version: 0.2\n")


@pytest.fixture(scope="module")
def fake_clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A saved CLIP text tower (1 layer, 32-d, random) with a 49408-token byte-level vocabulary."""
    from transformers import CLIPTextConfig, CLIPTextModel

    folder = tmp_path_factory.mktemp("clip_text")
    torch.manual_seed(0)
    cfg = CLIPTextConfig(
        vocab_size=CLIP_VOCAB_SIZE,
        hidden_size=32,
        intermediate_size=64,
        num_hidden_layers=1,
        num_attention_heads=2,
        max_position_embeddings=77,
    )
    CLIPTextModel(cfg).save_pretrained(folder)
    _write_tokenizer(folder, CLIP_VOCAB_SIZE)
    return folder


def test_clip_backend_end_to_end_with_a_stand_in(fake_clip: Path) -> None:
    enc = TextEncoder("clip", out_dim=16, max_tokens=100, model_dir=fake_clip)
    assert ("clip", str(fake_clip.resolve())) not in tx._BACKBONES  # lazy: nothing loaded yet
    assert enc.backbone_dim == 32 and enc.max_tokens == 77
    out, mask = enc(["grasp the mug", "hi"])
    assert ("clip", str(fake_clip.resolve())) in tx._BACKBONES
    assert out.shape == (2, mask.shape[1], 16) and mask[1].any() and not mask[0].any()
    assert enc.sentence_embedding(["grasp the mug"]).shape == (1, 32)


def test_clip_without_a_folder_says_where_weights_go(tmp_path: Path) -> None:
    with pytest.raises(TextEncoderError, match="config.json.*model.safetensors"):
        TextEncoder("clip")
    with pytest.raises(TextEncoderError, match="is not a folder"):
        TextEncoder("clip", model_dir=tmp_path / "nowhere")
    with pytest.raises(TextEncoderError, match=r"lacks config\.json.*tokenizer files"):
        TextEncoder("clip", model_dir=tmp_path)


def test_clip_tiny_vocabulary_is_an_error(fake_clip: Path, tmp_path: Path) -> None:
    for name in ("config.json", "model.safetensors"):
        shutil.copy(fake_clip / name, tmp_path / name)
    _write_tokenizer(tmp_path, 2)  # what an offline CLIPTokenizer silently makes of unreadable files
    enc = TextEncoder("clip", model_dir=tmp_path)  # files are there: construction succeeds
    with pytest.raises(TextEncoderError, match=rf"{tmp_path.name}.* 2 tokens.*{CLIP_VOCAB_SIZE}"):
        enc(["grasp the mug"])
    assert ("clip", str(tmp_path.resolve())) not in tx._BACKBONES


def test_loading_minilm_draws_no_progress_bar(capfd):
    from transformers.utils import logging as hf_logging

    from dexgys.models.text import _load, default_model_dir

    _load("minilm", default_model_dir("minilm"))
    assert "Loading weights" not in capfd.readouterr().err
    assert hf_logging.is_progress_bar_enabled()  # the caller's setting is restored
