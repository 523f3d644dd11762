"""The feature networks of the dexgys FID / P-FID: a small PointNet on clouds and a small CNN on renders.

Both classify the object category (18) and the grasp intent (4 OakInk action ids) of a hand + object grasp, and
regress its joint angles as an auxiliary target; the penultimate layer (256-d, before its activation) is the
feature the Frechet distances are taken of. Their weights
are trained by `scripts/train_feature_nets.py` and shipped in `dexgys/pretrained/features/` (MODEL_CARD.md there).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file, save_file
from torch import Tensor, nn

FEATURES_DIR = Path(__file__).resolve().parents[1] / "pretrained" / "features"
CONFIG_FILE = "features.json"
POINTNET_FILE = "pointnet.safetensors"
CNN_FILE = "cnn.safetensors"
FORMAT = "dexgys-feature-nets"
INTENTS = ("0001", "0002", "0003", "0004")  # OakInk action ids: use, hold, lift up, hand over
FEATURE_DIM = 256
POINT_CHUNK = 16  # clouds per pass through the per-point MLP


class CloudPointNet(nn.Module):
    """PointNet (shared per-point MLP, max-pool, MLP) on [B, N, 4] clouds; `features` is the penultimate layer.

    The per-point MLP has no normalisation layers: on 2048 points per cloud they cost more than the matrix
    products on a CPU, and the inputs are already normalised (unit sphere, 0 / 1 flag).
    """

    def __init__(
        self,
        n_categories: int,
        n_intents: int,
        widths: tuple[int, ...] = (32, 64, 128),
        feature_dim: int = FEATURE_DIM,
        in_channels: int = 4,
        hidden: int = 256,
        dropout: float = 0.3,
        n_joints: int = 0,
    ) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        c = in_channels
        for i, w in enumerate(widths):
            layers.append(nn.Linear(c, w))
            # No activation after the last layer: the max-pool then keeps signed evidence.
            if i < len(widths) - 1:
                layers.append(nn.ReLU())
            c = w
        self.point_mlp = nn.Sequential(*layers)
        self.global_mlp = nn.Sequential(
            nn.Linear(c, hidden, bias=False), nn.BatchNorm1d(hidden), nn.ReLU(), nn.Linear(hidden, feature_dim)
        )
        self.heads = _Heads(feature_dim, n_categories, n_intents, dropout, n_joints)

    def features(self, cloud: Tensor) -> Tensor:
        """Feature [B, feature_dim] of clouds [B, N, 4] (xyz in the unit sphere, part flag)."""
        # Per-point activations of a few clouds at a time stay in cache: about 3x faster on a CPU than all at once.
        pooled = torch.cat([self.point_mlp(c).amax(dim=1) for c in cloud.split(POINT_CHUNK)])
        return self.global_mlp(pooled)

    def forward(self, cloud: Tensor) -> tuple[Tensor, ...]:
        """Category and intent logits (and standardised joint angles, if it has that head) of clouds [B, N, 4]."""
        return self.heads(self.features(cloud))


class RenderCNN(nn.Module):
    """CNN (strided 3 x 3 convolutions, global average pool, linear) on [B, C, R, R] renders; `features` as above."""

    def __init__(
        self,
        n_categories: int,
        n_intents: int,
        widths: tuple[int, ...] = (32, 64, 128, 256),
        feature_dim: int = FEATURE_DIM,
        in_channels: int = 6,
        dropout: float = 0.3,
        n_joints: int = 0,
    ) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        c = in_channels
        for w in widths:
            layers += [nn.Conv2d(c, w, 3, stride=2, padding=1, bias=False), nn.BatchNorm2d(w), nn.ReLU()]
            c = w
        self.conv = nn.Sequential(*layers)
        self.fc = nn.Linear(c, feature_dim)
        self.heads = _Heads(feature_dim, n_categories, n_intents, dropout, n_joints)

    def features(self, image: Tensor) -> Tensor:
        """Feature [B, feature_dim] of renders [B, C, R, R]."""
        return self.fc(self.conv(image).mean(dim=(2, 3)))

    def forward(self, image: Tensor) -> tuple[Tensor, ...]:
        """Category and intent logits (and standardised joint angles, if it has that head) of renders [B, C, R, R]."""
        return self.heads(self.features(image))


class _Heads(nn.Module):
    """Linear read-outs of the activated feature: category and intent logits, and (n_joints > 0) joint angles.

    The joint read-out is an auxiliary training target, so that the feature depends on the fingers too: category
    and intent can largely be told from the object and the hand's placement alone.
    """

    def __init__(self, feature_dim: int, n_categories: int, n_intents: int, dropout: float, n_joints: int) -> None:
        super().__init__()
        self.drop = nn.Sequential(nn.ReLU(), nn.Dropout(dropout))
        self.category = nn.Linear(feature_dim, n_categories)
        self.intent = nn.Linear(feature_dim, n_intents)
        self.joints = nn.Linear(feature_dim, n_joints) if n_joints > 0 else None

    def forward(self, feat: Tensor) -> tuple[Tensor, ...]:
        h = self.drop(feat)
        out = (self.category(h), self.intent(h))
        return out if self.joints is None else (*out, self.joints(h))


@dataclass
class FeatureNets:
    """The two feature networks plus their configuration (label vocabularies, architectures, training record)."""

    pointnet: CloudPointNet
    cnn: RenderCNN
    config: dict[str, Any] = field(default_factory=dict)
    weights_id: str = ""  # first 12 hex digits of the SHA-256 of the weight files ("" before saving / loading)

    @property
    def categories(self) -> list[str]:
        """Category names in the order of the category head."""
        return list(self.config["categories"])

    def eval(self) -> FeatureNets:
        """Both networks in inference mode (batch-norm running statistics, no dropout); returns self."""
        self.pointnet.eval()
        self.cnn.eval()
        return self


def build_feature_nets(
    categories: list[str],
    intents: tuple[str, ...] = INTENTS,
    pointnet: dict[str, Any] | None = None,
    cnn: dict[str, Any] | None = None,
    **config: Any,
) -> FeatureNets:
    """Freshly initialised networks for these label vocabularies (architecture overrides in `pointnet` / `cnn`)."""
    pn_kw, cnn_kw = dict(pointnet or {}), dict(cnn or {})
    for kw in (pn_kw, cnn_kw):
        if "widths" in kw:
            kw["widths"] = tuple(kw["widths"])
    cfg = {
        "format": FORMAT,
        "version": 1,
        "categories": list(categories),
        "intents": list(intents),
        "pointnet": pn_kw,
        "cnn": cnn_kw,
        **config,
    }
    return FeatureNets(
        CloudPointNet(len(categories), len(intents), **pn_kw), RenderCNN(len(categories), len(intents), **cnn_kw), cfg
    )


def save_feature_nets(nets: FeatureNets, folder: str | Path) -> Path:
    """Write the weights (float32 safetensors) and features.json into `folder`; returns the folder."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    for net, name in ((nets.pointnet, POINTNET_FILE), (nets.cnn, CNN_FILE)):
        state = {
            k: v.detach().to(torch.float32).contiguous() if v.is_floating_point() else v.detach().contiguous()
            for k, v in net.state_dict().items()
        }
        save_file(state, str(out / name), metadata={"format": FORMAT})
        # safetensors writes owner-only files; shipped package data must be readable by everyone.
        (out / name).chmod(0o644)
    (out / CONFIG_FILE).write_text(json.dumps(nets.config, indent=1) + "\n")
    return out


def load_feature_nets(folder: str | Path | None = None) -> FeatureNets:
    """The feature networks stored in `folder` (None: the ones shipped in dexgys/pretrained/features), in eval mode."""
    return _load(str(Path(folder).resolve()) if folder is not None else str(FEATURES_DIR))


@lru_cache(maxsize=4)
def _load(folder: str) -> FeatureNets:
    root = Path(folder)
    cfg_path = root / CONFIG_FILE
    if not cfg_path.is_file():
        raise FileNotFoundError(
            f"no feature networks in {root} ({CONFIG_FILE} missing); train them with scripts/train_feature_nets.py"
        )
    cfg = json.loads(cfg_path.read_text())
    if cfg.get("format") != FORMAT:
        raise ValueError(f"{cfg_path}: format {cfg.get('format')!r}, expected {FORMAT!r}")
    extra = {k: v for k, v in cfg.items() if k not in ("format", "version", "categories", "intents", "pointnet", "cnn")}
    nets = build_feature_nets(cfg["categories"], tuple(cfg["intents"]), cfg["pointnet"], cfg["cnn"], **extra)
    digest = hashlib.sha256()
    for net, name in ((nets.pointnet, POINTNET_FILE), (nets.cnn, CNN_FILE)):
        digest.update((root / name).read_bytes())
        state = load_file(str(root / name))
        net.load_state_dict({k: v.to(torch.float32) if v.is_floating_point() else v for k, v in state.items()})
    for p in (*nets.pointnet.parameters(), *nets.cnn.parameters()):
        p.requires_grad_(False)
    # Which weights made a number: distances are comparable only between runs with the same id.
    nets.weights_id = digest.hexdigest()[:12]
    return nets.eval()
