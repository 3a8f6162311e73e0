"""FERL feature learning, subspace selection, and the feature store (write, load, apply)."""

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
    "select_subspace_document",
    "select_subspaces",
    "train_ensemble",
    "write_features",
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
        "select_subspace_document": "learn",
        "select_subspaces": "learn",
        "train_ensemble": "trainer",
        "write_features": "store",
    },
)
