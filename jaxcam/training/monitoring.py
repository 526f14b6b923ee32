"""What a person watches while a run trains: TensorBoard scalars and the learning-curve picture.

Both are optional (TensorBoard needs tensorboardX or torch, the picture matplotlib) and neither is
part of the run's record, which is ``metrics.jsonl``: a picture that can not be drawn is said in one
line and does not stop the run.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

LEARNING_CURVES = "learning_curves.png"
PARTIAL_CURVES = "learning_curves.partial.png"  # the picture while it is drawn (matplotlib goes by the suffix)


class TensorBoard:
    """Scalars to TensorBoard when a writer library is installed; otherwise nothing."""

    def __init__(self, path: Path):
        self.writer = None
        try:
            from tensorboardX import SummaryWriter
        except ImportError:
            try:
                import importlib.util

                if importlib.util.find_spec("tensorboard") is None:
                    return
                from torch.utils.tensorboard import SummaryWriter
            except ImportError:
                return
        self.writer = SummaryWriter(str(path / "tensorboard"))

    def add(self, record: dict, frames: int, prefix: str = "train") -> None:
        if self.writer is None:
            return
        for name, value in record.items():
            if isinstance(value, int | float) and name not in ("frames", "update"):
                self.writer.add_scalar(f"{prefix}/{name}", value, frames)

    def close(self):
        if self.writer is not None:
            self.writer.close()
            self.writer = None


def learning_curves(path: Path, seed_paths=(), seed_labels=()) -> None:
    """``path/learning_curves.png`` from the run's records, and each seed's in its own directory with
    the run's picture showing every seed (``seed_paths``, ``seed_labels``: a several-seed run)."""
    try:
        from jaxcam.viz import learning_curves_figure
    except ImportError:  # matplotlib is an optional extra
        return
    pictures = [([seed_path], seed_path, None) for seed_path in seed_paths]
    pictures.append((list(seed_paths) or [path], path, list(seed_labels) or None))
    for run_dirs, directory, labels in pictures:
        # Drawn to a temporary name and renamed, as every file of a run directory.
        target, temporary = directory / LEARNING_CURVES, directory / PARTIAL_CURVES
        try:
            learning_curves_figure(run_dirs, temporary, labels=labels)
            os.replace(temporary, target)
        except (OSError, ValueError, KeyError) as error:
            temporary.unlink(missing_ok=True)
            print(f"learning curves not drawn in {target}: {error}", file=sys.stderr)
