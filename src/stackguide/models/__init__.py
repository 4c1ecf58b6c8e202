"""Learners of the follower's feedback dynamics behind one interface (``FollowerModel``)."""

from __future__ import annotations

from pathlib import Path

from stackguide.models.base import (
    FitResult,
    FollowerModel,
    LinearLift,
    ModelFileError,
    ModelHeader,
    model_folders,
    read_header,
    read_model,
)
from stackguide.models.dmd import DMD
from stackguide.models.edmdc import EDMDc
from stackguide.models.koopman import Koopman, KoopmanPaper
from stackguide.models.nn import NN

REGISTRY: dict[str, type[FollowerModel]] = {
    cls.learner: cls for cls in (Koopman, KoopmanPaper, NN, DMD, EDMDc)}


def create(learner: str, config: dict) -> FollowerModel:
    """A new, untrained model of the named learner."""
    if learner not in REGISTRY:
        raise ValueError(f"unknown learner {learner!r}, expected one of {sorted(REGISTRY)}")
    return REGISTRY[learner](config)


def load(folder: str | Path) -> FollowerModel:
    """Open any saved model (see ``stackguide.models.base``)."""
    return read_model(folder, REGISTRY)


def header(folder: str | Path) -> ModelHeader:
    """The checked model.json of a saved model, without its tensors."""
    return read_header(folder, REGISTRY)


__all__ = ["REGISTRY", "FitResult", "FollowerModel", "LinearLift", "ModelFileError",
           "ModelHeader", "create", "header", "load", "model_folders"]
