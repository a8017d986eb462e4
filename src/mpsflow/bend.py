"""The bend case's geometry (docs/bend/README.md): its open boxes and its centreline stations."""

from __future__ import annotations

import numpy as np


def bend_boxes(bend: dict) -> list[tuple[np.ndarray, np.ndarray]]:
    """Open boxes of the bend geometry (docs/bend/README.md): reservoir, first reach with the bend square,
    second reach (turning to +y for 'left', -y for 'right'); an open outlet runs on past the end."""
    Lr, Wr, Hr = bend["reservoir_length"], bend["reservoir_width"], bend["reservoir_height"]
    w, zb, r1, r2 = bend["channel_width"], bend["channel_bottom"], bend["reach1"], bend["reach2"]
    zt = zb + bend["channel_wall_height"]
    yc = bend["channel_offset"]
    extra = 0.2 if bend["outlet"] == "open" else 0.0
    boxes = [(np.array([0.0, 0.0, 0.0]), np.array([Lr, Wr, Hr])),
             (np.array([Lr - 1e-9, yc - w / 2, zb]), np.array([Lr + r1 + w, yc + w / 2, zt]))]
    x0, x1 = Lr + r1, Lr + r1 + w
    if bend["turn"] == "left":
        boxes.append((np.array([x0, yc + w / 2 - 1e-9, zb]), np.array([x1, yc + w / 2 + r2 + extra, zt])))
    else:
        boxes.append((np.array([x0, yc - w / 2 - r2 - extra, zb]), np.array([x1, yc - w / 2 + 1e-9, zt])))
    return boxes


def bend_centreline(bend: dict, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Stations every ``step`` along the channel centreline, from the reservoir's back wall through
    the first reach and the bend to the end of the second reach: (distance s, (2, n) x-y points)."""
    Lr, w, r1, r2, yc = (bend[k] for k in ("reservoir_length", "channel_width", "reach1", "reach2", "channel_offset"))
    sgn = 1.0 if bend["turn"] == "left" else -1.0
    first = Lr + r1 + w / 2  # along x, to the centre of the bend square
    total = first + w / 2 + r2
    s = np.arange(0.0, total + 1e-9, step)
    x = np.where(s <= first, s, first)
    y = np.where(s <= first, yc, yc + sgn * (s - first))
    return s, np.stack([x, y])
