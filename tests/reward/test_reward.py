"""REWARD.json: terms, ranges, round trip, schema, the per-state cost, and one-line errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import jsonschema
import numpy as np
import pytest
import torch
from referencing import Registry, Resource

from ferlctl.errors import ArtefactError, UsageError
from ferlctl.features import load_feature
from ferlctl.groundtruth import resolve
from ferlctl.kinematics.layout import RawStateBuilder
from ferlctl.kinematics.model import RobotModel
from ferlctl.reward.cost import build_cost
from ferlctl.reward.terms import AUTHORS_RANGES, make_reward, make_term, read_reward, write_reward
from ferlctl.scene import load_scene
from tests.conftest import SCHEMAS
from tests.reward.make_feature import LAPTOP_SCENE, make_feature


@pytest.fixture(scope="module")
def features(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A FEATURE_DIR and an ensemble folder of two seeds."""
    tmp = tmp_path_factory.mktemp("features")
    single = make_feature(tmp / "laptop", 0)
    for seed in (1, 2):
        make_feature(tmp / "ensemble" / f"seed-{seed}", seed)
    return single, tmp / "ensemble"


def random_states(objects: dict[str, tuple[float, float, float]], count: int = 64) -> tuple[torch.Tensor, object]:
    builder = RawStateBuilder(RobotModel.load(), list(objects))
    q = torch.as_tensor(np.random.default_rng(0).uniform(0, 2 * np.pi, (count, 7)))
    return builder(q, torch.tensor([objects[n] for n in objects], dtype=torch.float64)), builder.layout


def test_terms_take_the_authors_ranges_and_round_trip(features: tuple[Path, Path], tmp_path: Path) -> None:
    single, ensemble = features
    terms = [
        make_term("coffee", 0),
        make_term("table", 10),
        make_term(str(single), 10, name="learned"),
        make_term(str(ensemble), 2.5),
        make_term("efficiency", 1),
    ]
    assert [t.range for t in terms] == [1.0, 0.98, 1.0, 1.0, 0.22]
    assert [t.kind for t in terms] == ["ground_truth", "ground_truth", "feature", "ensemble", "efficiency"]
    assert make_term("between_objects", 1).range == AUTHORS_RANGES["between_objects"] == 0.2
    reward = make_reward(terms)
    path = tmp_path / "out" / "REWARD.json"
    write_reward(path, reward)
    doc = json.loads(path.read_text())
    assert not Path(doc["terms"][2]["path"]).is_absolute()  # relative to the file: the folder can move
    registry = Registry().with_resources(
        (json.loads(p.read_text())["$id"], Resource.from_contents(json.loads(p.read_text())))
        for p in SCHEMAS.glob("*.schema.json")
    )
    jsonschema.Draft202012Validator(
        json.loads((SCHEMAS / "reward.schema.json").read_text()), registry=registry
    ).validate(doc)
    back = read_reward(path)
    assert [(t.name, t.kind, t.weight, t.range, t.feature) for t in back.terms] == [
        (t.name, t.kind, t.weight, t.range, t.feature) for t in terms
    ]
    assert [t.path.resolve() if t.path else None for t in back.terms] == [
        t.path.resolve() if t.path else None for t in terms
    ]
    assert {i["path"] for i in back.provenance["inputs"]} == {str(single), str(ensemble)}


def test_cost_is_the_weighted_sum_of_normalised_features(features: tuple[Path, Path]) -> None:
    single, ensemble = features
    objects = load_scene(LAPTOP_SCENE).objects
    states, layout = random_states(objects)
    reward = make_reward(
        [
            make_term("table", 10),
            make_term("laptop", 3),
            make_term(str(single), 2, name="learned"),
            make_term(str(ensemble), 4, name="ensemble"),
        ]
    )
    cost = build_cost(reward, layout, dtype=torch.float64)
    learned = load_feature(single)
    members = [load_feature(ensemble / f"seed-{s}") for s in (1, 2)]

    def value(feature: object) -> torch.Tensor:
        index = [layout.columns.index(c) for c in feature.columns]  # type: ignore[attr-defined]
        return feature.module(states[:, index]).double()  # type: ignore[attr-defined]

    expected = (
        10 * resolve("table")(states, layout) / 0.98
        + 3 * resolve("laptop")(states, layout) / 0.3
        + 2 * value(learned)
        + 4 * (value(members[0]) + value(members[1])) / 2
    )
    torch.testing.assert_close(cost(states), expected, rtol=1e-5, atol=1e-4)  # the module runs in float32
    assert cost.state_names == ["table", "laptop", "learned", "ensemble"]


def test_bad_rewards_fail_with_one_line_naming_the_problem(features: tuple[Path, Path], tmp_path: Path) -> None:
    single, _ = features
    with pytest.raises(UsageError, match=r"'coffee'.*weight nan is not finite"):
        make_term("coffee", math.nan)
    with pytest.raises(UsageError, match="no feature folder"):
        make_term("nonsense", 1)
    with pytest.raises(UsageError, match="used twice"):
        make_reward([make_term("table", 1), make_term("table", 2)])
    path = tmp_path / "REWARD.json"
    write_reward(path, make_reward([make_term("table", 1), make_term(str(single), 1, name="learned")]))
    doc = json.loads(path.read_text())
    path.write_text(json.dumps({**doc, "terms": [doc["terms"][0], {**doc["terms"][1], "weight": math.inf}]}))
    with pytest.raises(ArtefactError, match=r"REWARD.json: terms\[1\].weight: expected a finite number, got Infinity"):
        read_reward(path)
    doc["terms"][1]["path"] = "missing-folder"
    path.write_text(json.dumps(doc))
    with pytest.raises(ArtefactError, match=r"term 'learned': feature folder .*missing-folder does not exist"):
        read_reward(path)
    no_laptop = {"human": (-0.2, -0.5, 0.6)}
    _, layout = random_states(no_laptop, 2)
    with pytest.raises(ArtefactError, match="term 'laptop' needs laptop, which the scene lacks \\(objects: human\\)"):
        build_cost(make_reward([make_term("laptop", 1)]), layout)
    with pytest.raises(ArtefactError, match="needs object\\(s\\) laptop, which the scene's raw state lacks"):
        build_cost(make_reward([make_term(str(single), 1)]), layout)
    for err in (UsageError, ArtefactError):
        assert "--" not in str(err)


def test_an_ensemble_whose_members_chose_different_subspaces_is_the_mean_of_all(tmp_path: Path) -> None:
    ensemble = tmp_path / "mixed"
    chosen = {0: ("positions",), 1: ("ee_position",), 2: ("positions",)}  # as selection may choose per seed
    for seed, subspace in chosen.items():
        make_feature(ensemble / f"seed-{seed}", seed, subspace=subspace)
    states, layout = random_states(load_scene(LAPTOP_SCENE).objects)
    cost = build_cost(make_reward([make_term(str(ensemble), 3, name="mixed")]), layout, dtype=torch.float64)
    members = [load_feature(ensemble / f"seed-{s}") for s in chosen]
    assert len({tuple(m.columns) for m in members}) == 2
    values = [m.module(states[:, [layout.columns.index(c) for c in m.columns]]).double() for m in members]
    torch.testing.assert_close(cost(states), 3 * sum(values) / 3, rtol=1e-5, atol=1e-4)
    states.requires_grad_(True)
    cost(states).sum().backward()  # differentiable in the states, for the planner
    assert states.grad is not None
    assert bool(states.grad.abs().sum() > 0)


class _CountedName(str):
    """A term name that counts how often it is compared for equality."""

    compared = 0
    __hash__ = str.__hash__

    def __eq__(self, other: object) -> bool:
        _CountedName.compared += 1
        return str.__eq__(self, other)


def test_reading_a_reward_of_thousands_of_terms_compares_names_linearly(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    count = 3000
    write_reward(tmp_path / "REWARD.json", make_reward([make_term("table", 1.0, name=f"t{i}") for i in range(count)]))
    import dataclasses

    from ferlctl.reward import terms

    read_term = terms._read_term

    def counted(raw: object, path: Path, index: int) -> terms.Term:
        return dataclasses.replace(read_term(raw, path, index), name=_CountedName(raw["name"]))  # type: ignore[index]

    monkeypatch.setattr(terms, "_read_term", counted)
    _CountedName.compared = 0
    reward = read_reward(tmp_path / "REWARD.json")
    assert len(reward.terms) == count
    assert _CountedName.compared < 10 * count  # a names.count() per name would compare count^2 = 9e6 times
    doc = json.loads((tmp_path / "REWARD.json").read_text())
    doc["terms"].append(dict(doc["terms"][5]))
    (tmp_path / "twice.json").write_text(json.dumps(doc))
    with pytest.raises(ArtefactError, match="term name 't5' is used twice"):
        read_reward(tmp_path / "twice.json")
