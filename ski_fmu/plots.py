"""Figures (matplotlib, Agg backend: no screen needed)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_contact_detail(results: dict, path, ski_index: int = 1):
    """Edge depth and normal load along one ski, per law (sub-segment resolution)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for law, out in results.items():
        ed = out.edge_depth[ski_index].ravel() * 1e3
        fn = out.normal[ski_index].ravel()
        n_sub = out.edge_depth.shape[-1]
        x = (np.arange(ed.size) + 0.5) / n_sub
        style = "-" if law == "hypoplastic" else "--"
        a1.plot(x, ed, style, label=law)
        a2.plot(x, fn * n_sub, style, label=law)     # N per segment length unit
    a1.set_ylabel("edge depth [mm]")
    a2.set_ylabel("normal load [N per segment]")
    a2.set_xlabel("segment index (0 = shovel, front to tail)")
    a1.legend()
    a1.grid(alpha=0.3)
    a2.grid(alpha=0.3)
    fig.suptitle("Contact detail along the outside ski")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
