"""ferlctl's Adam against torch.optim.Adam: the same parameters bit for bit."""

from __future__ import annotations

import torch

from ferlctl.reward.adam import Adam


def test_adam_moves_parameters_exactly_as_torch_optim_adam() -> None:
    # a small network with weight decay (IRL's settings), and a parameter that misses its gradient on some
    # steps (its own step count); the same gradients drive both optimisers
    generator = torch.Generator().manual_seed(0)
    network = torch.nn.Sequential(torch.nn.Linear(5, 8), torch.nn.LeakyReLU(), torch.nn.Linear(8, 1))
    spare = torch.nn.Parameter(torch.randn(3, generator=generator))
    theirs_net = torch.nn.Sequential(torch.nn.Linear(5, 8), torch.nn.LeakyReLU(), torch.nn.Linear(8, 1))
    theirs_net.load_state_dict(network.state_dict())
    theirs_spare = torch.nn.Parameter(spare.detach().clone())
    mine = Adam([*network.parameters(), spare], lr=1e-2, weight_decay=1e-3)
    theirs = torch.optim.Adam([*theirs_net.parameters(), theirs_spare], lr=1e-2, weight_decay=1e-3)
    for step in range(30):
        x = torch.randn(16, 5, generator=generator)
        for net, extra, optimiser in ((network, spare, mine), (theirs_net, theirs_spare, theirs)):
            optimiser.zero_grad()
            loss = net(x).square().mean() + (extra.sum() if step % 3 else 0.0)
            loss.backward()
            optimiser.step()
    for a, b in zip([*network.parameters(), spare], [*theirs_net.parameters(), theirs_spare], strict=True):
        assert torch.equal(a, b)
    assert not torch.equal(spare, torch.randn(3, generator=torch.Generator().manual_seed(0)))  # it did move
