"""Rendering of one world as an RGB frame (pure numpy, no display needed) and a GIF writer.

The map is drawn with x to the right and y upwards (north, action 0, is up). Explored cells are
light, unexplored cells dark, with a thin grid. Healthy UAVs are discs coloured from green (full
battery) through yellow to red (nearly empty); faulty UAVs are grey discs with a black X.
Communication links (``distance <= comm_range``) are thin blue lines. A number in a cell's corner
counts the UAVs sharing it. The title gives the step, coverage, repairs, faults and healthy count.
"""

from __future__ import annotations

import numpy as np

__all__ = ["render_frame", "save_gif"]

_GLYPHS = {
    "A": ".###.|#...#|#...#|#####|#...#|#...#|#...#",
    "B": "####.|#...#|#...#|####.|#...#|#...#|####.",
    "C": ".###.|#...#|#....|#....|#....|#...#|.###.",
    "D": "####.|#...#|#...#|#...#|#...#|#...#|####.",
    "E": "#####|#....|#....|####.|#....|#....|#####",
    "F": "#####|#....|#....|####.|#....|#....|#....",
    "G": ".###.|#...#|#....|#.###|#...#|#...#|.####",
    "H": "#...#|#...#|#...#|#####|#...#|#...#|#...#",
    "I": ".###.|..#..|..#..|..#..|..#..|..#..|.###.",
    "J": "..###|...#.|...#.|...#.|...#.|#..#.|.##..",
    "K": "#...#|#..#.|#.#..|##...|#.#..|#..#.|#...#",
    "L": "#....|#....|#....|#....|#....|#....|#####",
    "M": "#...#|##.##|#.#.#|#.#.#|#...#|#...#|#...#",
    "N": "#...#|#...#|##..#|#.#.#|#..##|#...#|#...#",
    "O": ".###.|#...#|#...#|#...#|#...#|#...#|.###.",
    "P": "####.|#...#|#...#|####.|#....|#....|#....",
    "Q": ".###.|#...#|#...#|#...#|#.#.#|#..#.|.##.#",
    "R": "####.|#...#|#...#|####.|#.#..|#..#.|#...#",
    "S": ".####|#....|#....|.###.|....#|....#|####.",
    "T": "#####|..#..|..#..|..#..|..#..|..#..|..#..",
    "U": "#...#|#...#|#...#|#...#|#...#|#...#|.###.",
    "V": "#...#|#...#|#...#|#...#|#...#|.#.#.|..#..",
    "W": "#...#|#...#|#...#|#.#.#|#.#.#|#.#.#|.#.#.",
    "X": "#...#|#...#|.#.#.|..#..|.#.#.|#...#|#...#",
    "Y": "#...#|#...#|.#.#.|..#..|..#..|..#..|..#..",
    "Z": "#####|....#|...#.|..#..|.#...|#....|#####",
    "0": ".###.|#...#|#..##|#.#.#|##..#|#...#|.###.",
    "1": "..#..|.##..|..#..|..#..|..#..|..#..|.###.",
    "2": ".###.|#...#|....#|...#.|..#..|.#...|#####",
    "3": "#####|...#.|..#..|...#.|....#|#...#|.###.",
    "4": "...#.|..##.|.#.#.|#..#.|#####|...#.|...#.",
    "5": "#####|#....|####.|....#|....#|#...#|.###.",
    "6": "..##.|.#...|#....|####.|#...#|#...#|.###.",
    "7": "#####|....#|...#.|..#..|.#...|.#...|.#...",
    "8": ".###.|#...#|#...#|.###.|#...#|#...#|.###.",
    "9": ".###.|#...#|#...#|.####|....#|...#.|.##..",
    " ": ".....|.....|.....|.....|.....|.....|.....",
    "/": "....#|....#|...#.|..#..|.#...|#....|#....",
    ":": ".....|.##..|.##..|.....|.##..|.##..|.....",
    "%": "##...|##..#|...#.|..#..|.#...|#..##|...##",
    ".": ".....|.....|.....|.....|.....|.##..|.##..",
    "-": ".....|.....|.....|#####|.....|.....|.....",
    "(": "...#.|..#..|.#...|.#...|.#...|..#..|...#.",
    ")": ".#...|..#..|...#.|...#.|...#.|..#..|.#...",
    "=": ".....|.....|#####|.....|#####|.....|.....",
}
_FONT = {
    k: np.array([[c == "#" for c in row] for row in v.split("|")], dtype=bool)
    for k, v in _GLYPHS.items()
}

EXPLORED = np.array([226, 230, 218], np.uint8)
UNEXPLORED = np.array([44, 50, 62], np.uint8)
GRID = np.array([128, 132, 140], np.uint8)
LINK = np.array([60, 130, 240], np.uint8)
FAULTY = np.array([112, 112, 112], np.uint8)
OUTLINE = np.array([15, 15, 15], np.uint8)
BACKGROUND = np.array([250, 250, 250], np.uint8)
TEXT = np.array([20, 20, 20], np.uint8)
_RED = np.array([215, 40, 40], np.float64)
_YELLOW = np.array([240, 205, 40], np.float64)
_GREEN = np.array([40, 175, 70], np.float64)


def energy_colour(frac: float) -> np.ndarray:
    """Green (1.0) -> yellow (0.5) -> red (0.0)."""
    f = float(np.clip(frac, 0.0, 1.0))
    if f < 0.5:
        c = _RED + (_YELLOW - _RED) * (f / 0.5)
    else:
        c = _YELLOW + (_GREEN - _YELLOW) * ((f - 0.5) / 0.5)
    return c.round().astype(np.uint8)


def text_width(text: str, scale: int = 1) -> int:
    return len(text) * 6 * scale


def draw_text(img: np.ndarray, text: str, top: int, left: int, scale: int = 1,
              colour: np.ndarray = TEXT) -> None:
    """Draw ``text`` (upper-cased; unknown characters as spaces) with the 5x7 bitmap font."""
    h, w = img.shape[:2]
    x = left
    for ch in text.upper():
        g = _FONT.get(ch, _FONT[" "])
        if scale > 1:
            g = g.repeat(scale, 0).repeat(scale, 1)
        gh, gw = g.shape
        y0, y1, x0, x1 = top, min(top + gh, h), x, min(x + gw, w)
        if y1 > y0 and x1 > x0 and y0 >= 0 and x0 >= 0:
            region = img[y0:y1, x0:x1]
            region[g[: y1 - y0, : x1 - x0]] = colour
        x += 6 * scale


def _draw_line(img, p0, p1, colour, width=1):
    (r0, c0), (r1, c1) = p0, p1
    n = int(max(abs(r1 - r0), abs(c1 - c0))) + 1
    rr = np.linspace(r0, r1, n).round().astype(int)
    cc = np.linspace(c0, c1, n).round().astype(int)
    h, w = img.shape[:2]
    for d in range(-(width // 2), width - width // 2):
        for rs, cs in ((rr + d, cc), (rr, cc + d)):
            ok = (rs >= 0) & (rs < h) & (cs >= 0) & (cs < w)
            img[rs[ok], cs[ok]] = colour


def _disc_mask(cs: int, radius: float, center: float):
    yy, xx = np.mgrid[0:cs, 0:cs]
    d2 = (yy + 0.5 - center) ** 2 + (xx + 0.5 - center) ** 2
    return d2 <= radius**2, d2 <= (radius - max(1.0, cs / 14)) ** 2


def render_frame(
    explored: np.ndarray,
    positions: np.ndarray,
    energy: np.ndarray,
    adjacency: np.ndarray,
    energy_scale: float,
    step: int,
    max_steps: int,
    coverage: int,
    repaired: int,
    faults: int,
    cell_px: int | None = None,
    status: np.ndarray | None = None,
) -> np.ndarray:
    """One world as ``np.uint8 [H, W, 3]``; ``explored`` is ``[L, L]`` indexed ``[x, y]``;
    ``status`` (``[N]`` bool, healthy) defaults to ``energy > 0``."""
    size = explored.shape[0]
    cs = int(cell_px) if cell_px else int(np.clip(600 // size, 6, 32))
    map_px = size * cs
    # cells: image row for y is size-1-y (north up), column for x is x
    cells = np.where(np.asarray(explored, bool).T[::-1, :, None], EXPLORED, UNEXPLORED)
    mp = cells.repeat(cs, 0).repeat(cs, 1).astype(np.uint8)
    if cs >= 6:
        mp[::cs, :] = GRID
        mp[:, ::cs] = GRID
        mp[-1, :] = GRID
        mp[:, -1] = GRID

    pos = np.asarray(positions, dtype=np.int64)
    n = pos.shape[0]
    energy = np.asarray(energy, dtype=np.int64)
    healthy = energy > 0 if status is None else np.asarray(status, bool)

    def centre(i):
        return ((size - 1 - pos[i, 1]) * cs + cs / 2.0, pos[i, 0] * cs + cs / 2.0)

    adj = np.asarray(adjacency, bool)
    lw = 1 if cs < 20 else 2
    for i in range(n):
        for j in range(i + 1, n):
            if adj[i, j] and (pos[i] != pos[j]).any():
                _draw_line(mp, centre(i), centre(j), LINK, lw)

    outer, inner = _disc_mask(cs, 0.40 * cs, cs / 2.0)
    counts: dict[tuple[int, int], int] = {}
    for i in range(n):
        key = (int(pos[i, 0]), int(pos[i, 1]))
        counts[key] = counts.get(key, 0) + 1
    for i in range(n):
        r0 = (size - 1 - pos[i, 1]) * cs
        c0 = pos[i, 0] * cs
        block = mp[r0: r0 + cs, c0: c0 + cs]
        block[outer] = OUTLINE
        if healthy[i]:
            block[inner] = energy_colour(energy[i] / max(energy_scale, 1))
        else:
            block[inner] = FAULTY
            t = max(1, cs // 10)
            m = int(round(cs * 0.22))
            _draw_line(block, (m, m), (cs - 1 - m, cs - 1 - m), OUTLINE, t)
            _draw_line(block, (m, cs - 1 - m), (cs - 1 - m, m), OUTLINE, t)
    if cs >= 12:
        for (x, y), k in counts.items():
            if k > 1:
                r0, c0 = (size - 1 - y) * cs + 1, x * cs + 1
                draw_text(mp, str(k), r0, c0, 1, np.array([255, 255, 255], np.uint8))

    def title(st, cov, rep, flt, hl):
        return [
            f"STEP {st}/{max_steps}  COVERAGE {cov}/{size * size} "
            f"({100.0 * cov / (size * size):.0f}%)",
            f"REPAIRED {rep}  FAULTS {flt}  HEALTHY {hl}/{n}",
        ]

    lines = title(step, coverage, repaired, faults, int(healthy.sum()))
    # the frame size depends on the configuration only (not on the numbers shown), so that all
    # frames of an episode have one shape
    widest = title(max_steps, size * size, 99999, 99999, n)
    margin = 8
    width_needed = max(text_width(t, 2) for t in widest) + 2 * margin
    scale = 2 if width_needed <= max(map_px + 2 * margin, 480) else 1
    text_w = max(text_width(t, scale) for t in widest) + 2 * margin
    legend_h = 7 + 8
    width = max(map_px + 2 * margin, text_w, 360)
    title_h = len(lines) * (7 * scale + 4) + margin
    height = title_h + map_px + margin + legend_h + margin
    img = np.empty((height, width, 3), np.uint8)
    img[:] = BACKGROUND
    for k, s in enumerate(lines):
        draw_text(img, s, margin // 2 + k * (7 * scale + 4), margin, scale)
    left = (width - map_px) // 2
    img[title_h: title_h + map_px, left: left + map_px] = mp
    # legend
    ly = title_h + map_px + margin
    x = margin
    for colour, label in ((energy_colour(1.0), "FULL"), (energy_colour(0.5), "HALF"),
                          (energy_colour(0.0), "LOW"), (FAULTY, "FAULTY"), (LINK, "LINK"),
                          (EXPLORED, "EXPLORED"), (UNEXPLORED, "UNEXPLORED")):
        img[ly: ly + 7, x: x + 7] = colour
        draw_text(img, label, ly, x + 10, 1)
        x += 10 + text_width(label) + 8
        if x > width - 40:
            break
    return img


def save_gif(frames, path, fps: float = 5) -> str:
    """Write ``frames`` (a sequence of ``uint8 [H, W, 3]``) to an animated GIF at ``path``."""
    import imageio.v2 as imageio

    frames = [np.asarray(f, dtype=np.uint8) for f in frames]
    if not frames:
        raise ValueError("save_gif: no frames")
    h = max(f.shape[0] for f in frames)
    w = max(f.shape[1] for f in frames)
    if any(f.shape[:2] != (h, w) for f in frames):  # pad to one size with the background
        padded = []
        for f in frames:
            p = np.empty((h, w, 3), np.uint8)
            p[:] = BACKGROUND
            p[: f.shape[0], : f.shape[1]] = f[..., :3]
            padded.append(p)
        frames = padded
    if fps <= 0:
        raise ValueError(f"save_gif: fps must be > 0, got {fps}")
    imageio.mimsave(str(path), frames, duration=1000.0 / fps, loop=0)
    return str(path)
