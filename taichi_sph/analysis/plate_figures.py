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


IMPACT_WINDOW_MS = 1.5  # the left panel: the impact's first instants


def plot_probes(run_file, path: str | Path, title: str = "") -> Path:
    """Every probe's pressure (bar) against time (ms) on one plot: the impact's first
    IMPACT_WINDOW_MS on the left, the whole run on the right."""
    plt = _pyplot()
    fig, (impact, whole) = plt.subplots(1, 2, figsize=(10, 4.2), gridspec_kw=dict(width_ratios=(1, 1.6)))
    t_ms = run_file.time * 1e3
    for ax in (impact, whole):
        for name, p in run_file.probes.items():
            ax.plot(t_ms, p / 1e5, lw=1.0, label=name)
        ax.set_xlabel("t (ms)")
        ax.grid(alpha=0.3)
    impact.set_xlim(0, min(IMPACT_WINDOW_MS, t_ms[-1]) if len(t_ms) else IMPACT_WINDOW_MS)
    impact.set_ylabel("gauge pressure (bar)")
    impact.set_title("the impact", fontsize="medium")
    whole.set_title("the whole run", fontsize="medium")
    whole.legend(ncol=min(5, len(run_file.probes)), fontsize=9)
    fig.suptitle(title or f"{Path(run_file.path).name}: probe pressures", fontsize="medium")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
