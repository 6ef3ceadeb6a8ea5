"""Gymnasium-style spaces: only Box, the one posa's tasks need."""

import numpy as np


class Box:
    """A box [low, high] of real vectors, like gymnasium.spaces.Box."""

    def __init__(self, low, high, shape=None, dtype=np.float64, seed=None):
        self.dtype = np.dtype(dtype)
        if shape is None:
            shape = np.shape(low)
        self.shape = tuple(int(d) for d in shape)
        self.low = np.broadcast_to(np.asarray(low, dtype=self.dtype), self.shape).copy()
        self.high = np.broadcast_to(np.asarray(high, dtype=self.dtype), self.shape).copy()
        if np.any(self.low > self.high):
            raise ValueError("Box: low is above high")
        self._rng = np.random.default_rng(seed)

    def seed(self, seed=None):
        """Seeds sample(); returns [seed] as Gymnasium does."""
        self._rng = np.random.default_rng(seed)
        return [seed]

    def sample(self):
        """Uniform within finite bounds, normal where unbounded (as Gymnasium)."""
        bounded = np.isfinite(self.low) & np.isfinite(self.high)
        out = self._rng.normal(size=self.shape)
        u = self._rng.uniform(size=self.shape)
        out = np.where(bounded, self.low + u * (self.high - self.low), out)
        return out.astype(self.dtype)

    def contains(self, x):
        x = np.asarray(x)
        return x.shape == self.shape and bool(np.all(x >= self.low) and np.all(x <= self.high))

    __contains__ = contains

    def __repr__(self):
        return f"Box({self.low.min()}, {self.high.max()}, {self.shape}, {self.dtype})"
