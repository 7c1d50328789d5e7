"""An ensemble of independent MLPs trained together with batched matrix products (torch).

Each of ``G`` networks maps its own ``F`` inputs to one output through the same layer widths. Input and output
scaling (mean and standard deviation per network and feature) are learned from the training data and kept as
buffers, so they travel in the ``state_dict``. Randomness comes from an explicit seed, never torch's global RNG.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import torch
from torch import nn

__all__ = ["EnsembleMLP", "LINEAR_RIDGE"]

#: The linear path's ridge, relative to the samples, in scaled units. An inverse relation (the CAV platoon's
#: backward detectors: a car's predecessor's speed from its own, a differentiating filter) lives in the small
#: directions of the inputs' Gram matrix, which neighbouring samples of a smooth speed make nearly collinear: a
#: ridge of 1e-3 left 0.77 m/s rms of vehicle 2's detector estimate unexplained (1e-5: 0.10; 1e-8: 0.005).
LINEAR_RIDGE = 1e-8


def _tanh_of_doubled(doubled: torch.Tensor) -> torch.Tensor:
    """tanh(h) from ``doubled`` = 2h, in place: 2 sigmoid(2h) - 1 (see :func:`_tanh`)."""
    return doubled.sigmoid_().mul_(2.0).sub_(1.0)


class _Tanh(torch.autograd.Function):
    """tanh with the gradient 1 - tanh^2 taken from its output, as torch's own (see :func:`_tanh`)."""

    @staticmethod
    def forward(ctx, x: torch.Tensor) -> torch.Tensor:
        y = _tanh_of_doubled(x.mul(2.0))
        ctx.save_for_backward(y)
        return y

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        (y,) = ctx.saved_tensors
        return torch.ops.aten.tanh_backward(grad, y)  # grad * (1 - y^2), torch's own fused kernel


def _tanh(h: torch.Tensor) -> torch.Tensor:
    """tanh(h) as 2 sigmoid(2h) - 1, in place where no gradient is recorded (``h``: a layer's fresh output).

    torch's CPU tanh (float32, AVX2) takes about 3.5 ns an element, its sigmoid about 1.0, so this form cuts a
    forward pass of the paper's networks by about 30 %; it is within 2e-7 of tanh (float32's resolution at 1).
    """
    if torch.is_grad_enabled() and h.requires_grad:
        return _Tanh.apply(h)
    return _tanh_of_doubled(h.mul_(2.0))


class EnsembleMLP(nn.Module):
    """``G`` MLPs of ``hidden`` widths (tanh), a scaling layer and a linear output each.

    Parameters
    ----------
    networks : int
        G, the number of networks.
    features : int
        Inputs per network.
    hidden : sequence of int
        Hidden layer widths (paper: six of 128).
    seed : int
        Seed of the initial weights.
    linear : bool
        Add a linear path from each network's scaled inputs to its scaled output, fitted by least squares in
        :meth:`set_scaling` and kept so (training leaves it): the layers, whose output starts at zero, learn what
        the linear map leaves, and an estimate extrapolates linearly where the inputs leave the training data's
        range (tanh layers flatten there). Trained with randomly started layers, two CAV networks with the same
        target ended 0.003 and 0.5-0.7 m/s rms off it on a held-out run; kept, with the layers at zero, both
        0.002-0.008.
    """

    def __init__(self, networks: int, features: int, hidden: Sequence[int], seed: int = 0, linear: bool = False):
        super().__init__()
        generator = torch.Generator().manual_seed(seed)
        sizes = [features, *hidden, 1]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            bound = 1.0 / np.sqrt(fan_in)
            self.weights.append(nn.Parameter((torch.rand(networks, fan_in, fan_out, generator=generator,
                                                         dtype=torch.float32) * 2 - 1) * bound))
            self.biases.append(nn.Parameter(torch.zeros(networks, 1, fan_out, dtype=torch.float32)))
        self.linear = None
        if linear:  # the least-squares map is kept as fitted, and the layers start from adding nothing to it
            self.linear = nn.Parameter(torch.zeros(networks, features, 1, dtype=torch.float32), requires_grad=False)
            self.weights[-1].data.zero_()
        for name, shape in (("x_mean", (networks, 1, features)), ("x_std", (networks, 1, features)),
                            ("y_mean", (networks, 1, 1)), ("y_std", (networks, 1, 1))):
            self.register_buffer(name, torch.zeros(shape, dtype=torch.float32) if "mean" in name
                                 else torch.ones(shape, dtype=torch.float32))

    def forward(self, x: torch.Tensor, networks: torch.Tensor | None = None) -> torch.Tensor:
        """(G, B, F) inputs in physical units -> (G, B) outputs in physical units; with ``networks`` (indices),
        only those G networks run."""
        def pick(t: torch.Tensor) -> torch.Tensor:
            return t if networks is None else t[networks]

        scaled = h = (x - pick(self.x_mean)) / pick(self.x_std)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            h = torch.baddbmm(pick(b), h, pick(w))
            if i < last:
                h = _tanh(h)
        if self.linear is not None:
            h = torch.baddbmm(h, scaled, pick(self.linear))
        return (h * pick(self.y_std) + pick(self.y_mean))[..., 0]

    def set_scaling(self, x: np.ndarray, y: np.ndarray) -> None:
        """Learn input and output scaling from training data x (G, S, F) and targets y (G, S) (NaN: absent)."""
        valid = np.isfinite(y)
        for g in range(x.shape[0]):
            xs, ys = x[g][valid[g]], y[g][valid[g]]
            self.x_mean[g, 0] = torch.from_numpy(xs.mean(axis=0).astype(np.float32))
            self.x_std[g, 0] = torch.from_numpy(np.maximum(xs.std(axis=0), 1e-6).astype(np.float32))
            self.y_mean[g, 0, 0] = float(ys.mean())
            self.y_std[g, 0, 0] = float(max(ys.std(), 1e-6))
            if self.linear is not None:  # ridge least squares in scaled units (LINEAR_RIDGE)
                xs = (xs - self.x_mean[g, 0].numpy()) / self.x_std[g, 0].numpy()
                ys = (ys - float(self.y_mean[g, 0, 0])) / float(self.y_std[g, 0, 0])
                gram = xs.T.astype(np.float64) @ xs + LINEAR_RIDGE * len(xs) * np.eye(xs.shape[1])
                self.linear.data[g, :, 0] = torch.from_numpy(np.linalg.solve(gram, xs.T @ ys).astype(np.float32))

    def fit(self, x: np.ndarray, y: np.ndarray, *, epochs: int, batch: int = 512, lr: float = 1e-3, seed: int = 0,
            progress: Callable[[int, float], None] | None = None) -> list[float]:
        """Minimise each network's mean squared error in scaled units over its valid targets (Adam).

        Returns the mean training loss of each epoch; ``progress(epoch, loss)`` is called after each.
        """
        xt = torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))
        yt = torch.from_numpy(np.nan_to_num(y).astype(np.float32))
        mask = torch.from_numpy(np.isfinite(y).astype(np.float32))
        optimiser = torch.optim.Adam([p for p in self.parameters() if p.requires_grad], lr=lr)
        generator = torch.Generator().manual_seed(seed)
        samples, losses = x.shape[1], []
        scale = self.y_std[..., 0]
        for epoch in range(epochs):
            order = torch.randperm(samples, generator=generator)
            total, count = 0.0, 0
            for start in range(0, samples, batch):
                idx = order[start : start + batch]
                m = mask[:, idx]
                error = (self(xt[:, idx]) - yt[:, idx]) / scale
                loss = (error.square() * m).sum() / m.sum().clamp(min=1.0)
                optimiser.zero_grad()
                loss.backward()
                optimiser.step()
                total, count = total + float(loss.detach()) * len(idx), count + len(idx)
            losses.append(total / max(count, 1))
            if progress is not None:
                progress(epoch, losses[-1])
        return losses

    @torch.no_grad()
    def average_parameters(self, others: Sequence[EnsembleMLP]) -> None:
        """Set every weight, bias and linear path to its mean over ``others`` (ensembles of the same shape, such
        as one training's later rounds: stochastic weight averaging); the scaling buffers are kept."""
        theirs = [dict(other.named_parameters()) for other in others]
        for name, parameter in self.named_parameters():
            parameter.copy_(torch.stack([params[name] for params in theirs]).mean(dim=0))

    @torch.no_grad()
    def copy_networks(self, source: EnsembleMLP, pairs: Sequence[tuple[int, int]]) -> None:
        """Copy networks from ``source`` (same layer widths): ``pairs`` of (index here, index there)."""
        mine, theirs = [p for p in (*self.weights, *self.biases)], [p for p in (*source.weights, *source.biases)]
        if (self.linear is None) != (source.linear is None):
            raise ValueError("both ensembles must have a linear path, or neither")
        if self.linear is not None:
            mine, theirs = [*mine, self.linear], [*theirs, source.linear]
        buffers = ("x_mean", "x_std", "y_mean", "y_std")
        for here, there in pairs:
            for a, b in zip(mine, theirs):
                a[here] = b[there]
            for name in buffers:
                getattr(self, name)[here] = getattr(source, name)[there]

    @torch.no_grad()
    def predict(self, x: np.ndarray, batch: int = 8192, networks: Sequence[int] | None = None) -> np.ndarray:
        """Outputs for inputs (G, S, F), as numpy (G, S): of every network, or of the G ``networks`` (indices)."""
        xt = torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))
        index = None if networks is None else torch.as_tensor(list(networks), dtype=torch.long)
        out = torch.cat([self(xt[:, i : i + batch], index) for i in range(0, xt.shape[1], batch)], dim=1)
        return out.numpy().astype(np.float64)
