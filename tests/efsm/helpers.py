"""The Elman network written plainly in torch, against which the hand-written BPTT is checked."""

import numpy as np
import torch

from controller.efsm.models.ensemble import ElmanStack


def plain_forward(p: ElmanStack, x: np.ndarray) -> tuple[list[torch.Tensor], torch.Tensor]:
    """Leaf tensors (w, b, u, v, c) of the stack's weights and the output units'
    pre-activations (K, L, B, units) on inputs x (K, L, B, n_in), per member, from the blank
    context."""
    params = [torch.tensor(a, requires_grad=True) for a in p.arrays()]
    w, b, u, v, c = params
    h = torch.zeros(x.shape[0], x.shape[2], w.shape[1], dtype=torch.float64)
    zs = []
    for t in range(x.shape[1]):
        h = torch.tanh(torch.tensor(x[:, t]) @ w.transpose(1, 2) + b[:, None]
                       + h @ u.transpose(1, 2))
        zs.append(h @ v.transpose(1, 2) + c[:, None])
    return params, torch.stack(zs, 1)


def assert_matches_autograd(loss: np.ndarray, grads: list[np.ndarray], ref: torch.Tensor,
                            params: list[torch.Tensor]) -> None:
    """The per-member loss equals `ref` (K,), and each gradient autograd's of its sum."""
    ref.sum().backward()  # type: ignore[no-untyped-call]
    np.testing.assert_allclose(loss, ref.detach().numpy(), rtol=1e-12)
    for g, t in zip(grads, params, strict=True):
        assert t.grad is not None
        np.testing.assert_allclose(g, t.grad.numpy(), rtol=1e-10, atol=1e-15)
