"""Training checkpoints and trained camera policies on disk.

A run directory (``python -m jaxcam.train --out DIR``) holds:

- ``config.json``: the training config that made it (a resume must match it);
- ``checkpoint.npz`` + ``checkpoint.json``: the whole PPO runner state (network weights,
  optimiser, every env's state, the random key), so a resume continues exactly where the run
  stopped; written to a temporary name and renamed, so a crash never leaves half a file;
- ``policy.npz``: the camera network's weights alone, what ``python -m jaxcam.evaluate
  --checkpoint DIR`` loads (refused if any weight is NaN or infinite: ``count_non_finite``).

A checkpoint may carry attachments beside the tree's leaves (``save_tree(..., attachments=)``:
bytes by name; the training keeps its copy of the metrics journal there, so that the two are
written by one rename and always agree).

Arrays are stored as numbered leaves of a pytree whose structure comes from a template the
reader builds from the same config; shapes and dtypes are checked leaf by leaf, so a file of
another config or a damaged one is named as such instead of failing deep inside JAX.
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

CHECKPOINT = "checkpoint.npz"
CHECKPOINT_INFO = "checkpoint.json"
POLICY = "policy.npz"
CONFIG = "config.json"


def _to_numpy(leaf) -> np.ndarray:
    if isinstance(leaf, jax.Array) and jnp.issubdtype(leaf.dtype, jax.dtypes.prng_key):
        leaf = jax.random.key_data(leaf)
    return np.asarray(leaf)


def _write_atomically(path: Path, write) -> None:
    """Write ``path`` through a temporary file renamed over it: a reader, a kill or a full disk sees the
    old file or the new one, never half of one (the temporary file goes again if the write fails)."""
    temporary = path.with_name(path.name + ".partial")
    try:
        with open(temporary, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temporary, path)
    except BaseException as error:
        temporary.unlink(missing_ok=True)
        if isinstance(error, OSError) and error.filename is None:  # a failed write() names no file: name it
            raise OSError(error.errno, error.strerror, str(path)) from error
        raise


LEAF_PREFIX = "arr_"  # np.savez's names of positional arrays: the tree's leaves, in order


def save_tree(path, tree, attachments: dict[str, bytes] | None = None) -> None:
    """Write the leaves of ``tree`` (arrays) to ``path`` (.npz), atomically, with ``attachments``
    (name -> bytes, names not starting with "arr_") beside them."""
    path = Path(path)
    leaves = [_to_numpy(leaf) for leaf in jax.tree_util.tree_leaves(tree)]
    extra = {name: np.frombuffer(data, np.uint8) for name, data in (attachments or {}).items()}
    assert not any(name.startswith(LEAF_PREFIX) for name in extra), extra.keys()
    _write_atomically(path, lambda handle: np.savez(handle, *leaves, **extra))


def load_attachment(path, name: str) -> bytes | None:
    """The attachment ``name`` of the checkpoint at ``path`` (None if it has none: older checkpoints);
    ValueError if the file is damaged."""
    try:
        with np.load(path, allow_pickle=False) as archive:
            return archive[name].tobytes() if name in archive.files else None
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as error:
        raise ValueError(f"the checkpoint {path} is damaged or truncated ({type(error).__name__}: {error}); "
                         "delete it to start over, or restore a good copy") from None


def count_non_finite(tree) -> tuple[int, int]:
    """(values that are NaN or infinite, all values) over the floating-point leaves of ``tree``."""
    bad = total = 0
    for leaf in jax.tree_util.tree_leaves(tree):
        values = _to_numpy(leaf)
        if np.issubdtype(values.dtype, np.inexact):
            bad += int(values.size - np.count_nonzero(np.isfinite(values)))
            total += values.size
    return bad, total


def load_tree(path, template):
    """Read a tree saved by ``save_tree`` into the structure of ``template`` (arrays or
    ``jax.ShapeDtypeStruct``s, e.g. from ``jax.eval_shape``).

    ValueError if the file is missing, damaged, or holds arrays of other shapes or dtypes
    (a checkpoint of another config).
    """
    path = Path(path)
    if not path.exists():
        raise ValueError(f"no checkpoint file {path}; train one with `python -m jaxcam.train --out {path.parent}`")
    template_leaves, treedef = jax.tree_util.tree_flatten(template)
    try:
        with np.load(path, allow_pickle=False) as archive:
            count = sum(name.startswith(LEAF_PREFIX) for name in archive.files)
            leaves = [archive[f"{LEAF_PREFIX}{index}"] for index in range(count)]
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as error:
        raise ValueError(f"the checkpoint {path} is damaged or truncated ({type(error).__name__}: {error}); "
                         "delete it to start over, or restore a good copy") from None
    if len(leaves) != len(template_leaves):
        raise ValueError(f"the checkpoint {path} holds {len(leaves)} arrays, this config needs "
                         f"{len(template_leaves)}: it was made by another config; train with the config in "
                         f"{path.parent / CONFIG} or choose another --out")
    restored = []
    for index, (leaf, expected) in enumerate(zip(leaves, template_leaves, strict=True)):
        is_key = jnp.issubdtype(expected.dtype, jax.dtypes.prng_key)
        stored = jax.eval_shape(jax.random.key_data, expected) if is_key else expected
        if leaf.shape != tuple(stored.shape) or leaf.dtype != np.dtype(stored.dtype):
            raise ValueError(f"the checkpoint {path} does not fit this config: array {index} is "
                             f"{leaf.dtype}{list(leaf.shape)}, the config needs {np.dtype(stored.dtype)}"
                             f"{list(stored.shape)}; train with the config in {path.parent / CONFIG} or "
                             "choose another --out")
        if is_key:
            restored.append(jax.random.wrap_key_data(jnp.asarray(leaf), impl=jax.random.key_impl(expected)))
        else:
            restored.append(jnp.asarray(leaf))
    return jax.tree_util.tree_unflatten(treedef, restored)


def write_text(path, text: str) -> None:
    """Replace the file at ``path`` by ``text``, atomically (a kill leaves the old file or the new)."""
    _write_atomically(Path(path), lambda handle: handle.write(text.encode()))


def write_json(path, payload) -> None:
    write_text(path, json.dumps(payload, indent=1, sort_keys=True))


def read_json(path) -> dict:
    path = Path(path)
    if not path.exists():
        raise ValueError(f"no {path.name} in {path.parent}; is {path.parent} a jaxcam training run "
                         "(`python -m jaxcam.train --out DIR`)?")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise ValueError(f"{path} is damaged ({error}); restore it from the run's config") from None
