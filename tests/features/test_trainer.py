"""The stacked trainer: Eq. 3, hand-written gradients, Adam, determinism, label bonuses."""

from __future__ import annotations

import os
import signal
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from ferlctl import runtime
from ferlctl.errors import FeatureError, FerlError
from ferlctl.features import TrainConfig, steps, trainer
from ferlctl.features.network import Architecture, FeatureModule, forward_raw, init_member
from ferlctl.features.trainer import (
    MemberData,
    epoch_batches,
    ferl_loss,
    stacked_gradients,
    train_ensemble,
)
from ferlctl.features.tuples import TraceSpec, build_tuples
from tests.conftest import run_cli
from tests.features.helpers import line_states, phi_at, specs_of


def test_loss_is_equation_3() -> None:
    """ferl_loss equals -sum y log P + (1-y) log(1-P) with P = e^phi / (e^phi + e^phi'), per tuple."""
    rng = np.random.default_rng(0)
    x = rng.normal(size=(9, 4))
    tuples = build_tuples(specs_of([4, 5]), "decreasing", repeat=1, weight=1.0)
    params = init_member(Architecture(4, 2, 8), 3, torch.float64)
    phi = forward_raw(params, torch.as_tensor(x)).numpy()
    p = np.exp(phi[tuples.a]) / (np.exp(phi[tuples.a]) + np.exp(phi[tuples.b]))
    direct = -(tuples.y * np.log(p) + (1 - tuples.y) * np.log(1 - p)).sum() / len(tuples)
    assert ferl_loss(x, params, tuples, np.arange(9)) == pytest.approx(direct, rel=1e-10)


def test_hand_written_gradients_equal_autograd() -> None:
    arch = Architecture(5, 3, 7)
    gen = torch.Generator().manual_seed(1)
    x = torch.randn(2, 8, 5, generator=gen, dtype=torch.float64)
    y, w = torch.rand(2, 4, generator=gen, dtype=torch.float64), torch.rand(2, 4, generator=gen, dtype=torch.float64)
    ba, bb = torch.rand(2, 4, generator=gen, dtype=torch.float64), torch.rand(2, 4, generator=gen, dtype=torch.float64)
    members = [init_member(arch, e, torch.float64) for e in range(2)]
    params = [torch.stack([m[i] for m in members]) for i in range(len(members[0]))]
    grads = stacked_gradients(params, x, torch.stack([y, 1 - y], 1), torch.stack([w, w], 1), torch.stack([ba, bb], 1))
    for e in range(2):
        leaf = [p.clone().requires_grad_(True) for p in members[e]]
        f = forward_raw(leaf, x[e])
        delta = (f[:4] - ba[e]) - (f[4:] - bb[e])
        (torch.nn.functional.binary_cross_entropy_with_logits(delta, y[e], weight=w[e], reduction="sum")).backward()
        for got, want in zip(grads, leaf, strict=True):
            assert torch.allclose(got[e].view_as(want), want.grad, atol=1e-12)


def test_trainer_equals_torch_adam_with_autograd() -> None:
    """Two epochs of the trainer = nn-free autograd + torch.optim.Adam on the same shuffled batches."""
    rng = np.random.default_rng(4)
    x = rng.normal(size=(12, 3)).astype(np.float32)
    tuples = build_tuples(specs_of([5, 4, 3]), "increasing")
    config = TrainConfig(layers=2, units=8, epochs=2, batch=7)
    trained = train_ensemble(x, [MemberData(11, tuples, np.arange(12))], config)[0]
    params = [p.clone().requires_grad_(True) for p in init_member(Architecture(3, 2, 8), 11)]
    optimiser = torch.optim.Adam(params, lr=config.lr, weight_decay=config.weight_decay)
    shuffles = np.random.default_rng(11)
    states = torch.as_tensor(x)
    torch.set_flush_denormal(True)
    try:
        for _ in range(config.epochs):
            batches = epoch_batches([MemberData(11, tuples, np.arange(12))], [shuffles], config.batch)
            for idx, y, w, on in zip(
                batches["idx"][:, 0], batches["y"][:, 0], batches["w"][:, 0], batches["active"][:, 0], strict=True
            ):
                assert on
                f = forward_raw(params, states[idx])
                delta = f[: config.batch] - f[config.batch :]
                loss = torch.nn.functional.binary_cross_entropy_with_logits(delta, y[0], weight=w[0], reduction="sum")
                optimiser.zero_grad()
                loss.backward()
                optimiser.step()
    finally:
        torch.set_flush_denormal(False)
    for got, want in zip(trained.params, params, strict=True):
        assert torch.allclose(got, want.detach(), atol=2e-6)


def test_same_seed_same_weights_and_ensemble_members_equal_solo_runs() -> None:
    rng = np.random.default_rng(2)
    x = rng.normal(size=(40, 6)).astype(np.float32)
    big = build_tuples(specs_of([10, 10, 10, 10]), "increasing")
    small = build_tuples(specs_of([10, 10]), "increasing")
    config = TrainConfig(epochs=3, units=16)
    solo = train_ensemble(x, [MemberData(5, small, np.arange(20))], config)[0]
    again = train_ensemble(x, [MemberData(5, small, np.arange(20))], config)[0]
    mixed = train_ensemble(x, [MemberData(1, big, np.arange(40)), MemberData(5, small, np.arange(20))], config)
    for a, b, c in zip(solo.params, again.params, mixed[1].params, strict=True):
        assert torch.equal(a, b)
        assert torch.equal(a, c)
    assert solo.losses == mixed[1].losses


def test_members_of_a_large_ensemble_on_the_same_tuples_equal_solo_runs() -> None:
    """Nine members on one tuple set: every step updates all of them at once, as one batch of kernels."""
    rng = np.random.default_rng(2)
    x = rng.normal(size=(40, 6)).astype(np.float32)
    tuples = build_tuples(specs_of([10, 10, 10, 10]), "increasing")
    config = TrainConfig(epochs=20, units=16)
    seeds = [5, *range(100, 108)]
    ensemble = train_ensemble(x, [MemberData(s, tuples, np.arange(40)) for s in seeds], config)
    for e in (0, 4):
        solo = train_ensemble(x, [MemberData(seeds[e], tuples, np.arange(40))], config)[0]
        assert all(torch.equal(a, b) for a, b in zip(solo.params, ensemble[e].params, strict=True))


def _mixed_members() -> tuple[list[np.ndarray], list[MemberData]]:
    """Members on three state matrices of widths 2, 6 and 2 (two matrices of one width), and shorter epochs."""
    rng = np.random.default_rng(5)
    inputs = [rng.normal(size=(40, width)).astype(np.float32) for width in (2, 6, 2)]
    big = build_tuples(specs_of([10, 10, 10, 10]), "increasing")
    small = build_tuples(specs_of([10, 10]), "increasing")
    members = [
        MemberData(1, big, np.arange(40), source=1),
        MemberData(2, small, np.arange(20), source=0, epochs=2),
        MemberData(3, big, np.arange(40), source=2),
        MemberData(4, small, np.arange(20), source=1, epochs=3),
        MemberData(5, big, np.arange(40), source=0),
    ]
    return inputs, members


def test_members_of_several_input_widths_and_epochs_in_one_run_equal_solo_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    """Selection's candidates (and the trace check beside a feature) train as one run: every member is still
    its own training, bit for bit, in this process and split over forked workers."""
    inputs, members = _mixed_members()
    config = TrainConfig(epochs=4, units=16)
    together = train_ensemble(inputs, members, config)
    for member, trained in zip(members, together, strict=True):
        solo_config = TrainConfig(epochs=member.epochs or config.epochs, units=16)
        (solo,) = train_ensemble(inputs[member.source], [replace(member, source=0, epochs=None)], solo_config)
        assert trained.params[0].shape == (inputs[member.source].shape[1], 16)
        assert all(torch.equal(a, b) for a, b in zip(solo.params, trained.params, strict=True))
        assert (solo.losses, solo.minimum, solo.maximum) == (trained.losses, trained.minimum, trained.maximum)
    monkeypatch.setattr(runtime, "_workers", 2)
    progress = _Count()
    split = train_ensemble(inputs, members, config, progress)
    assert progress.done == config.epochs
    for a, b in zip(together, split, strict=True):
        assert all(torch.equal(p, q) for p, q in zip(a.params, b.params, strict=True))
        assert a.losses == b.losses


class _Count:
    def __init__(self) -> None:
        self.done = 0

    def start(self, label: str, total: int) -> None:
        """Unused."""

    def advance(self, count: int = 1) -> None:
        self.done += count


def _five_members() -> tuple[np.ndarray, list[MemberData]]:
    rng = np.random.default_rng(3)
    x = rng.normal(size=(60, 5)).astype(np.float32)
    lengths = ([10, 10, 10], [10, 10, 10, 10, 10, 10], [10, 10], [10, 10, 10, 10], [10, 10, 10, 10, 10])
    starts = [0, 0, 20, 10, 0]
    members = []
    for seed, (start, sizes) in enumerate(zip(starts, lengths, strict=True)):
        specs = [TraceSpec(t.rows + start) for t in specs_of(sizes)]
        members.append(MemberData(seed, build_tuples(specs, "increasing"), np.arange(start, start + sum(sizes))))
    return x, members


def test_worker_processes_train_the_same_members(monkeypatch: pytest.MonkeyPatch) -> None:
    """Two forked workers give every member bit for bit as one process does, and report every epoch."""
    x, members = _five_members()
    config = TrainConfig(epochs=4, units=16)
    alone = train_ensemble(x, members, config)
    monkeypatch.setattr(runtime, "_workers", 2)
    progress = _Count()
    split = train_ensemble(x, members, config, progress)
    assert progress.done == config.epochs
    for a, b in zip(alone, split, strict=True):
        assert a.seed == b.seed
        assert all(torch.equal(p, q) for p, q in zip(a.params, b.params, strict=True))
        assert (a.losses, a.minimum, a.maximum, a.degenerate) == (b.losses, b.minimum, b.maximum, b.degenerate)


def test_a_worker_that_dies_or_fails_is_one_error(monkeypatch: pytest.MonkeyPatch) -> None:
    x, members = _five_members()
    monkeypatch.setattr(runtime, "_workers", 2)
    parent = os.getpid()
    train = trainer._train_flushed

    def dying(*args: object) -> object:
        if os.getpid() != parent and 0 in [m.seed for m in args[1]]:  # type: ignore[attr-defined]
            os.kill(os.getpid(), signal.SIGKILL)
        return train(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(trainer, "_train_flushed", dying)
    with pytest.raises(
        FerlError, match=r"^training worker \d of 2 \(seeds [0-9, ]+\) died before finishing \(killed by SIGKILL\)$"
    ):
        train_ensemble(x, members, TrainConfig(epochs=2, units=8))

    def failing(*args: object) -> object:
        raise FeatureError("the states hold no finite values")

    monkeypatch.setattr(trainer, "_train_flushed", failing)
    with pytest.raises(FeatureError, match=r"^the states hold no finite values$"):
        train_ensemble(x, members, TrainConfig(epochs=2, units=8))


def test_end_labels_enter_as_bonus(tmp_path: Path) -> None:
    """A trace that stops half-way and says so (end label 0.5) ends near 0.5, not at the others' 1."""
    full = [np.linspace(0, 1, 12) + 0.01 * k for k in range(4)]
    half = np.linspace(0.02, 0.5, 7)
    out = {}
    for name, label in (("plain", None), ("labelled", 0.5)):
        states = line_states(tmp_path, [*full, half], [(None, None)] * 4 + [(None, label)])
        result = run_cli("learn-feature", states, "--subspace", "positions", "--epochs", "60", "-o", tmp_path / name)
        assert result.code == 0, result.stderr
        out[name] = phi_at(tmp_path / name, 0.5)
    assert out["labelled"] < out["plain"] - 0.15
    assert abs(out["labelled"] - 0.5) < 0.2


def test_compiled_steps_equal_the_same_functions_run_as_python(monkeypatch: pytest.MonkeyPatch) -> None:
    """The step runs as TorchScript; where TorchScript is unavailable, the same functions run as Python and
    give every member bit for bit (several widths, members sitting out, a padded first layer)."""
    assert isinstance(steps.compiled().run, torch.jit.ScriptFunction)
    inputs, members = _mixed_members()
    for units in (16, 5):  # 5: the first layer's rows are padded (widths 2 and 6), its gradients copied in
        config = TrainConfig(epochs=3, units=units)
        scripted = train_ensemble(inputs, members, config)
        monkeypatch.setattr(steps, "compiled", lambda: SimpleNamespace(gradients=steps._gradients, run=steps._run))
        python = train_ensemble(inputs, members, config)
        monkeypatch.undo()
        for a, b in zip(scripted, python, strict=True):
            assert all(torch.equal(p, q) for p, q in zip(a.params, b.params, strict=True))
            assert a.losses == b.losses
        assert not torch.equal(scripted[0].params[0], init_member(Architecture(6, 2, units), 1)[0])


def test_trained_members_are_ordinary_tensors_and_the_caller_keeps_its_modes() -> None:
    """The steps run in inference mode without executor optimisation; what comes out must not be an inference
    tensor (planning differentiates through a feature) and the caller's modes stay as they were."""
    inputs, members = _mixed_members()
    trained = train_ensemble(inputs, members, TrainConfig(epochs=2, units=8))
    assert torch.is_grad_enabled()
    assert not torch.is_inference_mode_enabled()
    assert torch._C._get_graph_executor_optimize()
    module = FeatureModule(trained[0].params, trained[0].minimum, trained[0].maximum)
    x = torch.zeros(3, 6, requires_grad=True)
    module(x).sum().backward()
    assert x.grad is not None
    assert not any(p.is_inference() for member in trained for p in member.params)


def test_a_member_without_its_loss_curve_trains_the_same(monkeypatch: pytest.MonkeyPatch) -> None:
    """Selection's and the check's networks skip the per-epoch loss nobody reads; that changes no weight, in
    this process or in a worker, and the curve is left empty."""
    inputs, members = _mixed_members()
    config = TrainConfig(epochs=3, units=8)
    scored = train_ensemble(inputs, members, config)
    quiet = [replace(m, curve=False) for m in members]
    for workers in (1, 2):
        monkeypatch.setattr(runtime, "_workers", workers)
        unscored = train_ensemble(inputs, quiet, config)
        for a, b in zip(scored, unscored, strict=True):
            assert all(torch.equal(p, q) for p, q in zip(a.params, b.params, strict=True))
            assert (a.minimum, a.maximum) == (b.minimum, b.maximum)
            assert a.losses
            assert not b.losses
