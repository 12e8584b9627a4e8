"""``replay --plot``: each pipeline's series with thresholds and alarm markers (matplotlib extra)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .pipeline import pipeline_class

MAX_PANELS = 10


def plot_replay(result: Any, out: str | Path) -> Path:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as e:  # optional extra
        raise RuntimeError("plotting needs matplotlib: pip install 'groundfdi[plot]'") from e
    panels: list[tuple[int, str, str, Any, Any, Any]] = []
    for sysid, pipes in result.series.items():
        for pname, rec in pipes.items():
            thresholds = dict(getattr(pipeline_class(pname), "thresholds", {}))
            th_names = set(thresholds.values())
            keys = [k for k in rec if k not in ("t", "t_rel") and k not in th_names]
            for k in keys[:MAX_PANELS]:
                th = rec.get(thresholds.get(k, ""))
                panels.append((sysid, pname, k, rec["t_rel"], rec[k], th))
    events = [e for e in result.events if e["severity"] != "info"]
    n = max(1, len(panels))
    fig, axes = plt.subplots(n, 1, figsize=(11, 1.6 * n + 1), sharex=True, squeeze=False)
    for ax, (sysid, pname, k, t, y, th) in zip(axes[:, 0], panels, strict=False):
        ax.plot(t, y, lw=0.8)
        if th is not None:
            ax.plot(t, th, "r--", lw=0.8, label="threshold")
        for e in events:
            if e["sysid"] == sysid and e["pipeline"] == pname:
                ax.axvline(e["t"], color="red" if e["state"] == "raised" else "green", lw=1, alpha=0.7)
        ax.set_ylabel(f"{k}", fontsize=7)
        ax.set_title(f"sys{sysid} {pname}", fontsize=7, loc="left")
        ax.tick_params(labelsize=7)
    axes[-1, 0].set_xlabel("t [s since first record]")
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out
