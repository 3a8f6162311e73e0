"""FERL feature learning, subspace selection, the feature store (write, load, apply), and suggested starts."""

from __future__ import annotations

from ferlctl._lazy import lazy

__all__ = [
    "LearnOptions",
    "LoadedFeature",
    "StatesData",
    "TrainConfig",
    "apply_feature",
    "build_tuples",
    "learn_features",
    "load_feature",
    "load_features",
    "read_starts",
    "select_subspace_document",
    "select_subspaces",
    "suggest_starts",
    "train_ensemble",
    "write_features",
    "write_suggestion",
]
__getattr__ = lazy(
    __name__,
    {
        "LearnOptions": "options",
        "LoadedFeature": "store",
        "StatesData": "learn",
        "TrainConfig": "options",
        "apply_feature": "store",
        "build_tuples": "tuples",
        "learn_features": "learn",
        "load_feature": "store",
        "load_features": "store",
        "read_starts": "suggest",
        "select_subspace_document": "learn",
        "select_subspaces": "learn",
        "suggest_starts": "suggest",
        "train_ensemble": "trainer",
        "write_features": "store",
        "write_suggestion": "suggest",
    },
)
