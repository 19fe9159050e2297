"""`ledsim headlight show`: the control matrix and the emitted intensity, like the paper's Fig. 4."""
from __future__ import annotations

import numpy as np

from ..spectra import luminance


def draw(emission, out_path, title: str) -> None:
    import matplotlib   # heavy: loaded only to draw a figure

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt   # after the Agg backend is chosen
    from matplotlib.colors import LogNorm   # heavy: loaded only to draw a figure

    m = emission.module
    hs, vs, rgb = emission.angular_image()
    cd = luminance(rgb, np.float64)
    half_h, half_v = m.fov_h_deg / 2, m.fov_v_deg / 2
    aspect = (hs[-1] - hs[0]) / (vs[0] - vs[-1])
    fig_w = 11.0
    fig, axes = plt.subplots(3, 1, figsize=(fig_w, fig_w / aspect * 3 + 2.2), constrained_layout=True)
    ax = axes[0]
    ax.imshow(emission.control, cmap="gray", vmin=0, vmax=1, interpolation="nearest",
              extent=(-half_h, half_h, -half_v, half_v))
    ax.set_title(f"control matrix ({m.cols} x {m.rows} px over {m.fov_h_deg:g} x {m.fov_v_deg:g} deg): {title}")
    extent = (hs[0], hs[-1], vs[-1], vs[0])
    im = axes[1].imshow(cd, cmap="inferno", extent=extent, vmin=0, vmax=max(cd.max(), 1e-6))
    axes[1].set_title("emitted intensity after lens aberrations (luminance, cd)")
    fig.colorbar(im, ax=axes[1], label="cd", shrink=0.9)
    floor = max(cd.max() * 1e-3, 1e-3)
    im2 = axes[2].imshow(np.clip(cd, floor, None), cmap="inferno", extent=extent,
                         norm=LogNorm(vmin=floor, vmax=max(cd.max(), floor * 10)))
    axes[2].set_title("same, log scale (contrast floor, blur tails)")
    fig.colorbar(im2, ax=axes[2], label="cd", shrink=0.9)
    for a in axes:
        a.set_xlabel("H (deg, + right)")
        a.set_ylabel("V (deg, + up)")
    fig.savefig(out_path, dpi=110)
    plt.close(fig)


def draw_colour_fringes(emission, out_path) -> None:
    """Zoom on the right field edge: true colour, and blue/red ratio where lateral colour shows."""
    import matplotlib   # heavy: loaded only to draw a figure

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt   # after the Agg backend is chosen

    m = emission.module
    step = min(m.pitch_h_deg, m.pitch_v_deg) / 8
    h = np.arange(m.fov_h_deg / 2 - 3, m.fov_h_deg / 2 + 0.6, step)
    v = np.arange(1.5, -1.5, -step)
    hh, vv = np.meshgrid(h, v)
    rgb = emission.intensity(hh, vv)
    extent = (h[0], h[-1], v[-1], v[0])
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6), constrained_layout=True)
    axes[0].imshow(np.clip(rgb / max(float(rgb.max()), 1e-9), 0, 1) ** (1 / 2.2), extent=extent)
    axes[0].set_title("right field edge, true colour")
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(rgb[..., 0] > rgb.max() * 1e-3, rgb[..., 2] / rgb[..., 0], np.nan)
    im = axes[1].imshow(ratio, cmap="coolwarm_r", vmin=0.5, vmax=1.5, extent=extent)
    axes[1].set_title("blue / red intensity: lateral colour fringes")
    fig.colorbar(im, ax=axes[1], shrink=0.9)
    for a in axes:
        a.set_xlabel("H (deg)")
        a.set_ylabel("V (deg)")
    fig.savefig(out_path, dpi=110)
    plt.close(fig)
