"""Inference: grasps from an object and a sentence with a trained (exported) DexGYSGrasp model."""

from dexgys.inference.generator import PRETRAINED_DIR, Generator, GraspResult, InferenceError

__all__ = ["PRETRAINED_DIR", "Generator", "GraspResult", "InferenceError"]
