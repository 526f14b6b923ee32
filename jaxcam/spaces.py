"""Observation and action spaces in the style of gymnax 1.x (``Discrete``, ``Box``, ``Dict``).

Kept local so the simulator needs no gymnax at run time; the names, ``sample`` and
``contains`` behave as gymnax's do, so tools written for gymnax environments accept them.
"""

from __future__ import annotations

from collections.abc import Mapping

import jax
import jax.numpy as jnp


class Discrete:
    """Integers ``0 .. num_categories - 1``."""

    def __init__(self, num_categories: int, dtype=jnp.int32):
        self.n = int(num_categories)
        self.shape = ()
        self.dtype = dtype

    def sample(self, key: jax.Array) -> jax.Array:
        return jax.random.randint(key, self.shape, 0, self.n, dtype=self.dtype)

    def contains(self, value) -> jax.Array:
        value = jnp.asarray(value)
        return jnp.logical_and(value >= 0, value < self.n) & (value.shape == ()) & jnp.issubdtype(
            value.dtype, jnp.integer
        )


class MultiDiscrete:
    """A vector of integers, entry ``i`` in ``0 .. nvec[i] - 1`` (the joint action)."""

    def __init__(self, nvec, dtype=jnp.int32):
        self.nvec = tuple(int(n) for n in nvec)
        self.shape = (len(self.nvec),)
        self.dtype = dtype

    def sample(self, key: jax.Array) -> jax.Array:
        return jax.random.randint(key, self.shape, 0, jnp.array(self.nvec), dtype=self.dtype)

    def contains(self, value) -> jax.Array:
        value = jnp.asarray(value)
        if value.shape != self.shape or not jnp.issubdtype(value.dtype, jnp.integer):
            return jnp.array(False)
        return jnp.all((value >= 0) & (value < jnp.array(self.nvec)))


class Box:
    """Arrays of a fixed shape and dtype with values in ``[low, high]``."""

    def __init__(self, low, high, shape, dtype=jnp.float32):
        self.low = low
        self.high = high
        self.shape = tuple(shape)
        self.dtype = dtype

    def sample(self, key: jax.Array) -> jax.Array:
        if jnp.issubdtype(self.dtype, jnp.integer):
            return jax.random.randint(key, self.shape, self.low, self.high + 1).astype(self.dtype)
        return jax.random.uniform(key, self.shape, minval=self.low, maxval=self.high).astype(self.dtype)

    def contains(self, value) -> jax.Array:
        value = jnp.asarray(value)
        if value.shape != self.shape or value.dtype != jnp.dtype(self.dtype):
            return jnp.array(False)
        return jnp.all((value >= self.low) & (value <= self.high))


class Dict:
    """A mapping of names to spaces."""

    def __init__(self, spaces: Mapping):
        self.spaces = dict(spaces)

    def sample(self, key: jax.Array) -> dict:
        keys = jax.random.split(key, len(self.spaces))
        return {name: space.sample(k) for (name, space), k in zip(self.spaces.items(), keys, strict=True)}

    def contains(self, value) -> jax.Array:
        if set(value) != set(self.spaces):
            return jnp.array(False)
        return jnp.all(jnp.array([self.spaces[name].contains(value[name]) for name in self.spaces]))
