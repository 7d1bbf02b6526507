"""Figures of a plate run drawn from its file with matplotlib: every probe's pressure series on
one plot (the seed's Figs 26-27 in 3D). The frames, the vertical slice through the plate and
the plate map are the renderer's (taichi-sph render)."""

from __future__ import annotations

from pathlib import Path


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_probes(run_file, path: str | Path, title: str = "") -> Path:
    """Every probe's pressure (bar) against time (ms) on one plot."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    t_ms = run_file.time * 1e3
    for name, p in run_file.probes.items():
        ax.plot(t_ms, p / 1e5, lw=1.0, label=name)
    ax.set_xlabel("t (ms)")
    ax.set_ylabel("gauge pressure (bar)")
    ax.grid(alpha=0.3)
    ax.legend(ncol=min(5, len(run_file.probes)), fontsize=9)
    ax.set_title(title or f"{Path(run_file.path).name}: probe pressures")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
