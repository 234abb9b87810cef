"""``hybrid-fx analyze``'s pictures: face-on maps of each plate's damage, the debris cloud.

Each through-thickness column of a plate (:func:`hybrid_fx.analysis.plate_columns`) is drawn
at its reference in-plane position as a rectangle of its cell's extents, in mm, with one of three
colours: perforated (every element failed: drawn as the background, the hole one sees
through), damaged and intact. The front picture counts a column as damaged when any of its
elements failed (the damaged region of ``analysis.json``); the back picture when its rear
element did (the rear face's spall and cratering). The hole that ``analysis.json`` measures is
outlined and its two axes are drawn with their lengths; the title names the scene, the plate,
the side and the simulated time. The colours are categories, so there is no colour bar.
The debris cloud is drawn from the side, coloured by speed with its colour bar (there the
colour is a quantity). Serial; matplotlib (no display needed).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt

#: Colours of the column states: intact, damaged, perforated (= the background).
COLOURS = {"intact": "#b8bcc2", "damaged": "#e8892b", "perforated": "#ffffff"}


def column_states(labels: npt.NDArray[np.int64], intact: npt.NDArray[np.bool_],
                  depth: npt.NDArray[np.float64], *, side: str) -> npt.NDArray[np.int64]:
    """Each column's state: 0 intact, 1 damaged, 2 perforated; local and pure.

    Args:
        labels: Column of each reference element (n,).
        intact: Whether each element is still there (n,).
        depth: Each element's centroid along the plate normal [cm] (larger: nearer the front).
        side: "front" (damaged: any element failed) or "back" (damaged: the rear element,
            the smallest ``depth`` of its column, failed).
    """
    m = int(labels.max(initial=-1)) + 1
    failed = np.bincount(labels, ~intact, m)
    if side == "front":
        state = (failed > 0).astype(np.int64)
    elif side == "back":
        order = np.lexsort((depth, labels))  # by column, rear element first
        rear = order[np.r_[True, labels[order][1:] != labels[order][:-1]]] if m else order
        state = np.zeros(m, dtype=np.int64)
        state[labels[rear]] = ~intact[rear]
    else:
        raise ValueError(f"side must be 'front' or 'back', given {side!r}")
    state[failed == np.bincount(labels, minlength=m)] = 2
    return state


def plate_map(path: Path, *, title: str, centre: npt.NDArray[np.float64],
              extent: npt.NDArray[np.float64], state: npt.NDArray[np.int64],
              hole: npt.NDArray[np.bool_], hole_frame: tuple | None, mirror: bool = False
              ) -> None:
    """Draw the columns (centres and in-plane extents (m, 2) [cm]) by state, and the hole.

    Args:
        path: The PNG to write.
        title: The picture's title.
        centre: Columns' in-plane reference centres [cm].
        extent: Columns' in-plane extents along the two in-plane axes [cm].
        state: Columns' states (:func:`column_states`).
        hole: The columns of the measured hole.
        hole_frame: (mid (2,), axes (2, 2) as columns, sizes (2,)) [cm] of the hole
            (:func:`hybrid_fx.analysis.region_frame`), or None when there is no hole.
        mirror: Run the first in-plane axis from right to left (a plate seen from behind).
    """
    from matplotlib.collections import PatchCollection
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch, Rectangle

    uv, w = 10.0 * centre, 10.0 * extent  # mm
    names = list(COLOURS)
    lo, hi = (uv - w / 2).min(axis=0), (uv + w / 2).max(axis=0)
    aspect = (hi[1] - lo[1]) / max(hi[0] - lo[0], 1e-30)
    fig = Figure(figsize=(7.0, float(np.clip(6.0 * aspect + 1.4, 3.0, 9.0))),
                 layout="constrained")
    ax = fig.add_subplot()
    ax.set_facecolor(COLOURS["perforated"])
    boxes = [Rectangle((u - a / 2, v - b / 2), a, b) for (u, v), (a, b) in zip(uv, w, strict=True)]
    ax.add_collection(PatchCollection(boxes, facecolors=[COLOURS[names[k]] for k in state],
                                      edgecolors="none"))
    if hole_frame is not None and hole.any():
        from scipy.spatial import ConvexHull

        half = w[hole] / 2
        corners = np.concatenate([uv[hole] + half * np.array(c) for c in
                                  ((-1, -1), (-1, 1), (1, -1), (1, 1))])
        ring = corners[ConvexHull(corners).vertices] if len(corners) >= 3 else corners
        ax.plot(*np.vstack([ring, ring[:1]]).T, color="#c0392b", lw=1.5, label="hole outline")
        mid, axes, sizes = hole_frame
        mid = 10.0 * np.asarray(mid)
        for k, style in ((0, "-"), (1, "--")):
            d = 5.0 * sizes[k] * np.asarray(axes)[:, k]
            ax.plot(*np.stack([mid - d, mid + d]).T, style, color="#1f3a93", lw=1.2,
                    label=f"{'major' if k == 0 else 'minor'} axis {10.0 * sizes[k]:.1f} mm")
    # Seen from behind, the first in-plane axis runs right to left (its values stay true).
    ax.set(xlim=(hi[0], lo[0]) if mirror else (lo[0], hi[0]), ylim=(lo[1], hi[1]),
           aspect="equal", title=title,
           xlabel="in-plane x [mm]" + (" (seen from behind)" if mirror else ""),
           ylabel="in-plane y [mm]")
    handles = [Patch(facecolor=COLOURS[n], edgecolor="k", lw=0.5, label=n) for n in names]
    extra, labels = ax.get_legend_handles_labels()
    ax.legend(handles=handles + extra, labels=[*names, *labels], fontsize="small",
              loc="upper right", framealpha=0.9)
    fig.savefig(path, dpi=110)


def debris_map(path: Path, cloud: dict, plates: list, measures: dict, *, title: str) -> None:
    """The debris cloud from the side: depth behind the first plate against in-plane x [mm].

    Args:
        path: The PNG to write.
        cloud: The cloud's ``position`` (n, 3) [cm], ``velocity`` (n, 3) [cm/us], ``mass``.
        plates: The scene's plates, front to back (:func:`hybrid_fx.analysis.read_plates`).
        measures: The cloud's ``analysis.json`` entry (leading-edge speed [km/s], spread
            half-angle [deg], mass [g], time [us]), written on the picture.
        title: The picture's title.
    """
    from matplotlib.figure import Figure

    first = plates[0]
    rel = cloud["position"] - first.face(-1.0)
    depth = 10.0 * (rel @ -first.normal)  # mm behind the first plate's rear face
    across = 10.0 * (rel @ first.in_plane_x)
    speed = 10.0 * np.linalg.norm(cloud["velocity"], axis=1)  # km/s
    fig = Figure(figsize=(7.0, 5.6), layout="constrained")
    ax = fig.add_subplot()
    if np.ptp(speed) > 1e-6 * max(float(speed.max()), 1e-30):
        dots = ax.scatter(across, depth, c=speed, s=2.0, cmap="viridis", linewidths=0)
        fig.colorbar(dots, ax=ax, label="speed [km/s]")
    else:  # one speed: the colour would carry nothing, so no colour bar
        ax.scatter(across, depth, s=2.0, color="C0", linewidths=0,
                   label=f"all at {float(speed[0]):.3g} km/s")
    ax.axhline(0.0, color="k", lw=1.0, label=f"{first.name} rear face")
    for plate in plates[1:]:
        front = 10.0 * float((plate.face(1.0) - first.face(-1.0)) @ -first.normal)
        ax.axhline(front, color="0.4", lw=1.0, ls="--", label=f"{plate.name} front face")
    # Square axes about the cloud, so that its spread reads as its angle.
    top = max(float(depth.max()), 1e-3)
    half = max(float(np.abs(across).max()), 0.5 * top)
    ax.set(xlim=(-1.05 * half, 1.05 * half), ylim=(1.05 * top, -0.05 * top), aspect="equal",
           xlabel=f"along {first.name}'s in-plane x [mm]",
           ylabel=f"depth behind {first.name} [mm]  (the cloud moves down)",
           title=f"{title}\nleading edge {measures['leading_edge_speed_km_s']:.2f} km/s, "
                 f"spread half-angle {measures['spread_half_angle_deg']:.1f} deg, "
                 f"{measures['mass_g']:.3g} g")
    ax.legend(fontsize="small", loc="lower right", framealpha=0.9)
    fig.savefig(path, dpi=110)
